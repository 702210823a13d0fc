"""Rows trained with several seeds as one row each: `python -m marrs.eval.seeds TABLE.json`.

A results JSON (`reactor eval` / `reactor eval merge`) whose rows are named ROW/sSEED
(scripts/ablations.sh) becomes one row per ROW: per metric and split, the mean over seeds
of each run's mean, the 95 % Student-t interval over the seeds (training variance), and
the mean of the runs' sampling intervals (ci95 over repeats). Rows without a seed suffix
(Real, the shipped model) are kept as they are, with no seed interval. With `--reference
ROW` (default marrs, where the table has it) every other seeded row is compared with it on test FID and success:
the difference of the means and Welch's t-test over the seeds (each run one sample), a
claim "confirmed" where the ablation is worse at p < 0.05, "refuted" where it is better,
"not separable" otherwise or with fewer than two seeds a side. Writes OUT.json and OUT.md.
"""

from __future__ import annotations

import argparse
import json
import re
import sys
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


LOWER_BETTER = {"fid": True, "success": False}


def compare(table: dict[str, Any], reference: str, split: str = "test", alpha: float = 0.05) -> dict:
    """Each seeded row against `reference` (see the module doc): per metric the difference
    (row - reference), Welch's p over the seeds and the verdict for the paper's claim that
    the reference's component helps."""
    ref = table["rows"].get(reference)
    if ref is None or not ref["seeds"]:
        raise EvalError(f"reference row {reference!r} is not a seeded row; seeded rows: "
                        f"{', '.join(n for n, r in table['rows'].items() if r['seeds']) or 'none'}")
    out = {}
    for name, row in table["rows"].items():
        if name == reference or not row["seeds"]:
            continue
        cells = {}
        for metric, lower in LOWER_BETTER.items():
            a = row["splits"].get(split, {}).get(metric)
            b = ref["splits"].get(split, {}).get(metric)
            if a is None or b is None:
                continue
            diff = a["mean"] - b["mean"]
            p = None
            if len(a["per_seed"]) >= 2 and len(b["per_seed"]) >= 2:
                p = float(scistats.ttest_ind(a["per_seed"], b["per_seed"], equal_var=False).pvalue)
            worse = diff > 0 if lower else diff < 0
            verdict = ("not separable" if p is None or not p < alpha
                       else "confirmed" if worse else "refuted")
            cells[metric] = {"diff": float(diff), "p": p, "verdict": verdict,
                             "seeds": [len(a["per_seed"]), len(b["per_seed"])]}
        out[name] = cells
    return {"reference": reference, "split": split, "alpha": alpha, "rows": out}


def claims_markdown(claims: dict[str, Any]) -> str:
    head = (f"Against {claims['reference']} ({claims['split']}-conditioned; Welch's t over seeds, "
            f"a claim confirmed where the ablation is worse at p < {claims['alpha']}):\n\n"
            "| row | seeds (row, reference) | FID diff | p | FID verdict | success diff | p | success verdict |\n"
            "|---|---|---|---|---|---|---|---|\n")
    lines = []
    for name, cells in claims["rows"].items():
        f, s = cells.get("fid", {}), cells.get("success", {})
        fmt = lambda c, k: "" if not c or c.get(k) is None else f"{c[k]:+.3f}" if k == "diff" else f"{c[k]:.3f}"  # noqa: E731
        seeds = (f or s).get("seeds", ["", ""])
        lines.append(f"| {name} | {seeds[0]}, {seeds[1]} | {fmt(f, 'diff')} | {fmt(f, 'p')} | {f.get('verdict', '')} "
                     f"| {fmt(s, 'diff')} | {fmt(s, 'p')} | {s.get('verdict', '')} |")
    return head + "\n".join(lines) + "\n"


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
    p.add_argument("--reference", default=None,
                   help="the seeded row every other one is compared with (default: marrs where "
                        "the table has it seeded; '' for no comparison)")
    a = p.parse_args(argv)
    try:
        table = over_seeds(json.loads(Path(a.json).read_text()))
        md = markdown(table)
        ref = a.reference
        if ref is None:
            ref = "marrs" if table["rows"].get("marrs", {}).get("seeds") else ""
        if ref:
            table["claims"] = compare(table, ref)
            md += "\n" + claims_markdown(table["claims"])
    except EvalError as e:
        print(f"{a.json}: {e}", file=sys.stderr)
        return 2
    out = Path(a.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.with_suffix(".json").write_text(json.dumps(table, indent=1) + "\n")
    out.with_suffix(".md").write_text(md)
    print(f"wrote {out.with_suffix('.json')} and {out.with_suffix('.md')}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
