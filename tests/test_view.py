"""The live view: seen in real headless Chromium while `reactor run --view` runs (the
robot is in the picture, the picture is not blank and changes as the session runs); it
never holds up the loop (a stalled view process drops updates, observe returns at once);
addresses and ports in use are refused naming the port and its holder."""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from chromium_util import Chromium, chromium_path, wait_http  # noqa: E402

from controller.errors import ControllerError  # noqa: E402
from controller.sinks.view import LiveView, parse_address  # noqa: E402
from controller.telemetry import Telemetry  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
CLIP = "controller/data/demo_actor.h5"
needs_chromium = pytest.mark.skipif(chromium_path() is None and not os.environ.get("CI"),
                                    reason="chromium not installed (make sysdeps installs it as root)")


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_view_addresses_default_to_loopback_and_bad_ones_are_refused():
    from controller.cli import build_parser

    assert parse_address("8080") == ("127.0.0.1", 8080)
    assert parse_address(":8080") == ("127.0.0.1", 8080)
    assert parse_address("0.0.0.0:9000") == ("0.0.0.0", 9000)
    assert parse_address("[::1]:9000") == ("::1", 9000)
    for bad in ("http", "localhost:", "70000", "1.2.3.4:-1"):
        with pytest.raises(ControllerError, match="view address"):
            parse_address(bad)
        with pytest.raises(SystemExit):
            build_parser().parse_args(["run", "--source", "x.h5", "--view", bad])
    args = build_parser().parse_args(["demo", "--view", "8080", "--rrd", "d.rrd"])
    assert (args.view, args.rrd) == ("8080", "d.rrd")


def test_a_port_in_use_is_refused_naming_the_port_and_its_holder():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        port = s.getsockname()[1]
        with pytest.raises(ControllerError, match=f"127.0.0.1:{port}.*held by pid {os.getpid()} "):
            LiveView(f"127.0.0.1:{port}", "op3")


def _record(i: int) -> Telemetry:
    q = np.zeros(20)
    return Telemetry(t=i / 30, index=i, q=q, measured=q, root=np.array([0, 0, 0.3, 1, 0, 0, 0.0]),
                     actor=np.zeros((55, 3)), actor_pose=np.zeros((56, 3)), reactor_pose=np.zeros((56, 3)),
                     latency=0.1, stages={"tick": 0.003}, clamps={"rate_limited": i}, watchdog="streaming",
                     mode="running", commands=i, deadline_misses=0)


def test_a_stalled_view_drops_updates_and_never_holds_up_the_loop():
    view = LiveView("127.0.0.1:0", "op3")
    try:
        os.kill(view.proc.pid, signal.SIGSTOP)  # the view process stands still (as a stuck browser would)
        took = []
        for i in range(2000):
            t = time.perf_counter()
            view.observe(_record(i))
            took.append(time.perf_counter() - t)
        view.event(66.0, "estop", {"reason": "key"})  # kept for later, not lost
        assert view.dropped >= 2000 - 64 and view.sent + view.dropped == 2000
        assert np.median(took) < 1e-3 and max(took) < 0.05  # [s] (a shared, loaded machine)
        os.kill(view.proc.pid, signal.SIGCONT)
        assert view._pending  # the e-stop waits for room, then goes with the next record
        time.sleep(1.0)
        view.observe(_record(2000))
        assert not view._pending
    finally:
        os.kill(view.proc.pid, signal.SIGCONT)
        m = view.close()
    assert not view.proc.is_alive() and m["sent"] == view.sent


def _scene_part(img) -> np.ndarray:
    """The 3D scene left of the control panel, as float RGB."""
    a = np.asarray(img, float)
    return a[60:, : int(a.shape[1] * 0.62)]


CHECKBOX = ("document.getElementById([...document.querySelectorAll('label')]"
            ".find(l => l.innerText.trim() == 'show robot').htmlFor)")


COMMANDS = "Number((document.body.innerText.match(/commands (\\d+)/) || [0, 0])[1])"


def wait_for(c, js: str, p, timeout: float = 180.0) -> None:
    end = time.monotonic() + timeout
    while not c.evaluate(js):
        assert time.monotonic() < end, f"the page never came to: {js}"
        assert p.poll() is None, p.stderr.read()
        time.sleep(0.5)


@needs_chromium
def test_the_page_shows_the_running_session_in_headless_chromium(tmp_path):
    port = free_port()
    np.savez(tmp_path / "a.npz", actor=__import__("controller.sources.replay", fromlist=["x"]).load_actor(
        CLIP, ["S001C001P005R143A023"])[0][:150])
    report = tmp_path / "report.json"
    env = {**os.environ, "MUJOCO_GL": "egl", "PYTHONPATH": str(ROOT)}
    p = subprocess.Popen([sys.executable, "-m", "controller.cli", "run", "--source", str(tmp_path / "a.npz"),
                          # the model in the loop's process: a loaded machine (the browser renders
                          # in software) must not time the worker out
                          "--loop", "--robot", "op3", "--rt-priority", "0", "--seconds", "300",
                          "--no-model-process",
                          "--view", f"127.0.0.1:{port}", "--report", str(report)],
                         cwd=ROOT, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    url = f"http://127.0.0.1:{port}"
    try:
        wait_http(url, timeout=180)
        with Chromium(800, 500, timeout=120) as c:
            c.open(url)
            wait_for(c, "document.body.innerText.includes('commands')", p)
            assert c.evaluate("document.body.innerText.includes('RUNNING') || "
                              "document.body.innerText.includes('HOLDING')")
            wait_for(c, "document.body.innerText.includes('Connected')", p)
            time.sleep(3.0)
            a = c.screenshot()
            a.save(tmp_path / "view_a.png")
            # hide the robot: what changes in the picture is where it was drawn
            c.evaluate(f"{CHECKBOX}.click()")
            wait_for(c, f"!{CHECKBOX}.checked", p)
            time.sleep(3.0)
            hidden = c.screenshot()
            c.evaluate(f"{CHECKBOX}.click()")
            wait_for(c, f"{CHECKBOX}.checked", p)
            # then let the session run on: more commands (the actor moves with every frame; a
            # loaded machine may give few a second)
            shown = int(c.evaluate(COMMANDS))
            wait_for(c, f"{COMMANDS} >= {shown + 5}", p, timeout=300)
            time.sleep(2.0)
            b = c.screenshot()
            b.save(tmp_path / "view_b.png")
    finally:
        p.send_signal(signal.SIGTERM)  # a clean stop: hold, torque off, report
        try:
            p.wait(60)
        except subprocess.TimeoutExpired:
            p.kill()
    sa, sh, sb = _scene_part(a), _scene_part(hidden), _scene_part(b)
    assert sa.std() > 20 and len(np.unique(sa.reshape(-1, 3).round(-1), axis=0)) > 20  # not blank
    robot = np.abs(sa - sh).max(-1) > 40
    assert robot.mean() > 0.002, "hiding the robot changed nothing: it was not drawn"
    ys, xs = np.nonzero(robot)
    assert np.ptp(ys) > 40 and np.ptp(xs) > 15  # a figure, not a speck
    moved = np.abs(sa - sb).max(-1) > 40
    assert moved.mean() > 0.001, "the scene did not change while the session ran"
    assert p.returncode == 0
    rep = json.loads(report.read_text())
    (view,) = rep["observers"]
    assert view["url"] == url and view["sent"] > 50
    assert rep["stages_ms"]["observe"]["n"] == rep["commands"]
