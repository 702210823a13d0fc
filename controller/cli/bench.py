"""`reactor bench ...`: benchmarks, one sub-subcommand per module in BENCHES.

Each module exposes `register(bench_subparsers)`; add yours to the list.
"""

from __future__ import annotations

import importlib

BENCHES = ["controller.cli.bench_retarget", "controller.cli.bench_model", "controller.cli.bench_loop"]


def register(subparsers) -> None:
    p = subparsers.add_parser("bench", help="benchmarks (speed and quality), printed as JSON")
    sub = p.add_subparsers(dest="bench", metavar="BENCH")
    sub.required = True
    for name in BENCHES:
        importlib.import_module(name).register(sub)


def hardware() -> dict:
    """What a benchmark ran on: CPU model, cores online and usable, load, versions."""
    import os
    import platform

    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            cpu = next((line.split(":", 1)[1].strip() for line in f if line.startswith("model name")), cpu)
    except OSError:
        pass
    usable = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    return {"cpu": cpu, "cpus_online": os.cpu_count(), "cpus_usable": usable,
            "machine": platform.machine(), "os": f"{platform.system()} {platform.release()}",
            "python": platform.python_version(),
            "load_average_1_5_15": [round(x, 2) for x in os.getloadavg()]}
