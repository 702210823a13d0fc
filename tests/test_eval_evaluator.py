"""The evaluator network: input layout and its refusals, the graphs, checkpoints,
batched forward kinematics, and the success checks through it."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from model_util import random_motion

from marrs.eval import checkpoint
from marrs.eval.errors import EvaluatorCheckpointError, LayoutError
from marrs.eval.evaluator import Evaluator, EvaluatorConfig, pair_input
from marrs.eval.graph import N_NODES, N_PARTS, joint_adjacency, part_adjacency, part_pooling
from marrs.eval.kinematics import forward_kinematics
from marrs.kinematics import forward_kinematics as reference_fk
from marrs.rotations import axis_angle_to_6d
from marrs.skeleton import Skeleton

torch.set_num_threads(1)


def _cfg(**kw) -> EvaluatorConfig:
    return EvaluatorConfig(labels=(49, 50, 57), class_names=("a", "b", "c"), window=24, **kw)


def _pair(b: int = 3, t: int = 24) -> tuple[np.ndarray, np.ndarray]:
    a = np.stack([random_motion(t, seed=i) for i in range(b)])
    r = np.stack([random_motion(t, seed=100 + i) for i in range(b)])
    r[..., -1, 2] += 1.0
    return a, r


def test_pair_input_layout():
    a, r = _pair()
    x = pair_input(a, r).numpy()
    assert x.shape == (3, 6, 24, N_NODES)
    np.testing.assert_allclose(x[1, :, 5, 56 + 3], axis_angle_to_6d(r[1, 5, 3].astype(np.float64)), atol=1e-6)
    np.testing.assert_allclose(x[1, :3, 7, 111], r[1, 7, 55] - a[1, 0, 55], atol=1e-6)  # reactor translation
    np.testing.assert_allclose(x[1, :3, 0, 55], 0.0, atol=1e-7)  # actor's frame-0 root is the origin
    assert np.all(x[:, 3:, :, [55, 111]] == 0)  # translation padded to 6 channels


def test_evaluator_refuses_wrong_layouts():
    m = Evaluator(_cfg()).eval()
    a, r = _pair()
    stacked = np.concatenate([a, r], -1)
    with pytest.raises(LayoutError, match=r"stacked clip \[T, 56, 6\]"):
        m.embed(stacked, stacked)
    with pytest.raises(LayoutError, match="windows of 24 frames"):
        m.embed(a[:, :20], r[:, :20])
    with pytest.raises(LayoutError, match=r"\(B, T, 56, 3\)"):
        m.embed(a[..., :55, :], r[..., :55, :])
    with pytest.raises(LayoutError, match="differ in shape"):
        m.embed(a, r[:2])
    bad = r.copy()
    bad[1, 4, 7, 0] = np.nan
    with pytest.raises(LayoutError, match="sample 1, frame 4"):
        m.embed(a, bad)
    with pytest.raises(LayoutError, match=r"expected \(B, 6, T, 112\)"):
        m(torch.zeros(2, 6, 24, 56))
    assert issubclass(LayoutError, ValueError)


def test_evaluator_outputs_and_labels():
    m = Evaluator(_cfg()).eval()
    a, r = _pair(5)
    feats, pred = m.embed(a, r, batch=2)
    assert feats.shape == (5, 256) and np.isfinite(feats).all()
    assert set(pred.tolist()) <= {49, 50, 57}
    f2, _ = m.embed(a, r, batch=5)
    np.testing.assert_allclose(feats, f2, atol=1e-5)  # batching does not change features


def test_evaluator_sees_the_reactor():
    m = Evaluator(_cfg()).eval()
    a, r = _pair(2)
    f1, _ = m.embed(a, r)
    f2, _ = m.embed(a, r + np.float32(0.3))
    assert np.abs(f1 - f2).max() > 1e-4


def test_graphs():
    a = joint_adjacency()
    assert a.shape == (4, N_NODES, N_NODES)
    np.testing.assert_allclose(a[0].sum(0), 1.0)  # self partition
    cols = a[1].sum(0)
    assert set(np.round(cols, 6)) <= {0.0, 1.0}  # normalised incoming weights
    assert a[3, 0, 56] > 0 and a[3, 56, 0] > 0  # pelvis - pelvis across persons
    assert part_adjacency().shape == (4, N_PARTS, N_PARTS)
    np.testing.assert_allclose(part_pooling().sum(0), 1.0)
    assert (part_pooling() > 0).sum() == N_NODES  # every joint in exactly one part


def test_checkpoint_round_trip(tmp_path):
    m = Evaluator(_cfg()).eval()
    with torch.no_grad():
        for p in m.parameters():
            p.add_(0.01 * torch.randn_like(p))
    checkpoint.save(tmp_path / "ev", m, {"note": "test"})
    m2, meta = checkpoint.load(tmp_path / "ev")
    assert meta == {"note": "test"} and m2.cfg == m.cfg
    a, r = _pair()
    np.testing.assert_allclose(m.embed(a, r)[0], m2.embed(a, r)[0], atol=1e-6)
    with pytest.raises(EvaluatorCheckpointError, match="train-evaluator"):
        checkpoint.load(tmp_path / "missing")


def test_batched_fk_matches_reference():
    poses = np.stack([random_motion(10, seed=i) for i in range(2)])
    skels = [Skeleton.default(1.6), Skeleton.default(1.85, {"arms": 1.05})]
    got = forward_kinematics(poses, np.stack([s.offsets for s in skels]))
    for i, s in enumerate(skels):
        ref = reference_fk(poses[i], s)
        np.testing.assert_allclose(got.positions[i], ref.positions, atol=1e-9)
        np.testing.assert_allclose(got.rotations[i], ref.rotations, atol=1e-9)
