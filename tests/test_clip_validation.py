"""One validation of a clip, shared by every command: the same bad input is refused with
the same message by generate, retarget, run, send and dataset info; a clip too short to
answer is refused by run instead of ending silently with 0 commands."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from marrs.data.labels import parse_label
from marrs.data.regennet import check_motion
from marrs.errors import DataError


def motion(t=40):
    a = np.zeros((t, 56, 6), np.float32)
    a[:, :55, :] = 0.05
    a[:, 55, 1] = a[:, 55, 4] = 0.9
    return a


@pytest.mark.parametrize("fix, match", [
    (lambda a: a.__setitem__((3, 55, 0), 1e6), r"actor root at frame 3 is 1e\+06 m from the origin; at most 100 m"),
    (lambda a: a.__setitem__((5, 55, 3), -300.0), r"reactor root at frame 5 is 300 m"),
    (lambda a: a.__setitem__((2, 7, 1), 9.0), r"actor frame 2, row 7 rotates 9 rad"),
    (lambda a: a.__setitem__((1, 2, 2), np.nan), r"non-finite value at frame 1, row 2, channel 2"),
])
def test_check_motion_names_frame_row_and_limit(fix, match):
    a = motion()
    fix(a)
    with pytest.raises(DataError, match=match):
        check_motion(a, "clip.npy")
    with pytest.raises(DataError, match="at least 5 needed"):
        check_motion(motion(4), "x", min_frames=5)


def test_labels_outside_the_classes_are_refused():
    assert parse_label("s02_Hug_4") == 4 and parse_label("S001C001P001R001A058") == 57
    with pytest.raises(DataError, match=r"label 9 is not a Chi3D class; the classes are 0 Grab"):
        parse_label("s02_Hug_9")
    with pytest.raises(DataError, match=r"A000 is not an NTU120 class \(A001..A120\)"):
        parse_label("S001C001P001R001A000")


def run_cli(*args):
    return subprocess.run([sys.executable, "-m", "controller.cli", *args], capture_output=True, text=True,
                          timeout=300)


@pytest.fixture(scope="module")
def far_root(tmp_path_factory):
    d = tmp_path_factory.mktemp("bad")
    a = motion()
    a[10, 55, 0] = 1e6
    np.save(d / "far.npy", a)
    import h5py

    with h5py.File(d / "far.h5", "w") as f:  # written raw: write_clips itself refuses it
        f["S001C001P001R001A058"] = a
    return d


@pytest.mark.parametrize("cmd", [
    ["generate", "--actor", "{d}/far.npy", "--out", "{d}/g.h5"],
    ["retarget", "{d}/far.npy", "--robot", "op3", "--out", "{d}/rt", "--no-video"],
    ["run", "--source", "{d}/far.npy", "--fast", "--rt-priority", "0"],
    ["send", "{d}/far.npy", "--to", "127.0.0.1:9"],
    ["view", "{d}/far.h5", "--out", "{d}/v.mp4"],
])
def test_every_command_refuses_a_root_a_thousand_km_away_with_one_message(far_root, cmd):
    r = run_cli(*[c.format(d=far_root) for c in cmd])
    assert r.returncode == 2, (r.stdout[-500:], r.stderr[-1500:])
    assert "root at frame 10 is 1e+06 m from the origin; at most 100 m" in r.stderr


def test_dataset_info_refuses_a_chi3d_label_outside_its_classes(tmp_path):
    import h5py

    with h5py.File(tmp_path / "xsub.train.h5", "w") as f:
        f["s02_Hug_12"] = motion()
    r = run_cli("dataset", "info", str(tmp_path / "xsub.train.h5"))
    assert r.returncode == 2 and "label 12 is not a Chi3D class" in r.stderr, r.stderr[-1000:]


def test_run_refuses_a_clip_shorter_than_the_models_lookahead(tmp_path):
    np.save(tmp_path / "short.npy", motion(3))
    r = run_cli("run", "--source", str(tmp_path / "short.npy"), "--fast", "--rt-priority", "0")
    assert r.returncode == 2 and "3 frame(s)" in r.stderr and "at least 4 frames" in r.stderr, r.stderr[-1500:]


def test_generate_says_a_clip_is_shorter_than_the_models_lookahead(tmp_path):
    np.save(tmp_path / "short.npy", motion(3))
    r = run_cli("generate", "--actor", str(tmp_path / "short.npy"), "--out", str(tmp_path / "g.h5"))
    assert r.returncode == 0, r.stderr[-1500:]
    assert "3 frame(s), fewer than the model's lookahead (4 frames" in r.stderr, r.stderr[-1500:]


def test_run_shows_progress_on_a_clip(tmp_path):
    np.save(tmp_path / "clip.npy", motion(120))
    r = run_cli("run", "--source", str(tmp_path / "clip.npy"), "--fast", "--rt-priority", "0", "--robot", "op3")
    assert r.returncode == 0, r.stderr[-1500:]
    assert "run: " in r.stderr and "/120 [" in r.stderr, r.stderr[-1500:]
