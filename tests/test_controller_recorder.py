"""The session recording survives a SIGKILL mid-session, and replays to video."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from controller.sinks.recorder import Recorder, read_recording

ROOT = Path(__file__).resolve().parents[1]


def commands_in(path: Path) -> int:
    try:
        return path.read_bytes().count(b'"kind":"command"')
    except OSError:
        return 0


def test_recording_survives_sigkill_and_renders(tmp_path):
    rec = tmp_path / "session.jsonl"
    env = dict(os.environ)
    p = subprocess.Popen([sys.executable, "-m", "controller.cli", "run", "--source",
                          "controller/data/demo_actor.h5", "--robot", "op3", "--loop", "--fast",
                          "--seconds", "120", "--record", str(rec)],
                         cwd=ROOT, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 90
        while commands_in(rec) < 40 and time.monotonic() < deadline and p.poll() is None:
            time.sleep(0.1)
        assert commands_in(rec) >= 40, "the session never got going"
    finally:
        p.send_signal(signal.SIGKILL)
        p.wait(timeout=10)
    r = read_recording(rec)
    assert r.end is None  # killed: no end record
    assert r.header["robot"] == "op3" and len(r.q) >= 40 and len(r.actor) >= 40
    assert np.isfinite(r.q).all() and r.q.shape[1] == len(r.header["joint_names"])
    out = tmp_path / "replay.mp4"
    subprocess.run([sys.executable, "-m", "controller.cli", "replay", str(rec), "--out", str(out),
                    "--width", "160", "--height", "120", "--every", "20"],
                   cwd=ROOT, env=env, check=True, timeout=120, capture_output=True)
    assert out.stat().st_size > 1000


def test_a_torn_last_line_is_skipped(tmp_path):
    path = tmp_path / "r.jsonl"
    r = Recorder(path, {"robot": "op3", "joint_names": ["a", "b"]})
    r.command(0.0, 0, np.zeros(2), np.zeros(7), 0.1, {}, "streaming")
    r.event(0.1, "something")
    r._fd, fd = -1, r._fd  # simulate a crash: no end record
    os.write(fd, b'{"kind":"command","t":0.2,"q":"AAA')
    os.close(fd)
    got = read_recording(path)
    assert got.torn and len(got.q) == 1 and got.events[0]["what"] == "something" and got.end is None


def test_replay_says_how_a_recording_ends(tmp_path):
    """An intact recording of a killed session is not "torn"; a cut last line is."""
    from controller.cli.replay import _ending
    from controller.sinks.recorder import Recorder, read_recording

    r = Recorder(tmp_path / "k.jsonl", {"robot": "op3", "joint_names": ["a"]})
    r.event(0.1, "start")
    os.close(r._fd)  # the process dies here: no end line, nothing cut
    rec = read_recording(tmp_path / "k.jsonl")
    assert "no end line" in _ending(rec) and "intact" in _ending(rec) and "torn" not in _ending(rec)
    with open(tmp_path / "k.jsonl", "ab") as f:
        f.write(b'{"kind": "ev')
    assert "torn" in _ending(read_recording(tmp_path / "k.jsonl"))
