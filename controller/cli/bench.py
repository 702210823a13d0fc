"""`reactor bench ...`: benchmarks, one sub-subcommand per module in BENCHES.

Each module exposes `register(bench_subparsers)`; add yours to the list.
"""

from __future__ import annotations

import importlib

BENCHES = ["controller.cli.bench_retarget", "controller.cli.bench_model", "controller.cli.bench_loop",
           "controller.cli.bench_capture", "controller.cli.bench_fuzz", "controller.cli.bench_soak",
           "controller.cli.bench_balance"]


def register(subparsers) -> None:
    p = subparsers.add_parser("bench", help="benchmarks (speed and quality), printed as JSON")
    sub = p.add_subparsers(dest="bench", metavar="BENCH")
    sub.required = True
    for name in BENCHES:
        importlib.import_module(name).register(sub)

