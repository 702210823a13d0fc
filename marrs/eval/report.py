"""The results as markdown tables in the paper's formats (Table 1: FID, Acc., Div.,
Multimod. train- and test-conditioned; Table 6: APE/AVE hands and root), plus success
rates per class and the budget and seed of every row."""

from __future__ import annotations

from typing import Any

from marrs.eval.errors import EvalError


def _cell(s: dict[str, Any] | None, key: str, digits: int, interval: str) -> str:
    if s is None or key not in s:
        return "-"
    v = s[key]
    return f"{v['mean']:.{digits}f} ± {v[interval]:.{digits}f}"


def table1(results: dict[str, Any], interval: str = "ci95") -> str:
    splits = results["protocol"]["splits"]
    head = ["Method"] + [f"{m} ({sp})" for sp in splits for m in ("FID↓", "Acc.↑", "Div.→", "Multimod.→")]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for name, row in results["rows"].items():
        cells = [name]
        for sp in splits:
            s = row["splits"].get(sp)
            cells += [_cell(s, "fid", 2, interval), _cell(s, "accuracy", 3, interval),
                      _cell(s, "diversity", 2, interval), _cell(s, "multimodality", 2, interval)]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def table6(results: dict[str, Any], split: str = "test", interval: str = "ci95") -> str:
    head = ["Method", "APE hands [m]↓", "AVE hands [m/s]↓", "APE root [m]↓", "AVE root [m/s]↓", "Success↑"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for name, row in results["rows"].items():
        s = row["splits"].get(split)
        if s is None:
            continue
        succ = f"{s['success']:.3f}" if "success" in s else "-"
        lines.append("| " + " | ".join([name, _cell(s, "ape_hands", 3, interval), _cell(s, "ave_hands", 3, interval),
                                        _cell(s, "ape_root", 3, interval), _cell(s, "ave_root", 3, interval),
                                        succ]) + " |")
    return "\n".join(lines)


def per_class(results: dict[str, Any], key: str, split: str = "test") -> str:
    rows = results["rows"]
    classes = results["evaluator"]["classes"]
    have = [n for n in rows if key in rows[n]["splits"].get(split, {})]
    if not have:
        return ""
    lines = ["| Class | " + " | ".join(have) + " |", "|" + "---|" * (len(have) + 1)]
    for c in classes:
        vals = [rows[n]["splits"][split][key].get(c) for n in have]
        lines.append(f"| {c} | " + " | ".join("-" if v is None else f"{v:.3f}" for v in vals) + " |")
    return "\n".join(lines)


def rows_table(results: dict[str, Any]) -> str:
    lines = ["| Method | Kind | Setting | Budget | Seed | Generate [s] | Evaluate [s] |", "|---|---|---|---|---|---|---|"]
    for name, row in results["rows"].items():
        d, t = row["describe"], row["time_s"]
        lines.append(f"| {name} | {d.get('kind', '')} | {d.get('setting', '')} | {d.get('budget', '')} | "
                     f"{d.get('seed', '')} | {t['generate']} | {t['evaluate']} |")
    return "\n".join(lines)


def markdown(results: dict[str, Any]) -> str:
    p = results["protocol"]
    hw = results["hardware"]
    out = [f"Protocol: {p['samples']} samples x {p['repeats']} repeats per split, diversity "
           f"{p['diversity_pairs']} pairs, multimodality {p['multimodality_pairs']} pairs per class, seed "
           f"{p['seed']}; APE/AVE and success on the first {p['kinematic_repeats']} repeats. ± = 95% "
           f"confidence interval of the mean (1.96 std / sqrt(repeats)); ReGenNet's ±1.96 var is in the JSON.",
           "", table1(results), "", "Test-conditioned joint errors (paper Table 6) and interaction success:", "",
           table6(results), "", "Rows:", "", rows_table(results), "",
           f"Wall time {results['wall_s']} s on {hw.get('cpus_online', hw.get('cores'))} cores "
           f"({hw['torch_threads']} torch threads, load average "
           f"{hw.get('load_average_1_5_15', hw.get('load_average'))}); shared work {results['shared_time_s']}."]
    for key, title in (("per_class_accuracy", "Per-class accuracy (test-conditioned)"),
                       ("success_per_class", "Per-class interaction success (test-conditioned)")):
        t = per_class(results, key)
        if t:
            out += ["", f"{title}:", "", t]
    return "\n".join(out) + "\n"


def _evaluator_digest(ev: dict[str, Any]) -> str | None:
    """The evaluator's weights digest: recorded (`sha256`), else read from its folder."""
    from marrs.eval.checkpoint import digest

    return ev.get("sha256") or (digest(ev["checkpoint"]) if ev.get("checkpoint") else None)


def _same_evaluator(a: dict[str, Any], b: dict[str, Any]) -> bool:
    if a.get("checkpoint") == b.get("checkpoint") and a.get("sha256") == b.get("sha256"):
        return True
    da, db = _evaluator_digest(a), _evaluator_digest(b)
    return da is not None and da == db


def _evaluator_label(ev: dict[str, Any]) -> str:
    return f"{ev.get('checkpoint')} (weights {_evaluator_digest(ev) or 'not found'})"


def merge(docs: list[dict[str, Any]], names: list[str]) -> dict[str, Any]:
    """One table from results evaluated in separate runs (`reactor eval merge`): they saw
    the same draws only when protocol, data and evaluator match; rows kept in order."""
    base = docs[0]
    for f, d in zip(names[1:], docs[1:], strict=True):
        for key in ("protocol", "data"):
            if d[key] != base[key]:
                raise EvalError(f"{f}: {key} {d[key]} differs from {names[0]}'s {base[key]}; rows of "
                                f"different protocols cannot share a table")
        if not _same_evaluator(d["evaluator"], base["evaluator"]):
            raise EvalError(f"{f}: evaluated with {_evaluator_label(d['evaluator'])}, {names[0]} with "
                            f"{_evaluator_label(base['evaluator'])}; rows scored by different evaluators "
                            "cannot share a table")
    merged = {**base, "rows": {}, "wall_s": round(sum(d["wall_s"] for d in docs), 1), "merged_from": list(names)}
    for d in docs:
        merged["rows"].update(d["rows"])
    return merged
