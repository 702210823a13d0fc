"""Rows trained with several seeds as one row each: `python -m marrs.eval.seeds TABLE.json`.

A results JSON (`reactor eval` / `reactor eval merge`) whose rows are named ROW/sSEED
(scripts/ablations.sh) becomes one row per ROW: per metric and split, the mean over seeds
of each run's mean, the 95 % Student-t interval over the seeds (training variance), and
the mean of the runs' sampling intervals (ci95 over repeats). Rows without a seed suffix
(Real, the shipped model) are kept as they are, with no seed interval. Writes OUT.json and
OUT.md.
"""

from __future__ import annotations

import argparse
import json
import re
from pathlib import Path
from typing import Any

import numpy as np
from scipy import stats as scistats

from marrs.eval.errors import EvalError

METRICS = ("fid", "accuracy", "diversity", "multimodality", "ape_hands", "ave_hands", "ape_root", "ave_root")
_SEED = re.compile(r"^(?P<row>.+)/s(?P<seed>\d+)$")


def seed_interval(values: list[float]) -> float:
    """Half-width of the 95 % t-interval of the mean of `values` (0 for one value)."""
    if len(values) < 2:
        return 0.0
    return float(scistats.t.ppf(0.975, len(values) - 1) * np.std(values, ddof=1) / np.sqrt(len(values)))


def over_seeds(results: dict[str, Any]) -> dict[str, Any]:
    groups: dict[str, list[tuple[int, dict]]] = {}
    for name, row in results.get("rows", {}).items():
        m = _SEED.match(name)
        groups.setdefault(m["row"] if m else name, []).append((int(m["seed"]) if m else -1, row))
    if not groups:
        raise EvalError("no rows in the results")
    out: dict[str, Any] = {}
    for name, runs in groups.items():
        row: dict[str, Any] = {"seeds": sorted(s for s, _ in runs if s >= 0), "splits": {}}
        for split in runs[0][1].get("splits", {}):
            cells = {}
            for metric in (*METRICS, "success"):
                vals = [r["splits"][split].get(metric) for _, r in runs]
                if any(v is None for v in vals):
                    continue
                means = [v["mean"] if isinstance(v, dict) else float(v) for v in vals]
                sampling = [v.get("ci95", 0.0) for v in vals if isinstance(v, dict)]
                cells[metric] = {"mean": float(np.mean(means)), "seed_ci95": seed_interval(means),
                                 "sampling_ci95": float(np.mean(sampling)) if sampling else None,
                                 "per_seed": means}
            row["splits"][split] = cells
        out[name] = row
    return {"source": results.get("merged_from"), "protocol": results.get("protocol"), "rows": out}


def markdown(table: dict[str, Any], split: str = "test") -> str:
    cols = ("fid", "accuracy", "multimodality", "ape_root", "ave_hands", "success")
    head = "| row | seeds | " + " | ".join(cols) + " |\n|---|---|" + "---|" * len(cols) + "\n"
    lines = []
    for name, row in table["rows"].items():
        cells = []
        for c in cols:
            v = row["splits"].get(split, {}).get(c)
            if v is None:
                cells.append("")
                continue
            s = f"{v['mean']:.3f}" if c != "fid" else f"{v['mean']:.2f}"
            if row["seeds"]:
                s += f" ± {v['seed_ci95']:.3f} (seeds)"
            if v["sampling_ci95"]:
                s += f" ± {v['sampling_ci95']:.3f} (sampling)"
            cells.append(s)
        lines.append(f"| {name} | {len(row['seeds']) or '-'} | " + " | ".join(cells) + " |")
    return (f"{split}-conditioned; ± are 95 % intervals, over training seeds (Student t) and over "
            f"sampling repeats (mean over seeds)\n\n" + head + "\n".join(lines) + "\n")


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m marrs.eval.seeds", description=__doc__.split("\n\n")[1])
    p.add_argument("json", help="a results JSON with rows named ROW/sSEED")
    p.add_argument("--out", default="runs/ablation/seeds", help="output stem (default: runs/ablation/seeds)")
    a = p.parse_args(argv)
    table = over_seeds(json.loads(Path(a.json).read_text()))
    out = Path(a.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.with_suffix(".json").write_text(json.dumps(table, indent=1) + "\n")
    out.with_suffix(".md").write_text(markdown(table))
    print(f"wrote {out.with_suffix('.json')} and {out.with_suffix('.md')}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
