"""Real-time scheduling for the loop and the model worker (Linux SCHED_FIFO).

Under the default scheduler any busy process on the machine (a training run, a compiler,
the test suite) shares the cores with the loop, and a tick can wait tens of
milliseconds for its turn. With SCHED_FIFO the loop's threads run as soon as they are
runnable, ahead of every normal process; they sleep between ticks, and the kernel keeps
5 % of each second for normal processes (sched_rt_runtime_us), so nothing locks up.

Needs root or CAP_SYS_NICE (or an rtprio limit in /etc/security/limits.conf); without
them `enter` reports why and the loop runs at normal priority. The policy is per thread
and threads inherit it, so the session enters it before it starts its source and sink
threads and leaves it when they are done.
"""

from __future__ import annotations

import os
from contextlib import contextmanager

MAX_PRIORITY = 99


def _supported() -> bool:
    return hasattr(os, "sched_setscheduler") and hasattr(os, "SCHED_FIFO")


def enter(priority: int) -> dict:
    """Put the calling thread under SCHED_FIFO at `priority` (1..99; 0 = leave it alone).
    Returns what happened: {"policy": "fifo" | "normal", "priority": p, "error": why}."""
    if not 0 <= priority <= MAX_PRIORITY:
        raise ValueError(f"real-time priority {priority} is outside 0..{MAX_PRIORITY} (0 = off)")
    if priority == 0:
        return {"policy": "normal", "priority": 0}
    if not _supported():
        return {"policy": "normal", "priority": 0, "requested": priority,
                "error": "SCHED_FIFO is not available on this platform"}
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except OSError as e:
        return {"policy": "normal", "priority": 0, "requested": priority,
                "error": f"{e.strerror}: SCHED_FIFO needs root, CAP_SYS_NICE or an rtprio limit"}
    return {"policy": "fifo", "priority": priority}


def leave() -> None:
    """Back to the normal scheduler (no-op where it never changed)."""
    if _supported() and os.sched_getscheduler(0) != os.SCHED_OTHER:
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))


@contextmanager
def realtime(priority: int):
    """`enter` for the block, `leave` after it; yields `enter`'s report."""
    state = enter(priority)
    try:
        yield state
    finally:
        if state["policy"] == "fifo":
            leave()
