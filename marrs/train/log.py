"""JSONL training logs (one object per line) and the progress bar; rank 0 only."""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any

from tqdm import tqdm


class RunLog:
    def __init__(self, path: Path | None, total: int, initial: int, desc: str, enabled: bool):
        self.enabled = enabled
        self.file = None
        if enabled and path is not None:
            path.parent.mkdir(parents=True, exist_ok=True)
            self.file = open(path, "a")  # noqa: SIM115 (closed in close())
        self.bar = tqdm(total=total, initial=initial, desc=desc, disable=not enabled,
                        dynamic_ncols=True, mininterval=2.0)
        self.t0 = time.time()

    def write(self, **record: Any) -> None:
        if not self.enabled:
            return
        record = {"time": round(time.time() - self.t0, 3), **record}
        if self.file:
            self.file.write(json.dumps(record) + "\n")
            self.file.flush()
        if "loss" in record:
            self.bar.set_postfix(loss=f"{record['loss']:.4f}")

    def advance(self, n: int = 1) -> None:
        self.bar.update(n)

    def close(self) -> None:
        self.bar.close()
        if self.file:
            self.file.close()
