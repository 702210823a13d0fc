"""Grouped bar charts drawn with PIL (no matplotlib): per class, one bar per method."""

from __future__ import annotations

from pathlib import Path

from PIL import Image, ImageDraw, ImageFont

COLOURS = [(60, 60, 60), (31, 119, 180), (255, 127, 14), (44, 160, 44), (214, 39, 40), (148, 103, 189),
           (140, 86, 75), (227, 119, 194), (127, 127, 127), (188, 189, 34)]


def grouped_bars(path: str | Path, title: str, classes: list[str], series: dict[str, list[float | None]],
                 ymax: float = 1.0, width: int = 1100, height: int = 420) -> Path:
    img = Image.new("RGB", (width, height), "white")
    d = ImageDraw.Draw(img)
    font = ImageFont.load_default()
    left, right, top, bottom = 50, 20, 40, 110
    pw, ph = width - left - right, height - top - bottom
    d.text((left, 10), title, fill="black", font=font)
    for k in range(6):  # grid and y labels
        y = top + ph - ph * k / 5
        d.line([(left, y), (left + pw, y)], fill=(225, 225, 225))
        d.text((5, y - 6), f"{ymax * k / 5:.1f}", fill="black", font=font)
    n, m = len(classes), len(series)
    group = pw / max(n, 1)
    bar = group * 0.8 / max(m, 1)
    for ci, c in enumerate(classes):
        x0 = left + ci * group + group * 0.1
        for si, vals in enumerate(series.values()):
            v = vals[ci]
            if v is None:
                continue
            h = ph * min(max(v, 0.0), ymax) / ymax
            d.rectangle([x0 + si * bar, top + ph - h, x0 + (si + 1) * bar - 1, top + ph], fill=COLOURS[si % 10])
        label = c if len(c) <= 16 else c[:15] + "."
        d.text((left + ci * group + 2, top + ph + 5 + (ci % 2) * 12), label, fill="black", font=font)
    lx = left
    for si, name in enumerate(series):  # legend
        d.rectangle([lx, height - 30, lx + 10, height - 20], fill=COLOURS[si % 10])
        d.text((lx + 14, height - 32), name, fill="black", font=font)
        lx += 24 + 7 * len(name)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    img.save(path)
    return path


def summary_bars(path: str | Path, panels: list[tuple[str, dict[str, float | None]]],
                 width: int = 1100, row_h: int = 22) -> Path:
    """Side-by-side horizontal bar panels, one bar per method, the value printed."""
    names = list(panels[0][1])
    font = ImageFont.load_default()
    label_w, top = 8 + 7 * max(len(n) for n in names), 30
    height = top + row_h * len(names) + 10
    img = Image.new("RGB", (width, height), "white")
    d = ImageDraw.Draw(img)
    pw = (width - label_w) // len(panels)
    for pi, (title, vals) in enumerate(panels):
        x0 = label_w + pi * pw
        d.text((x0, 8), title, fill="black", font=font)
        vmax = max((v for v in vals.values() if v is not None), default=1.0) or 1.0
        for ri, n in enumerate(names):
            y = top + ri * row_h
            if pi == 0:
                d.text((4, y + 4), n, fill="black", font=font)
            v = vals.get(n)
            if v is None:
                continue
            w = (pw - 70) * v / vmax
            d.rectangle([x0, y + 2, x0 + w, y + row_h - 4], fill=COLOURS[ri % 10])
            d.text((x0 + w + 4, y + 4), f"{v:.3g}", fill="black", font=font)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    img.save(path)
    return path


def result_plots(results: dict, out_dir: str | Path, split: str = "test") -> list[Path]:
    classes = results["evaluator"]["classes"]
    rows = results["rows"]
    made = []
    for key, title, fname in (("per_class_accuracy", "Evaluator accuracy per class (test-conditioned)", "eval_accuracy.png"),
                              ("success_per_class", "Interaction success per class (test-conditioned)", "eval_success.png")):
        series = {n: [r["splits"][split].get(key, {}).get(c) for c in classes]
                  for n, r in rows.items() if key in r["splits"].get(split, {})}
        if series:
            made.append(grouped_bars(Path(out_dir) / fname, title, classes, series))
    panels = [(f"{title} ({split}-conditioned)", {n: r["splits"][split].get(key, {}).get("mean")
                                                   for n, r in rows.items()})
              for key, title in (("fid", "FID (lower is better)"), ("accuracy", "Accuracy"))]
    if any(v is not None for v in panels[0][1].values()):
        panels.append(("Interaction success", {n: r["splits"][split].get("success")
                                               for n, r in rows.items()}))
        made.append(summary_bars(Path(out_dir) / "eval_summary.png", panels))
    return made
