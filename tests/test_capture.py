"""The camera path through the real MediaPipe, in the capture environment (`make capture`):
photographs bundled with scikit-image, a video made from one driving `reactor run`, an
absent camera. Skipped, with the reason, where that environment is not built."""

import json
import os
import subprocess
import sys

import pytest

from controller.capture.env import ENV_DIR, HOW
from controller.clock import RealClock
from controller.errors import ControllerError
from controller.sources import open_source

PY = ENV_DIR / "bin" / "python"
needs_env = pytest.mark.skipif(not PY.exists(), reason=HOW)


def capture_env(*args, timeout=600):
    env = {**os.environ, "PYTHONPATH": os.getcwd()}
    return subprocess.run([str(PY), *args], capture_output=True, text=True, timeout=timeout, env=env)


def lines(out: str) -> list[dict]:
    return [json.loads(s) for s in out.splitlines() if s.startswith("{")]


@needs_env
def test_photographs_of_people_through_mediapipe():
    r = capture_env("-m", "controller.capture.photos", "--skimage", "astronaut", "camera", "coffee")
    assert r.returncode == 0, r.stderr[-2000:]
    got = {d["image"]: d for d in lines(r.stdout)}
    for name in ("astronaut.png", "camera.png"):
        d = got[name]
        assert d["person"] and d["frames"] == 1, d
        for side in ("left", "right"):
            arm = d[f"{side}_arm"]
            # a bone whose landmarks are seen points where they point; a hidden one rests
            if arm["upper_arm_seen"]:
                assert arm["upper_arm_deg"] < 1.0, (name, side, arm)
            if arm["forearm_seen"]:
                assert arm["forearm_deg"] < 1.0, (name, side, arm)
    assert any(got["camera.png"][f"{s}_arm"]["forearm_seen"] for s in ("left", "right"))
    coffee = got["coffee.png"]  # a cup of coffee: nobody, so no frame and a clear status
    assert not coffee["person"] and coffee["frames"] == 0
    assert coffee["status"].startswith("no person in view")


@needs_env
def test_an_absent_camera_is_one_line_naming_the_device():
    r = capture_env("-m", "controller.cli", "capture", "--camera", "9", "--to", "127.0.0.1:9", timeout=120)
    assert r.returncode == 2
    err = [s for s in r.stderr.splitlines() if s.strip()]
    assert err == ["reactor capture: error: camera 9: cannot open /dev/video9 (absent, or busy with "
                   "another program)"], r.stderr


@needs_env
def test_a_file_that_is_not_a_video_is_one_line_naming_it(tmp_path):
    bad = tmp_path / "person.mp4"
    bad.write_bytes(b"not a video at all" * 100)
    r = capture_env("-m", "controller.cli", "capture", "--video", str(bad), "--to", "127.0.0.1:9", timeout=120)
    assert r.returncode == 2
    err = [s for s in r.stderr.splitlines() if s.strip()]
    assert err == [f"reactor capture: error: video {bad}: cannot be opened (not a video, or a codec "
                   "OpenCV lacks)"], r.stderr


def test_camera_sources_say_how_to_build_the_environment(monkeypatch):
    monkeypatch.setenv("REACTOR_CAPTURE_PYTHON", "/nonexistent/python")
    with pytest.raises(ControllerError, match="make capture"):
        open_source("camera:0", RealClock())
    with pytest.raises(ControllerError, match="device number"):
        open_source("camera:front", RealClock())


