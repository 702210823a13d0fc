"""Synthetic sessions: minutes of idling, walking, every interaction and aborted starts, as
physical as the clips (grounded, finite, bounded motion), the reactor calm while the actor
idles, the annotations true to the motion, the split cross-subject and all of it seeded."""

from __future__ import annotations

import json

import h5py
import numpy as np
import pytest

from controller.cli import main
from marrs.data.regennet import write_clips
from marrs.errors import DataError
from marrs.kinematics import forward_kinematics
from marrs.skeleton import JOINT_INDEX as J
from marrs.synth.actions import ACTIONS, action
from marrs.synth.checks import check
from marrs.synth.dataset import make_subjects
from marrs.synth.session import FADE, generate_session, idle_spans
from marrs.synth.sessions import FILES, attributes, iter_sessions, session_keys, synthesize_sessions
from marrs.synth.stage import Subject, palm_point

FPS = 30


@pytest.fixture(scope="module")
def written(tmp_path_factory):
    out = tmp_path_factory.mktemp("sessions")
    manifest = synthesize_sessions(out, 1, seed=3, subjects=6, workers=1, progress=False, splits=("test",))
    return out, manifest


@pytest.fixture(scope="module")
def rec(written):
    out, _ = written
    return next(iter_sessions(out / FILES["test"]))


def _short(seed, index=0):
    rng = np.random.default_rng([seed, 11])
    a, r = Subject.sample(1, rng), Subject.sample(2, rng)
    acts = (action("handshake"), action("wave"), action("push"))
    return a, r, generate_session(a, r, np.random.default_rng([seed, 12, index]), actions=acts,
                                  aborts=(1, 1), seconds=(20.0, 60.0))


def test_a_session_is_one_to_five_minutes_of_every_interaction_once(rec, written):
    assert 60.0 <= rec.seconds <= 300.0
    kinds = [n["kind"] for n in rec.segments]
    inter = [n["action"] for n in rec.segments if n["kind"] == "interaction"]
    assert sorted(inter) == sorted(a.name for a in ACTIONS)
    assert {"idle", "approach", "aborted"} <= set(kinds)
    assert all(n["action"] in ("handshake", "punch") for n in rec.segments if n["kind"] == "aborted")
    # Segments tile the session, each overlapping the next by the cross-fade.
    assert rec.segments[0]["start"] == 0 and rec.segments[-1]["end"] == len(rec.actor)
    for a, b in zip(rec.segments[:-1], rec.segments[1:], strict=True):
        assert b["start"] == a["end"] - FADE
    _, manifest = written
    assert manifest["sessions"][rec.key]["segments"] == rec.segments


def test_the_split_is_cross_subject(written, rec):
    _, split = make_subjects(3, 6)
    assert rec.actor_subject.id in split["test"] and rec.reactor_subject.id in split["test"]
    assert rec.actor_subject.id != rec.reactor_subject.id
    assert f"P{rec.actor_subject.id:03d}Q{rec.reactor_subject.id:03d}" in rec.key


@pytest.mark.parametrize("who", ["actor", "reactor"])
def test_session_motion_is_smooth_grounded_and_finite(rec, who):
    pose = getattr(rec, who)
    sub = rec.actor_subject if who == "actor" else rec.reactor_subject
    assert pose.dtype == np.float32 and np.all(np.isfinite(pose))
    p = forward_kinematics(pose, sub.skeleton()).positions
    body = p[:, :22]
    vel = np.linalg.norm(np.diff(body, axis=0), axis=-1) * FPS
    acc = np.linalg.norm(np.diff(body, 2, axis=0), axis=-1) * FPS ** 2
    jerk = np.linalg.norm(np.diff(body, 3, axis=0), axis=-1) * FPS ** 3
    assert vel.max() < 10.0 and acc.max() < 300.0 and jerk.max() < 20000.0, (vel.max(), acc.max(), jerk.max())
    feet = p[:, [J["left_foot"], J["right_foot"]]]
    assert feet[..., 1].min() > -0.005, "a foot below the ground"
    assert np.all(feet[..., 1].min(1) < 0.04), "a frame with no foot on the ground"
    # A planted foot does not slide, seams included: the lower foot's horizontal speed.
    low = np.argmin(feet[..., 1], axis=1)
    pts = feet[np.arange(len(p)), low][:, [0, 2]]
    same = low[1:] == low[:-1]
    slide = np.linalg.norm(np.diff(pts, axis=0), axis=-1)[same] * FPS
    assert np.percentile(slide, 99) < 0.5, np.percentile(slide, 99)


