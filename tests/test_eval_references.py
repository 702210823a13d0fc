"""Non-learned references, joint errors and interaction success on synthetic clips."""

from __future__ import annotations

import numpy as np
import pytest

from marrs.eval.clipset import ClipSet
from marrs.eval.joint_errors import joint_errors
from marrs.eval.kinematics import forward_kinematics
from marrs.eval.references import _SWAP, MirrorActor, NearestNeighbour
from marrs.eval.success import passed
from marrs.kinematics import forward_kinematics as reference_fk
from marrs.skeleton import JOINT_INDEX
from marrs.synth.actions import BY_NAME
from marrs.synth.checks import check
from marrs.synth.dataset import clip_key
from marrs.synth.generate import generate
from marrs.synth.stage import Subject


@pytest.fixture(scope="module")
def synth(tmp_path_factory):
    """12 synthetic clips (3 classes x 4) written in the ReGenNet layout."""
    from marrs.data.regennet import write_clips

    rng = np.random.default_rng(0)
    subjects = [Subject.sample(i + 1, rng) for i in range(4)]
    clips, skels = {}, {}
    for i in range(12):
        action = BY_NAME[("handshake", "punch", "wave")[i % 3]]
        s = generate(action, subjects[i % 4], subjects[(i + 1) % 4], rng)
        key = clip_key(i, i % 4 + 1, action.code)
        clips[key] = np.concatenate([s.actor, s.reactor], -1)
        skels[key] = (subjects[i % 4].skeleton(), subjects[(i + 1) % 4].skeleton())
    path = tmp_path_factory.mktemp("synth") / "xsub.train.h5"
    write_clips(path, clips)
    return ClipSet.load(path), skels


def test_mirror_is_a_reflection_facing_the_actor(synth):
    clips, _ = synth
    w = clips.windows(np.arange(3), np.zeros(3, dtype=int), 40)
    r = MirrorActor(clips).react(w, "test", 0)
    pa, pr = reference_fk(w.actor[0]).positions, reference_fk(r[0]).positions
    d = pr[:, _SWAP] - pa  # each mirrored joint lies across one plane from its twin
    n = d / np.linalg.norm(d, axis=-1, keepdims=True)
    np.testing.assert_allclose(n, np.broadcast_to(n[0, 0], n.shape), atol=1e-5)
    mid = (pr[:, _SWAP] + pa) / 2
    np.testing.assert_allclose((mid - mid[0, 0]) @ n[0, 0], 0.0, atol=1e-5)
    np.testing.assert_allclose(pr[..., 1], pa[:, _SWAP, 1], atol=1e-5)  # heights kept: plane is vertical
    assert np.all(np.linalg.norm(w.actor[:, 0, 55] - r[:, 0, 55], axis=-1) > 0.5)


def test_nn_returns_the_clip_itself_unless_left_out(synth):
    clips, _ = synth
    nn = NearestNeighbour(clips, 40, stride=10, dims=8)
    w = clips.windows(np.arange(6), np.zeros(6, dtype=int), 40)
    hit = nn.query(w.actor)
    assert np.all(nn.idx[hit] == w.index) and np.all(nn.start[hit] == 0)
    np.testing.assert_allclose(nn.react(w, "test", 0), w.reactor, atol=1e-4)
    left_out = nn.react(w, "train", 0)  # train-conditioned: the own clip is excluded
    assert np.all(nn.idx[nn.query(w.actor, exclude=w.index)] != w.index)
    assert np.abs(left_out - w.reactor).max() > 0.01


def test_success_matches_the_synthetic_checks(synth):
    clips, skels = synth
    n = len(clips)
    w = clips.windows(np.arange(n), np.zeros(n, dtype=int), 60)
    a_off = np.stack([skels[k][0].offsets for k in clips.keys])
    r_off = np.stack([skels[k][1].offsets for k in clips.keys])
    mirror = MirrorActor(clips).react(w, "test", 0)
    for reactor in (w.reactor, mirror):
        got = passed(forward_kinematics(w.actor, a_off), forward_kinematics(reactor, r_off), reactor, w.labels)
        names = {50 - 1: "punch", 58 - 1: "handshake", 23 - 1: "wave"}
        want = [check(names[int(c)], w.actor[i], reactor[i], *skels[clips.keys[i]]).passed
                for i, c in enumerate(w.labels)]
        assert got.tolist() == want


def test_joint_errors():
    rng = np.random.default_rng(0)
    truth = rng.normal(size=(2, 10, 55, 3))
    assert all(v == 0 for v in joint_errors(truth, truth).values())
    shifted = truth + np.array([0.3, 0.0, 0.4])  # a constant 0.5 m offset: no velocity error
    e = joint_errors(shifted, truth)
    assert e["ape_hands"] == pytest.approx(0.5) and e["ape_root"] == pytest.approx(0.5)
    assert e["ave_hands"] == pytest.approx(0.0, abs=1e-12) and e["avevar_root"] == pytest.approx(0.0, abs=1e-12)
    moving = truth.copy()
    moving[:, :, JOINT_INDEX["pelvis"]] += np.arange(10)[None, :, None] * np.array([0.01, 0.0, 0.0])
    assert joint_errors(moving, truth, fps=30)["ave_root"] == pytest.approx(0.3)  # 1 cm/frame at 30 fps
