"""Rerun recordings: `reactor replay REC --rrd` and `--rrd` on a session write an .rrd
that rerun reads back with the session's content (robot bodies at the commanded poses,
skeletons, latency, stages, clamps, state, events)."""

from __future__ import annotations

import os
import subprocess
import sys
from collections import defaultdict
from pathlib import Path

import numpy as np
import pytest
from model_util import micro_config, random_model  # noqa: E402

from controller.errors import ControllerError  # noqa: E402
from controller.sources.replay import load_actor  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
CLIP = "controller/data/demo_actor.h5"


@pytest.fixture(scope="module")
def session(tmp_path_factory):
    """A short session's recording and the rrd its --rrd wrote."""
    import torch

    from controller import session_options as so
    from controller.session import run_session

    torch.set_num_threads(1)
    d = tmp_path_factory.mktemp("rrd")
    actor, _ = load_actor(CLIP, ["S001C001P005R019A058"])
    np.savez(d / "a.npz", actor=actor[:60])
    rep, _ = run_session(so.SessionOptions(so.SourceOptions(str(d / "a.npz")), robot="op3", model=so.ModelOptions(worker=False),
                                        sinks=so.SinkOptions(sim_mode="pinned"),
                                        outputs=so.OutputOptions(record=str(d / "s.jsonl"), rrd=str(d / "s.rrd"),
                                                              video=so.VideoOptions(width=160, height=120)),
                                        run=so.RunOptions(virtual_time=True)),
                         given=(random_model(micro_config()), False))
    return d, rep


def read_rrd(path):
    """{entity: [(session time [s] or None for static, {column: value})]}."""
    from rerun.chunk import RrdReader

    out = defaultdict(list)
    for ch in RrdReader(str(path)).stream():
        b = ch.to_record_batch()
        cols = {n: b.column(n).to_pylist() for n in b.schema.names if ":" in n}
        times = b.column("session").to_pylist() if "session" in b.schema.names else [None] * b.num_rows
        for i, t in enumerate(times):
            out[str(ch.entity_path)].append((None if t is None else t.total_seconds() if hasattr(t, "total_seconds")
                                            else t * 1e-9, {k: v[i] for k, v in cols.items()}))
    return out


def test_a_session_with_rrd_writes_what_it_recorded(session):
    from controller.sinks.recorder import read_recording

    d, rep = session
    assert rep["rrd"]["rrd"] == str(d / "s.rrd") and rep["rrd"]["bytes"] > 10_000
    rec = read_recording(d / "s.jsonl")
    rrd = read_rrd(d / "s.rrd")
    n = len(rec.q)
    assert rep["rrd"]["commands"] == n == rep["commands"]
    # the robot: a static mesh per body, then its pose at every command
    bodies = [e for e in rrd if e.startswith("/world/robot/")]
    assert len(bodies) == rep["rrd"]["bodies"] >= 15
    root = "/world/robot/body_link"  # op3's floating base: at the commanded root
    static = [c for t, c in rrd[root] if t is None]
    assert len(static[0]["Mesh3D:vertex_positions"]) >= 8 and len(static[0]["Mesh3D:triangle_indices"]) >= 12
    poses = sorted((t, c) for t, c in rrd[root] if t is not None)
    assert len(poses) == n
    np.testing.assert_allclose([t for t, _ in poses], rec.q_t, atol=1e-6)
    np.testing.assert_allclose([c["Transform3D:translation"][0] for _, c in poses], rec.root[:, :3], atol=1e-5)
    np.testing.assert_allclose([c["Transform3D:quaternion"][0] for _, c in poses], rec.root[:, [4, 5, 6, 3]],
                               atol=1e-5)  # (x, y, z, w)
    # latency, stages and clamps as time series, one point per command that has them
    lat = [c["Scalars:scalars"][0] for _, c in sorted(rrd["/latency/ms"])]
    np.testing.assert_allclose(lat, [v * 1e3 for v in rec.latency if v is not None], rtol=1e-6)
    assert len(rrd["/stages/safety"]) == n and len(rrd["/safety/rate_limited"]) == n
    assert sorted(rrd["/safety/rate_limited"])[-1][1]["Scalars:scalars"][0] == rep["safety"].get("rate_limited", 0)
    # skeletons: the actor at every command, the reactor where a command carried one
    assert len(rrd["/world/actor"]) == n
    assert len(rrd["/world/reactor"]) == int((rec.q_index >= 0).sum())
    assert len(rrd["/world/actor"][0][1]["LineStrips3D:strips"]) == 54
    # the state and the events as logs
    states = [c["TextLog:text"][0] for _, c in sorted(rrd["/state"], key=lambda x: x[0])]
    from controller.telemetry import mode_of

    modes = [mode_of(w, False) for w in rec.state]
    changes = [n for n in range(len(modes)) if n == 0 or modes[n] != modes[n - 1]]
    assert states == [f"{modes[n]} (watchdog: {rec.state[n]})" for n in changes]
    assert len(rrd["/events"]) == len(rec.events)


def test_replay_rrd_from_the_command_line(session, tmp_path):
    d, rep = session
    out = tmp_path / "r.rrd"
    env = {**os.environ, "MUJOCO_GL": "egl", "PYTHONPATH": str(ROOT)}
    r = subprocess.run([sys.executable, "-m", "controller.cli", "replay", str(d / "s.jsonl"), "--rrd", str(out)],
                       cwd=ROOT, env=env, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert f"wrote {out}: {rep['commands']} commands" in r.stdout and "rerun " in r.stdout
    assert not (d / "s.mp4").exists()  # --rrd alone: no video
    a, b = read_rrd(out), read_rrd(d / "s.rrd")
    assert a.keys() == b.keys() and len(a["/latency/ms"]) == len(b["/latency/ms"])


def test_a_recording_without_commands_is_refused(tmp_path):
    from controller.sinks.recorder import Recorder, read_recording
    from controller.sinks.rerun import write_rrd

    r = Recorder(tmp_path / "e.jsonl", {"robot": "op3", "joint_names": [], "fps": 30.0})
    r.close({})
    with pytest.raises(ControllerError, match="no joint commands"):
        write_rrd(read_recording(tmp_path / "e.jsonl"), tmp_path / "e.rrd")
    assert not (tmp_path / "e.rrd").exists()
