"""Are generated reactions the right kind? The synthetic data's per-class checks
(marrs.synth.checks: hands meet in a handshake, the head leaves a punch's path, ...) run on
reactions the model generates for test-split actors, beside the real reactors' pass rate."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from marrs.data.labels import parse_label
from marrs.data.regennet import iter_clips, list_keys
from marrs.model.model import MARRS
from marrs.model.streaming import StreamingReactor


def stream_clip(model: MARRS, actor: np.ndarray, seed: int) -> np.ndarray:
    s = StreamingReactor(model, seed=seed)
    out = s.push(actor)
    pad = (-len(actor)) % model.r
    if pad:
        out = np.concatenate([out, s.push(np.repeat(actor[-1:], pad, 0))])
    return out[: len(actor)]


def class_checks(model: MARRS, test_file: str | Path, per_class: int = 5, seed: int = 0
                 ) -> dict[str, Any]:
    """Per class, over `per_class` test clips: how many generated reactors pass the class
    check, how many real ones do, and how many a frozen reactor does (the real reactor's
    first frame held still: what a check grants for doing nothing)."""
    from marrs.synth.checks import check
    from marrs.synth.dataset import load_manifest, subject_skeletons

    test_file = Path(test_file)
    manifest = load_manifest(test_file.parent)
    if manifest is None:
        return {}
    names = {c["label"]: c["name"] for c in manifest["classes"]}
    chosen: dict[int, list[str]] = {}
    for key in list_keys(test_file):
        lab = parse_label(key)
        if lab in names and len(chosen.setdefault(lab, [])) < per_class:
            chosen[lab].append(key)
    keys = [k for ks in chosen.values() for k in ks]
    out: dict[str, Any] = {}
    for i, clip in enumerate(iter_clips(test_file, keys)):
        name = names[clip.label]
        sa, sr = (subject_skeletons(manifest, clip.key) if clip.key in manifest["clips"]
                  else (None, None))
        gen = stream_clip(model, clip.actor, seed + i)
        frozen = np.repeat(clip.reactor[:1], len(clip.reactor), 0)
        row = out.setdefault(name, {"clips": 0, "generated": 0, "real": 0, "frozen": 0})
        row["clips"] += 1
        row["generated"] += int(check(name, clip.actor, gen, sa, sr).passed)
        row["real"] += int(check(name, clip.actor, clip.reactor, sa, sr).passed)
        row["frozen"] += int(check(name, clip.actor, frozen, sa, sr).passed)
    total = {k: sum(r[k] for r in out.values()) for k in ("clips", "generated", "real", "frozen")}
    return {"per_class": out, "total": total}
