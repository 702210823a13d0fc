"""`reactor run`'s progress on stderr: a bar of the actor frames the loop has answered
(of the clip's frames when replaying a file, a count and rate on a live stream). It is an
observer of the loop (controller.stages.Observer: `observe` per command, like the live view): it only moves a
counter; tqdm redraws at most every 2 s."""

from __future__ import annotations

import sys

from tqdm import tqdm


class RunProgress:
    def __init__(self, total: int | None):
        self.bar = tqdm(total=total, desc="run", unit="frame", mininterval=2.0, file=sys.stderr)

    def observe(self, rec) -> None:
        if rec.index is not None and rec.index + 1 > self.bar.n:
            self.bar.update(rec.index + 1 - self.bar.n)

    def event(self, t: float, what: str, info: dict) -> None:
        pass  # the report and the recording say what happened; the bar only counts

    def close(self) -> dict:
        self.bar.close()
        return {}
