#!/usr/bin/env python3
"""`reactor bench model` on two checkouts, alternated, for before/after figures on a noisy
machine: each round runs the baseline checkout's code and then this checkout's, both on
the same weights, and the JSON at the end gives every run, the medians per side and the
ratios new / base.

Usage: scripts/bench_model_ab.py BASE_REV [--rounds N] [-- BENCH ARGS...]
  e.g. scripts/bench_model_ab.py 0137fe1 --rounds 3 -- --model marrs/weights/nano --threads 1
The baseline is checked out (git worktree, detached) into a temporary folder and removed
afterwards; both sides run with this checkout's Python, each in its own tree (relative
paths such as the weights resolve there).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def figures(out: dict) -> dict:
    r = out["results"][0]
    f = {"token_p50_ms": r["stream_token_ms"]["p50"], "token_p99_ms": r["stream_token_ms"]["p99"],
         "matmul_fraction": r["matmul_fraction"], "load_1min": out["hardware"]["load_average_1_5_15"][0]}
    if "stream_token_cpu_ms" in r:
        f["token_cpu_p50_ms"] = r["stream_token_cpu_ms"]["p50"]
        f["token_cpu_p99_ms"] = r["stream_token_cpu_ms"]["p99"]
    for k, v in r["offline"].items():
        f[f"clip_{k}_ms"] = v["clip_ms_p50"]
        if "clip_cpu_ms_p50" in v:
            f[f"clip_{k}_cpu_ms"] = v["clip_cpu_ms_p50"]
    return f


def bench(tree: Path, args: list[str]) -> dict:
    # run in the tree itself: `python -m` puts the working directory first on sys.path
    env = dict(os.environ, PYTHONPATH=str(tree))
    cmd = [sys.executable, "-m", "controller.cli", "bench", "model", *args]
    out = subprocess.run(cmd, cwd=tree, env=env, check=True, capture_output=True, text=True).stdout
    return figures(json.loads(out))


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("base", help="git revision of the baseline")
    p.add_argument("--rounds", type=int, default=3, help="alternations (default: 3)")
    argv = sys.argv[1:]
    cut = argv.index("--") if "--" in argv else len(argv)
    a = p.parse_args(argv[:cut])
    a.bench_args = argv[cut + 1:]  # for `reactor bench model`
    runs: dict[str, list[dict]] = {"base": [], "new": []}
    with tempfile.TemporaryDirectory(prefix="bench-ab-") as tmp:
        base = Path(tmp) / "base"
        subprocess.run(["git", "worktree", "add", "--detach", "-q", str(base), a.base], cwd=ROOT, check=True)
        try:
            for k in range(a.rounds):
                for side, tree in (("base", base), ("new", ROOT)):
                    runs[side].append(bench(tree, a.bench_args))
                    print(f"round {k + 1}/{a.rounds} {side}: {runs[side][-1]}", file=sys.stderr)
        finally:
            subprocess.run(["git", "worktree", "remove", "--force", str(base)], cwd=ROOT, check=False)
    med = {s: {k: round(statistics.median(r[k] for r in rs), 4) for k in rs[0]} for s, rs in runs.items()}
    ratio = {k: round(med["new"][k] / med["base"][k], 3) for k in med["new"]
             if k in med["base"] and med["base"][k] and k != "load_1min"}
    print(json.dumps({"base": a.base, "new": "working tree", "rounds": a.rounds, "bench_args": a.bench_args,
                      "median": med, "ratio_new_over_base": ratio, "runs": runs}, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
