"""How commands hand back a JSON report: printed, and written to a file when asked."""

from __future__ import annotations

import json
from pathlib import Path


def to_json(report: dict) -> str:
    return json.dumps(report, indent=1, default=float)  # numpy scalars print as numbers


def write_json(report: dict, path: str | Path) -> None:
    Path(path).write_text(to_json(report) + "\n")


def print_json(report: dict, out: str | Path | None = None) -> None:
    """Print the report; also write it to `out` when given."""
    print(to_json(report))
    if out:
        write_json(report, out)
