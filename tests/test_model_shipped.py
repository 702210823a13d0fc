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
    """A 5.8 m walk forces re-anchoring; the root step at each one is within the steps the
    stream makes at ordinary token boundaries (without the carried-over gap it was 13-28
    cm against a median boundary step of 2.5 cm)."""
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
    others = np.delete(step[3::4], [(m - 3) // 4 for m in marks])  # other token boundaries
    assert jumps.max() <= others.max(), (jumps.round(3), others.max())
    assert np.median(jumps) < 3 * np.median(others), (jumps.round(3), np.median(others))
