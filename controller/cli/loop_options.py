"""Options every command that runs the loop shares (run, demo, bench loop)."""

from __future__ import annotations

import argparse

from controller.realtime import MAX_PRIORITY


def _priority(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        v = -1
    if not 0 <= v <= MAX_PRIORITY:
        raise argparse.ArgumentTypeError(f"{text!r} is not a priority 0..{MAX_PRIORITY} (0 = off)")
    return v


def add(p: argparse.ArgumentParser, rt_priority: int) -> None:
    p.add_argument("--model-process", action=argparse.BooleanOptionalAction, default=True,
                   help="run the model in a worker process, off the loop's interpreter lock "
                        "(default); --no-model-process runs it inside the loop's ticks")
    p.add_argument("--rt-priority", type=_priority, default=rt_priority, metavar="N",
                   help=f"SCHED_FIFO priority 1-99 of the loop's threads (the model worker gets "
                        f"N - 1), so other busy processes cannot delay a tick; needs root or "
                        f"CAP_SYS_NICE, else the loop runs at normal priority and says so; "
                        f"0 = off (default: {rt_priority})")
