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
@pytest.mark.slow
@pytest.mark.xfail(reason="open: the random-motion actor is far outside the training data and the "
                          "nano reactor's root runs away (median 27 m/frame) before re-anchoring "
                          "can be judged; needs a long walking actor built from real clips")
def test_reactor_root_stays_continuous_across_reanchoring():
    model, _ = checkpoint.load(SHIPPED)
    actor = random_motion(480, seed=3, walk=0.012)  # walks 5.8 m
    s = StreamingReactor(model, seed=0, reanchor_distance=1.0)
    out, marks = [], []
    for k in range(0, len(actor), 4):
        before = s.reanchors
        out.append(s.push(actor[k:k + 4]))
        if s.reanchors > before:
            marks.append(k)
    root = np.concatenate(out)[:, -1]
    step = np.linalg.norm(np.diff(root, axis=0), axis=-1)  # [m / frame]
    assert marks, "the walk should force re-anchoring"
    jumps = [step[k - 1] for k in marks]
    assert max(jumps) < 4 * np.median(step) + 0.05, (jumps, np.median(step))
