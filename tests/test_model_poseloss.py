"""The VAE's joint-position loss: forward kinematics in torch that agrees with the numpy
kinematics, zero for a perfect reconstruction, and a gradient that reaches the features."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from model_util import random_motion

from marrs.data.features import to_features
from marrs.data.stats import FeatureStats
from marrs.kinematics import forward_kinematics
from marrs.model.poseloss import PoseLoss
from marrs.skeleton import HAND_JOINTS, JOINT_INDEX, TRANSL_ROW


@pytest.fixture(scope="module")
def setup():
    pose = random_motion(24, seed=3)
    pose[:, :TRANSL_ROW] *= 4.0  # large rotations: the arms swing far
    f = to_features(pose, np.zeros(3))
    rng = np.random.default_rng(0)
    stats = FeatureStats({"body": rng.normal(size=153).astype(np.float32) * 0.1,
                          "hands": rng.normal(size=180).astype(np.float32) * 0.1},
                         {"body": rng.uniform(0.5, 2.0, 153).astype(np.float32),
                          "hands": rng.uniform(0.5, 2.0, 180).astype(np.float32)})
    x = {u: torch.as_tensor(stats.normalise(u, getattr(f, u)))[None].double() for u in ("body", "hands")}
    return pose, stats, x


def test_positions_match_the_numpy_forward_kinematics(setup):
    pose, stats, x = setup
    pl = PoseLoss(stats)
    at_origin = pose.copy()
    at_origin[:, TRANSL_ROW] = 0.0
    fk = forward_kinematics(at_origin)
    body = pl.positions("body", x["body"].float())[0].double().numpy()
    assert np.abs(body - fk.positions[:, :25]).max() < 1e-4  # float32
    hands = pl.positions("hands", x["hands"].float())[0].double().numpy()
    for k, j in enumerate(HAND_JOINTS):  # fingers in their wrist's frame
        w = JOINT_INDEX["left_wrist"] if j < 40 else JOINT_INDEX["right_wrist"]
        local = np.einsum("tji,tj->ti", fk.rotations[:, w], fk.positions[:, j] - fk.positions[:, w])
        assert np.abs(hands[:, k] - local).max() < 1e-4


def test_zero_for_a_perfect_reconstruction_and_a_gradient_otherwise(setup):
    _, stats, x = setup
    pl = PoseLoss(stats)
    x = {u: v.float() for u, v in x.items()}
    assert pl(x, x, 0.5).item() == 0.0
    noisy = {u: (v + 0.05 * torch.randn_like(v)).requires_grad_(True) for u, v in x.items()}
    loss = pl(noisy, x, 0.5)
    loss.backward()
    assert loss.item() > 0
    assert all(torch.isfinite(v.grad).all() and v.grad.abs().sum() > 0 for v in noisy.values())
