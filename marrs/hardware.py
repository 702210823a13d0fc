"""What a measurement ran on, for every benchmark, training log and evaluation report:
the CPU model, the CPUs online and usable by this process, OS, Python and the load."""

from __future__ import annotations

import os
import platform
from typing import Any


def cpu_name() -> str:
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def describe(**extra: Any) -> dict[str, Any]:
    """The machine, plus the caller's own fields (threads, device, ...)."""
    usable = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    return {"cpu": cpu_name(), "cpus_online": os.cpu_count(), "cpus_usable": usable,
            "machine": platform.machine(), "os": f"{platform.system()} {platform.release()}",
            "python": platform.python_version(),
            "load_average_1_5_15": [round(x, 2) for x in os.getloadavg()], **extra}


def pin_to_one_core() -> int | None:
    """Pin this process to the first core it may run on (one-core benchmark figures);
    the core, or None where the OS cannot pin."""
    if not hasattr(os, "sched_setaffinity"):
        return None
    core = sorted(os.sched_getaffinity(0))[0]
    os.sched_setaffinity(0, {core})
    return core
