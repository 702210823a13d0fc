"""`reactor dataset synth|info|stats` and `reactor view` as a user runs them."""

import subprocess
import sys

import h5py
import imageio.v2 as imageio
import numpy as np
import pytest

from controller.cli import main


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    out = tmp_path_factory.mktemp("ds")
    assert main(["dataset", "synth", "--out", str(out), "--train", "12", "--test", "12", "--workers", "1"]) == 0
    return out


def test_info_on_our_directory(data, capsys):
    assert main(["dataset", "info", str(data)]) == 0
    text = capsys.readouterr().out
    assert "train:" in text and "test:" in text and "12 clips" in text
    assert "handshaking" in text and "finger-guessing game" in text
    assert "non-finite values 0" in text and "40 subjects (20 train / 20 test)" in text


def test_info_on_a_plain_regennet_file(tmp_path, capsys):
    path = tmp_path / "xsub.train.h5"
    with h5py.File(path, "w") as f:
        f["S001C001P001R001A058"] = np.zeros((70, 56, 6), np.float32)
    assert main(["dataset", "info", str(path), "--json"]) == 0
    assert '"clips": 1' in capsys.readouterr().out


def test_stats_beside_a_real_file(data, tmp_path):
    path = tmp_path / "xsub.train.h5"
    path.write_bytes((data / "xsub.train.h5").read_bytes())
    assert main(["dataset", "stats", str(path)]) == 0
    assert (tmp_path / "feature_stats.npz").exists()


def test_view_writes_a_video_of_both_people(data, tmp_path):
    out = tmp_path / "clip.mp4"
    assert main(["view", str(data / "xsub.train.h5"), "--index", "3", "--out", str(out), "--size", "160x120"]) == 0
    with imageio.get_reader(out) as reader:
        frames = list(reader.iter_data())
    assert len(frames) >= 60 and frames[0].shape == (120, 160, 3)
    img = np.asarray(frames[len(frames) // 2], dtype=int)
    blue = ((img[..., 2] > img[..., 0] + 60) & (img[..., 2] > 120)).sum()
    red = ((img[..., 0] > img[..., 2] + 60) & (img[..., 0] > 120)).sum()
    assert blue > 30 and red > 30  # the actor is drawn blue, the reactor red
    gif = tmp_path / "clip.gif"
    assert main(["view", str(data / "xsub.test.h5"), "--index", "0", "--out", str(gif), "--size", "96x72",
                 "--view", "top"]) == 0
    assert gif.stat().st_size > 1000


def test_bad_input_is_one_clear_line(data, tmp_path):
    r = subprocess.run([sys.executable, "-m", "controller.cli", "view", str(data / "xsub.train.h5"),
                        "--key", "S999C001P001R001A058"], capture_output=True, text=True)
    assert r.returncode == 2
    assert "no clip 'S999C001P001R001A058'" in r.stderr and "Traceback" not in r.stderr
    r = subprocess.run([sys.executable, "-m", "controller.cli", "dataset", "info", str(tmp_path / "none")],
                       capture_output=True, text=True)
    assert r.returncode == 2 and "no such file or directory" in r.stderr


def test_contact_sheet_has_one_cell_per_class(data, tmp_path):
    out = tmp_path / "sheet.png"
    assert main(["dataset", "sheet", str(data / "xsub.train.h5"), "--out", str(out), "--cell", "80x60"]) == 0
    img = imageio.imread(out)
    assert img.shape == (3 * 60, 4 * 80, 3)  # 12 classes in a 4-wide grid
