"""`reactor run`'s progress on stderr: a bar of the actor frames the loop has answered
(of the clip's frames when replaying a file, a count and rate on a live stream). It is an
observer of the loop (`observe` per command, like the live view): it only moves a
counter; tqdm redraws at most every 2 s."""

from __future__ import annotations

import sys


class RunProgress:
    def __init__(self, total: int | None):
        from tqdm import tqdm

        self.bar = tqdm(total=total, desc="run", unit="frame", mininterval=2.0, file=sys.stderr)

    def observe(self, rec) -> None:
        if rec.index is not None and rec.index + 1 > self.bar.n:
            self.bar.update(rec.index + 1 - self.bar.n)

    def close(self) -> dict:
        self.bar.close()
        return {}
