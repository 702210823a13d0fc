"""Diffusion sampling keeps tokens in range even when the noise predictor is off."""

from pathlib import Path

import numpy as np
import pytest
import torch

from marrs.model.diffusion import X0_CLIP, Schedule, sample

SHIPPED = Path(__file__).resolve().parents[1] / "marrs" / "weights" / "nano"


@pytest.mark.parametrize("method", ["ddim", "ddpm"])
def test_a_slightly_wrong_predictor_cannot_blow_tokens_up(method):
    # At the first step sqrt(alpha-bar) ~ 0.0125 (sigma 80): a 5% epsilon error makes x0 ~ 4 x_t.
    eps = lambda x, t, k: x * 0.95  # noqa: E731
    x = sample(eps, Schedule(1000), (64, 16), method=method, steps=10, temperature=1.0,
               generator=torch.Generator().manual_seed(0), device=torch.device("cpu"),
               dtype=torch.float32)
    assert torch.isfinite(x).all() and x.abs().max() <= X0_CLIP + 1e-4


@pytest.mark.skipif(not (SHIPPED / "config.json").exists(), reason="no shipped weights")
def test_shipped_model_keeps_the_reactor_near_the_actor():
    from marrs.data.regennet import read_clips
    from marrs.model import checkpoint
    from marrs.model.sampling import generate

    torch.set_num_threads(1)
    model, _ = checkpoint.load(SHIPPED)
    clip = read_clips(Path(__file__).resolve().parents[1] / "controller" / "data" / "demo_actor.h5")[1]
    out = generate(model, clip.actor[:60], mode="causal", seed=0)
    gap = np.linalg.norm(out[:, 55, [0, 2]] - clip.actor[:60, 55, [0, 2]], axis=-1)
    assert gap.max() < 3.0, f"the reactor's root is {gap.max():.1f} m from the actor's"