def test_the_reactor_is_calm_while_the_actor_idles(rec):
    pr = forward_kinematics(rec.reactor, rec.reactor_subject.skeleton()).positions
    spans = idle_spans(rec.segments)
    assert sum(e - s for s, e in spans) > 10 * FPS
    for s, e in spans:
        hands = np.linalg.norm(np.diff(pr[s:e, [J["left_wrist"], J["right_wrist"]]], axis=0), axis=-1) * FPS
        root = np.linalg.norm(np.diff(pr[s:e, 0], axis=0), axis=-1) * FPS
        assert hands.max() < 0.15 and root.max() < 0.05, (s, e, hands.max(), root.max())


def test_every_interaction_of_a_session_passes_its_check(rec):
    a, r = rec.actor_subject.skeleton(), rec.reactor_subject.skeleton()
    for n in rec.segments:
        if n["kind"] == "interaction":
            s, e = n["start"], n["end"]
            res = check(n["action"], rec.actor[s:e], rec.reactor[s:e], a, r)
            assert res.passed, f"{n['action']} ({n['mode']}) at {s}-{e}: {res.what}, got {res.figure:.3f}"


def test_interactions_happen_at_varied_distances_and_angles(rec):
    d = [n["distance"] for n in rec.segments if n["kind"] == "approach"]
    assert max(d) - min(d) > 0.8
    pa = rec.actor[:, -1, [0, 2]]
    pr = rec.reactor[:, -1, [0, 2]]
    bearing = np.degrees(np.arctan2(*(pa - pr).T))
    assert np.ptp(bearing) > 30


def _moved(p):
    """How far the right palm or the head is from where it started [m], (T,)."""
    pts = np.stack([palm_point(p, "right"), p[:, J["head"]]], 1)
    return np.linalg.norm(pts - pts[:1], axis=-1).max(1)


def test_an_aborted_start_is_answered_then_settles(rec):
    a, r = rec.actor_subject.skeleton(), rec.reactor_subject.skeleton()
    pa, pr = forward_kinematics(rec.actor, a).positions, forward_kinematics(rec.reactor, r).positions
    for n in (n for n in rec.segments if n["kind"] == "aborted"):
        s, e = n["start"], n["end"]

        ma, mr = _moved(pa[s:e]), _moved(pr[s:e])
        assert ma.max() > 0.2, f"{n['action']}: the actor barely starts ({ma.max():.2f} m)"
        assert mr.max() > 0.1, f"{n['action']}: the reactor does not begin to answer ({mr.max():.2f} m)"
        assert int(np.argmax(mr)) > int(np.argmax(ma)), "the reactor turns back before the actor"
        assert mr[-1] < 0.05, f"{n['action']}: the reactor does not settle ({mr[-1]:.2f} m off)"


def test_sessions_are_deterministic_under_a_seed():
    a, r, (A1, R1, n1) = _short(0)
    _, _, (A2, R2, n2) = _short(0)
    _, _, (A3, _, _) = _short(0, index=1)
    assert np.array_equal(A1, A2) and np.array_equal(R1, R2) and n1 == n2
    assert A1.shape != A3.shape or not np.array_equal(A1, A3)
    assert 20 <= len(A1) / FPS <= 60


def _short_file(path, sessions=1):
    arrays, attrs = {}, {}
    for k in range(sessions):
        a, r, (A, R, notes) = _short(5, k)
        key = f"session{k:04d}P001Q002"
        arrays[key], attrs[key] = np.concatenate([A, R], -1), attributes(notes, a, r)
    write_clips(path, arrays, key_attrs=attrs)
    return path