@needs_env
def test_a_video_of_a_person_drives_reactor_run(tmp_path):
    """A video made from a bundled photograph -> capture (real MediaPipe, paced like a
    camera) -> UDP frames -> reactor run -> the simulated OP3, to the end of the video."""
    video, report = tmp_path / "person.mp4", tmp_path / "report.json"
    r = capture_env("-m", "controller.capture.photos", "--skimage", "camera", "--video-out", str(video),
                    "--seconds", "4")
    assert r.returncode == 0 and video.exists(), r.stderr[-2000:]
    env = {**os.environ, "PYTHONPATH": os.getcwd()}
    run = subprocess.run([sys.executable, "-m", "controller.cli", "run", "--source", f"video:{video}",
                          "--robot", "op3", "--sink", "sim", "--seconds", "120", "--rt-priority", "0",
                          "--report", str(report)], capture_output=True, text=True, timeout=600, env=env)
    assert run.returncode == 0, run.stderr[-3000:]
    rep = json.loads(report.read_text())
    assert rep["stopped_by"] == "end of stream"
    src = rep["source"]
    assert src["capture_exit"] == 0 and "capture_failure" not in src
    cap = src["capture"]
    assert cap["frames_with_person"] >= 1 and cap["packets"] >= 1
    assert src["received"] == cap["packets"]  # every packet the capture sent reached the source
    assert rep["frames_in"] >= 1
    assert "person found" in run.stderr


@needs_env
def test_reactor_run_on_an_absent_camera_says_one_line(tmp_path):
    env = {**os.environ, "PYTHONPATH": os.getcwd()}
    run = subprocess.run([sys.executable, "-m", "controller.cli", "run", "--source", "camera:9",
                          "--robot", "op3", "--sink", "sim", "--seconds", "5", "--rt-priority", "0"],
                         capture_output=True, text=True, timeout=600, env=env)
    assert run.returncode == 2
    err = [s for s in run.stderr.splitlines() if s.strip() and "camera" in s]
    assert err == ["reactor run: error: camera 9: cannot open /dev/video9 (absent, or busy with another "
                   "program)"], run.stderr


@needs_env
def test_bench_capture_measures_both_graphs_against_each_other():
    r = capture_env("-m", "controller.cli", "bench", "capture", "--frames", "4", "--repeats", "1", timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    out = json.loads(r.stdout)
    assert out["hardware"]["threads"] == "1 core"
    fast, ref = out["graphs"]["pose+hands"], out["graphs"]["holistic"]
    for g in (fast, ref):
        assert g["median"]["frames_with_person"] == 4 and g["median"]["fps_on_a_free_core"] > 0
    assert ref["fps_vs_holistic"] == 1.0 and fast["fps_vs_holistic"] > 0
    assert fast["body_landmarks_vs_holistic_cm"] < 0.5  # one pose model in both graphs
    assert fast["hand_graph_alone_cpu_ms_p50"] > 0
    hands = out["fit_alone_with_hands"]
    assert hands["frames_per_run"] == 4 * 234 and 0 < hands["ms_p50"] <= hands["ms_p99"]


def test_bench_capture_fit_only_runs_without_mediapipe():
    """The fit alone (numpy only) in whichever environment runs it: JSON with the
    machine, its thread count and numpy's version, p50 and p99 over the runs."""
    env = {**os.environ, "PYTHONPATH": os.getcwd()}
    r = subprocess.run([sys.executable, "-m", "controller.cli", "bench", "capture", "--fit-only", "--repeats", "2",
                        "--fit-passes", "1"], capture_output=True, text=True, timeout=300, env=env)
    assert r.returncode == 0, r.stderr[-2000:]
    out = json.loads(r.stdout)
    assert out["hardware"]["threads"] == "1 core" and out["hardware"]["numpy"]
    hands = out["fit_alone_with_hands"]
    assert hands["frames_per_run"] == 234 and hands["runs"] == 2 and len(hands["runs_ms_p99"]) == 2
    assert 0 < hands["ms_p50"] <= hands["ms_p99"]
    assert 0 < hands["cpu_ms_p50_best_run"] <= hands["cpu_ms_p50"]


def test_the_capture_process_needs_no_python_osc():
    """The capture environment has no python-osc, tqdm or torch: what it imports of the
    controller must not pull in the mocap streams' receivers."""
    code = ("import sys; sys.modules['pythonosc'] = None; sys.modules['torch'] = None; sys.modules['tqdm'] = None; "
            "import controller.capture.pipeline, controller.capture.photos, controller.cli.capture")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120,
                       env={**os.environ, "PYTHONPATH": os.getcwd()})
    assert r.returncode == 0, r.stderr[-2000:]
