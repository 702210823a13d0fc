"""Are generated reactions the right kind? The synthetic data's per-class checks
(marrs.synth.checks: hands meet in a handshake, the head leaves a punch's path, ...) run on
reactions the model generates for test-split actors, beside the real reactors' pass rate
and that of the UD-VAE's reconstructions of them (the most the generator can reach)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import torch

from marrs.data.clips import ClipSkeletons
from marrs.data.labels import parse_label
from marrs.data.regennet import iter_clips, list_keys
from marrs.model.model import MARRS
from marrs.model.streaming import StreamingReactor
from marrs.skeleton import TRANSL_ROW
from marrs.synth.checks import check
from marrs.synth.dataset import load_manifest


def stream_clip(model: MARRS, actor: np.ndarray, seed: int) -> np.ndarray:
    s = StreamingReactor(model, seed=seed)
    out = s.push(actor)
    pad = (-len(actor)) % model.r
    if pad:
        out = np.concatenate([out, s.push(np.repeat(actor[-1:], pad, 0))])
    return out[: len(actor)]


@torch.inference_mode()
def reconstruct(model: MARRS, actor: np.ndarray, reactor: np.ndarray) -> np.ndarray:
    """The UD-VAE's reconstruction of a clip's reactor (T, 56, 3), in the actor's frame as
    in training (whole clip, padded to whole tokens by repeating its last frame)."""
    t, pad = len(reactor), (-len(reactor)) % model.r
    x = np.concatenate([reactor, np.repeat(reactor[-1:], pad, 0)])[None]
    anchor = actor[None, 0, TRANSL_ROW]
    p = next(model.parameters())
    feats = {u: torch.as_tensor(f, device=p.device, dtype=p.dtype)
             for u, f in model.pose_features(x, anchor).items()}
    return model.features_to_pose(model.decode(model.encode(feats)), anchor)[0, :t]


def class_checks(model: MARRS, test_file: str | Path, per_class: int = 5, seed: int = 0
                 ) -> dict[str, Any]:
    """Per class, over `per_class` test clips: how many generated reactors pass the class
    check, how many real ones do, how many of the VAE's reconstructions of the real ones,
    and how many a frozen reactor does (the real reactor's first frame held still: what a
    check grants for doing nothing)."""

    test_file = Path(test_file)
    manifest = load_manifest(test_file.parent)
    skeletons = ClipSkeletons(test_file)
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
        sa, sr = skeletons(clip.key)
        gen = stream_clip(model, clip.actor, seed + i)
        frozen = np.repeat(clip.reactor[:1], len(clip.reactor), 0)
        row = out.setdefault(name, {"clips": 0, "generated": 0, "real": 0, "reconstructed": 0, "frozen": 0})
        row["clips"] += 1
        row["generated"] += int(check(name, clip.actor, gen, sa, sr).passed)
        row["real"] += int(check(name, clip.actor, clip.reactor, sa, sr).passed)
        rec = reconstruct(model, clip.actor, clip.reactor)
        row["reconstructed"] += int(check(name, clip.actor, rec, sa, sr).passed)
        row["frozen"] += int(check(name, clip.actor, frozen, sa, sr).passed)
    total = {k: sum(r[k] for r in out.values()) for k in ("clips", "generated", "real", "reconstructed", "frozen")}
    return {"per_class": out, "total": total}