def test_a_file_without_sessions_is_refused_in_one_line(tmp_path, capsys):
    clips = tmp_path / "xsub.test.h5"
    write_clips(clips, {"S001C001P001R001A050": np.zeros((60, 56, 6), np.float32)})
    with pytest.raises(DataError, match="no sessions in this file"):
        session_keys(clips)
    capsys.readouterr()
    assert main(["eval", "sessions", "--data", str(clips)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "no sessions in this file" in err and str(clips) in err
    assert main(["eval", "sessions", "--data", str(tmp_path / "missing.h5")]) == 2
    assert "no such file" in capsys.readouterr().err


def test_a_session_with_broken_annotations_names_the_session(tmp_path):
    path = _short_file(tmp_path / "s.h5")
    with h5py.File(path, "r+") as f:
        f["session0000P001Q002"].attrs["actor"] = "{not json"
    with pytest.raises(DataError, match="session0000P001Q002"):
        list(iter_sessions(path))


def test_the_session_benchmark_streams_the_shipped_model(tmp_path, capsys):
    path = _short_file(tmp_path / "sessions.test.h5")
    out = tmp_path / "res"
    assert main(["eval", "sessions", "--data", str(path), "--threads", "1", "--out", str(out),
                 "--save", str(tmp_path / "streamed.h5")]) == 0
    res = json.loads(out.with_suffix(".json").read_text())
    s = res["summary"]
    assert s["sessions"] == 1 and s["interactions"] == 3 and s["real_success"] == 1.0
    assert 0.0 <= s["success"] <= 1.0 and 0.0 <= s["false_reactions"]["share"] <= 1.0
    assert s["false_reactions"]["threshold_hands_m"] > 0 and s["reanchors"]["total"] >= 0
    assert set(s["per_class"]) == {"handshake", "wave", "push"}
    streamed = next(iter_sessions(tmp_path / "streamed.h5"))
    real = next(iter_sessions(path))
    assert np.array_equal(streamed.actor, real.actor) and streamed.segments == real.segments
    assert not np.array_equal(streamed.reactor, real.reactor)
    assert "wrote" in capsys.readouterr().out
    # Judged again from the saved stream (no model), the figures are the same.
    assert main(["eval", "sessions", "--data", str(path), "--judge", str(tmp_path / "streamed.h5"),
                 "--out", str(tmp_path / "again")]) == 0
    again = json.loads((tmp_path / "again.json").read_text())
    assert again["summary"] == s
    assert main(["eval", "sessions", "--data", str(path), "--skip", "1"]) == 2
    assert "--skip 1" in capsys.readouterr().err
    # --model PATH,KEY=VALUE streams with that sampling option, and says so
    from controller.model_stage import SHIPPED
    assert main(["eval", "sessions", "--data", str(path), "--threads", "1", "--model", f"{SHIPPED},steps=2",
                 "--out", str(tmp_path / "two"), "--save", str(tmp_path / "two.h5")]) == 0
    two = json.loads((tmp_path / "two.json").read_text())
    assert two["sampling"]["steps"] == 2 and res["sampling"]["steps"] != 2
    assert not np.array_equal(next(iter_sessions(tmp_path / "two.h5")).reactor, streamed.reactor)
    # --placed starts the stream from where the real reactor stands, and says so
    assert main(["eval", "sessions", "--data", str(path), "--threads", "1", "--placed",
                 "--out", str(tmp_path / "placed"), "--save", str(tmp_path / "placed.h5")]) == 0
    assert json.loads((tmp_path / "placed.json").read_text())["placed"] and not res["placed"]
    near = lambda g: np.linalg.norm(g[0, -1, [0, 2]] - real.reactor[0, -1, [0, 2]])  # noqa: E731
    assert near(next(iter_sessions(tmp_path / "placed.h5")).reactor) < near(streamed.reactor)
