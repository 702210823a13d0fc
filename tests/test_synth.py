"""The synthetic interactions: every class really happens, the reaction follows the actor,
motion is smooth and grounded, the split is cross-subject, and all of it is seeded."""

import json

import numpy as np
import pytest

from marrs.data.labels import parse_label
from marrs.data.regennet import read_clips
from marrs.kinematics import forward_kinematics
from marrs.skeleton import JOINT_INDEX as J
from marrs.synth.actions import ACTIONS, action
from marrs.synth.checks import check, shown_shape
from marrs.synth.dataset import make_subjects, subject_skeletons, synthesize
from marrs.synth.generate import generate
from marrs.synth.stage import Subject

SEEDS = range(3)


def _sample(name, seed):
    rng = np.random.default_rng([seed, 11])
    a, r = Subject.sample(1, rng), Subject.sample(2, rng)
    return a, r, generate(action(name), a, r, rng)


@pytest.fixture(scope="module")
def samples():
    return {(a.name, s): _sample(a.name, s) for a in ACTIONS for s in SEEDS}


def test_at_least_twelve_classes_with_modes():
    assert len(ACTIONS) >= 12
    assert len({a.label for a in ACTIONS}) == len(ACTIONS)
    assert all(len(a.modes) >= 2 for a in ACTIONS)


@pytest.mark.parametrize("name", [a.name for a in ACTIONS])
def test_the_interaction_happens(samples, name):
    for s in SEEDS:
        a, r, smp = samples[(name, s)]
        res = check(name, smp.actor, smp.reactor, a.skeleton(), r.skeleton())
        assert res.passed, f"{name} seed {s} ({smp.mode}): {res.what}, got {res.figure:.3f}"


def test_handshake_hands_meet_within_8cm(samples):
    for s in SEEDS:
        a, r, smp = samples[("handshake", s)]
        pa = forward_kinematics(smp.actor, a.skeleton()).positions
        pr = forward_kinematics(smp.reactor, r.skeleton()).positions
        palm = lambda p: p[:, J["right_wrist"]] + 0.6 * (p[:, J["right_middle1"]] - p[:, J["right_wrist"]])  # noqa: E731
        d = np.linalg.norm(palm(pa) - palm(pr), axis=-1)
        assert (d < 0.08).sum() >= 10


def test_finger_guessing_shows_the_sampled_shape():
    seen = set()
    for s in range(12):
        a, r, smp = _sample("finger_guessing", s)
        shown = shown_shape(smp.reactor)
        assert shown == smp.mode, f"seed {s}: mode {smp.mode}, the hand shows {shown!r}"
        seen.add(smp.mode)
    assert seen == {"rock", "paper", "scissors"}


def test_punch_dodge_goes_away_from_the_actual_fist():
    for s in range(12):
        a, r, smp = _sample("punch", s)
        res = check("punch", smp.actor, smp.reactor, a.skeleton(), r.skeleton())
        if smp.mode.startswith("dodge"):
            assert res.figure > 0.10, f"seed {s}: head moved {res.figure:.3f} m off the punch line"


def test_reaction_starts_after_a_human_delay():
    for s in SEEDS:
        a, r, smp = _sample("wave", s)
        assert 0.15 <= smp.delay <= 0.40
        pa = forward_kinematics(smp.actor, a.skeleton()).positions
        pr = forward_kinematics(smp.reactor, r.skeleton()).positions
        ya = pa[:, J["right_wrist"], 1] - pa[0, J["right_wrist"], 1]
        yr = np.maximum(*(pr[:, J[f"{h}_wrist"], 1] - pr[0, J[f"{h}_wrist"], 1] for h in ("left", "right")))
        ta, tr = np.argmax(ya > 0.1), np.argmax(yr > 0.1)
        assert tr - ta >= 0.15 * 30 - 1, f"seed {s}: actor's hand rose at frame {ta}, reactor's at {tr}"


