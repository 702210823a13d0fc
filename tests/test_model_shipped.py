"""The shipped nano weights: they load with this code, and stream continuously."""

from pathlib import Path

import numpy as np
import pytest
import torch
from model_util import random_motion

from marrs.model import checkpoint, model_config
from marrs.model.streaming import StreamingReactor

torch.set_num_threads(1)
SHIPPED = Path(__file__).resolve().parents[1] / "marrs" / "weights" / "nano"
needs_weights = pytest.mark.skipif(not (SHIPPED / "model.safetensors").exists(),
                                   reason="no shipped weights yet (reactor train ship)")


@needs_weights
def test_shipped_nano_loads_with_this_code():
    model, meta = checkpoint.load(SHIPPED, expect=model_config("nano"))
    assert meta["stage"] == "generator"
    assert (SHIPPED / "MODEL_CARD.md").exists()


@needs_weights
def test_reactor_root_stays_continuous_across_reanchoring():
    """A 5.8 m walk forces re-anchoring; the root step at each one stays a few centimetres
    (the model shipped before the carried-over gap stepped 13-28 cm there). Measured at
    temperature 1.0, 0.7 and 0.3: re-anchoring steps median 5.0-5.2 cm at each (max 15, 8,
    6.8 cm), ordinary token-boundary steps median 3.1, 1.9 and 0.8 cm, so at the shipped
    0.3 a re-anchoring is the largest step of a walk (docs/results.md): bounded here in
    centimetres, not against the ordinary steps, which the calmer sampling made small."""
    model, _ = checkpoint.load(SHIPPED)
    actor = random_motion(480, seed=3, walk=0.012)
    s = StreamingReactor(model, seed=0, reanchor_distance=1.0)
    out, marks = [], []
    for k in range(0, len(actor), 4):
        before = s.reanchors
        out.append(s.push(actor[k:k + 4]))
        if s.reanchors > before:
            marks.append(k - 1)  # the step from the last frame before into the first after
    root = np.concatenate(out)[:, -1]
    step = np.linalg.norm(np.diff(root, axis=0), axis=-1)  # [m / frame]
    assert len(marks) >= 5, "the walk should force re-anchoring"
    jumps = step[marks]
    assert jumps.max() <= 0.08 and np.median(jumps) <= 0.06, jumps.round(3)


@needs_weights
def test_shipped_vae_reconstructs_the_bundled_reactors():
    """The UD-VAE inside the shipped weights keeps the bundled clips' reactors: joints within
    a few centimetres, and each reconstruction passes its class check where the real one does."""
    from marrs.data.labels import parse_label
    from marrs.data.regennet import iter_clips
    from marrs.kinematics import forward_kinematics
    from marrs.synth.actions import BY_LABEL
    from marrs.synth.checks import check
    from marrs.train.checkup import reconstruct

    model, _ = checkpoint.load(SHIPPED)
    clip_file = SHIPPED.parents[2] / "controller" / "data" / "demo_actor.h5"
    for clip in iter_clips(clip_file):
        rec = reconstruct(model, clip.actor, clip.reactor)
        err = np.linalg.norm(forward_kinematics(rec).positions - forward_kinematics(clip.reactor).positions, axis=-1)
        assert err[:, :22].mean() < 0.02, (clip.key, err[:, :22].mean())  # body joints [m]
        name = BY_LABEL[parse_label(clip.key)].name
        if check(name, clip.actor, clip.reactor).passed:
            assert check(name, clip.actor, rec).passed, clip.key