def test_motion_is_smooth_grounded_and_finite(samples):
    for (name, s), (a, r, smp) in samples.items():
        assert 60 <= smp.actor.shape[0] <= 150
        for pose, sub in ((smp.actor, a), (smp.reactor, r)):
            assert np.all(np.isfinite(pose))
            p = forward_kinematics(pose, sub.skeleton()).positions
            body = p[:, :22]
            vel = np.linalg.norm(np.diff(body, axis=0), axis=-1) * 30
            acc = np.linalg.norm(np.diff(body, 2, axis=0), axis=-1) * 900
            jerk = np.linalg.norm(np.diff(body, 3, axis=0), axis=-1) * 27000
            assert vel.max() < 10.0, f"{name}/{s}: joint speed {vel.max():.1f} m/s"
            assert acc.max() < 300.0, f"{name}/{s}: acceleration {acc.max():.0f} m/s^2"
            assert jerk.max() < 20000.0, f"{name}/{s}: jerk {jerk.max():.0f} m/s^3"
            feet = p[:, [J["left_foot"], J["right_foot"]], 1]
            assert feet.min() > -0.005, f"{name}/{s}: a foot below the ground"
            assert np.all(feet.min(1) < 0.04), f"{name}/{s}: no foot on the ground"


def test_hands_never_inside_the_torso(samples):
    spine = [0, J["spine1"], J["spine2"], J["spine3"], J["neck"]]
    for (name, s), (a, r, smp) in samples.items():
        for pose, sub in ((smp.actor, a), (smp.reactor, r)):
            sk = sub.skeleton()
            p = forward_kinematics(pose, sk).positions
            for side in ("left", "right"):
                w = p[:, J[f"{side}_wrist"]]
                best = np.inf
                for j0, j1 in zip(spine[:-1], spine[1:], strict=True):
                    A, B = p[:, j0], p[:, j1]
                    u = np.clip(np.sum((w - A) * (B - A), -1) / np.sum((B - A) ** 2, -1), 0, 1)
                    best = min(best, np.linalg.norm(w - (A + u[:, None] * (B - A)), axis=-1).min())
                assert best > 0.08 * sk.scale, f"{name}/{s}: {side} wrist {best:.3f} m from the spine"


def test_generation_is_deterministic():
    for name in ("hug", "point"):
        _, _, x = _sample(name, 5)
        _, _, y = _sample(name, 5)
        np.testing.assert_array_equal(x.actor, y.actor)
        np.testing.assert_array_equal(x.reactor, y.reactor)
    _, _, z = _sample("hug", 6)
    assert z.actor.shape != x.actor.shape or not np.array_equal(z.actor, x.actor)


def test_subjects_differ_and_split_cross_subject():
    subs, split = make_subjects(0, 40)
    assert not set(split["train"]) & set(split["test"])
    assert len(split["train"]) == len(split["test"]) == 20
    heights = [s.height for s in subs]
    assert max(heights) - min(heights) > 0.2
    assert len({s.tempo for s in subs}) == 40


@pytest.fixture(scope="module")
def small_dataset(tmp_path_factory):
    out = tmp_path_factory.mktemp("synth")
    m = synthesize(out, train=24, test=12, seed=3, workers=2, progress=False)
    return out, m


def test_dataset_layout_manifest_and_workers_agree(small_dataset, tmp_path):
    out, m = small_dataset
    train = read_clips(out / "xsub.train.h5")
    test = read_clips(out / "xsub.test.h5")
    assert len(train) == 24 and len(test) == 12
    assert {c.label for c in train} == {a.label for a in ACTIONS}
    names = {a.label: a.name for a in ACTIONS}
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["seed"] == 3 and manifest["files"]["train"]["clips"] == 24
    for c in train + test:
        meta = manifest["clips"][c.key]
        assert names[parse_label(c.key)] == meta["action"]
        assert meta["mode"] in next(a.modes for a in ACTIONS if a.name == meta["action"])
        pool = manifest["split_subjects"][meta["split"]]
        assert meta["actor"] in pool and meta["reactor"] in pool
        sa, sr = subject_skeletons(manifest, c.key)
        assert sa.height == pytest.approx(manifest["subjects"][str(meta["actor"])]["height"])
    assert (out / "feature_stats.npz").exists()
    # One worker or two: the same bytes.
    synthesize(tmp_path, train=24, test=12, seed=3, workers=1, progress=False)
    for a, b in zip(train, read_clips(tmp_path / "xsub.train.h5"), strict=True):
        assert a.key == b.key
        np.testing.assert_array_equal(a.stacked(), b.stacked())
