"""The free-root simulation in the loop (the sim sink's default for a robot with feet;
--sim-mode pinned holds the root): the robot stands on its own feet on the balanced
commands, and a fall stops the session with its own kind and exit status, torque off."""

from __future__ import annotations

import numpy as np
import pytest
from model_util import micro_config, random_model

from controller.cli.demo import free_root_summary
from controller.sources.replay import load_actor
from controller.stops import EXIT_STATUS, exit_status, help_text, kind_of

CLIP = "controller/data/demo_actor.h5"
KEY = "S001C001P005R019A058"


@pytest.fixture(scope="module")
def model():
    import torch

    torch.set_num_threads(1)
    return random_model(micro_config(), dtype=torch.float32)


def loop_for(model, robot, rest, frames, **sink_kw):
    from controller.clock import VirtualClock
    from controller.loop import ReactionLoop
    from controller.model_stage import InProcessModel
    from controller.retarget_stage import RetargetStage
    from controller.safety import SafetyFilter
    from controller.sinks.sim import SimSink
    from controller.sources.replay import FileSource
    from controller.watchdog import Watchdog
    from sim.scene import build_scene

    actor, _ = load_actor(CLIP, [KEY])
    clock = VirtualClock()
    sink = SimSink(build_scene(robot, actor=False), keep_frames=False, **sink_kw)
    loop = ReactionLoop(FileSource(actor[:frames], clock), InProcessModel(model, untrained=True),
                        RetargetStage(robot, legs="robot"), [sink], SafetyFilter(robot.joint_limits, 1 / 30),
                        Watchdog(rest.q), clock, rest)
    return loop, sink


def test_a_fall_has_its_own_kind_and_exit_status():
    stopped = "fall: sim: root tilted 61 deg (a fall: over 60) at 1.20 s"
    assert kind_of(stopped) == "fall" and exit_status(stopped) == EXIT_STATUS["fall"] == 5
    assert len(set(EXIT_STATUS.values()) - {0}) == len(EXIT_STATUS) - 2  # 5 is nobody else's
    assert "fall" in help_text() and " 5" in help_text()


def test_the_free_sim_sink_stands_on_the_balanced_commands(model):
    from controller.retarget_stage import rest_frame
    from retarget.robots import load_robot

    robot = load_robot("op3")
    rest = rest_frame(robot, "robot")
    loop, sink = loop_for(model, robot, rest, 45)  # the sink's default mode
    assert sink.mode == "free"
    rep = loop.run()
    assert rep["stopped_by"] == "end of stream" and rep["exit_status"] == 0
    m = rep["sinks"][0]
    assert m["mode"] == "free" and not m["fell"] and sink.fall is None
    assert m["stumble_time_s"] is None and m["stumble_reason"] is None and m["foot_tilt_max_deg"] < 5
    line = free_root_summary(m)  # what `reactor demo` prints of it
    assert line.startswith("free root: no fall, no stumble (feet tilted at most ") and "CoM margin min " in line
    # free: the root is physics', it moved off its start without being put back
    z0 = rest.root_pos[2]
    assert abs(sink.physics.root_pose()[0][2] - z0) < 0.1 * robot.height


def test_a_fall_in_run_holds_stops_and_turns_torque_off(model):
    from controller.retarget_stage import rest_frame
    from retarget.robots import load_robot

    robot = load_robot("op3")
    rest = rest_frame(robot)
    # Started tipped 52 deg forward, 5 cm up: it falls within the first second.
    tipped = rest._replace(root_quat=np.array([np.cos(0.45), 0, np.sin(0.45), 0]),
                           root_pos=rest.root_pos + (0, 0, 0.05))
    loop, sink = loop_for(model, robot, tipped, 150, mode="free")
    rep = loop.run()
    assert rep["stopped_by"].startswith("fall: sim: root ")
    assert " at " in rep["stopped_by"] and rep["stopped_by"].endswith(" s")
    assert rep["exit_status"] == 5
    assert sink.limp  # torque off
    assert rep["sinks"][0]["fell"] and rep["sinks"][0]["fall_time_s"] < 1.5
    assert free_root_summary(rep["sinks"][0]).startswith("free root: fell: root ")
    stop = [e for e in rep["events"] if e["what"] == "stop"]
    assert stop and stop[0]["kind"] == "fall"


def test_pinned_mode_remains(model):
    from controller.retarget_stage import rest_frame
    from retarget.robots import load_robot

    robot = load_robot("op3")
    rest = rest_frame(robot)
    tipped = rest._replace(root_quat=np.array([np.cos(0.45), 0, np.sin(0.45), 0]))
    loop, sink = loop_for(model, robot, tipped, 30, mode="pinned")
    rep = loop.run()
    assert rep["exit_status"] == 0 and sink.fall is None  # held where it is put: no fall


def test_reactor_run_exits_5_on_a_fall_and_says_when_and_why(monkeypatch, capsys, tmp_path):
    """The command: the report's stopped_by, exit status 5, the line on stderr. The robot
    is started tipped 52 deg forward (the session's rest pose, where the loop starts it)."""
    import json

    import controller.session as session
    from controller.cli import main

    real = session.rest_frame

    def tipped(robot, legs=None):
        rest = real(robot, legs)
        return rest._replace(root_quat=np.array([np.cos(0.45), 0, np.sin(0.45), 0]),
                             root_pos=rest.root_pos + (0, 0, 0.05))

    monkeypatch.setattr(session, "rest_frame", tipped)
    actor, _ = load_actor(CLIP, [KEY])
    np.savez(tmp_path / "a.npz", actor=actor[:90])
    rc = main(["run", "--source", str(tmp_path / "a.npz"), "--robot", "op3", "--sim-mode", "free",
               "--legs", "stand", "--fast", "--no-model-process", "--rt-priority", "0",
               "--report", str(tmp_path / "r.json"), "--record", str(tmp_path / "s.jsonl")])
    out = capsys.readouterr()
    assert rc == 5
    rep = json.loads((tmp_path / "r.json").read_text())
    assert rep["exit_status"] == 5 and rep["stopped_by"].startswith("fall: sim: root ")
    assert "reactor run: fall: sim: root " in out.err and "(robot stopped, torque off)" in out.err
    assert rep["sinks"][0]["mode"] == "free" and rep["sinks"][0]["fell"]
    from controller.sinks.recorder import read_recording

    rec = read_recording(tmp_path / "s.jsonl")  # the recording keeps the stop, its kind and why
    stops = [e for e in rec.events if e["what"] == "stop"]
    assert [(e["stop_kind"], e["reason"]) for e in stops] == [("fall", rep["stopped_by"].removeprefix("fall: "))]
    assert rec.end["exit_status"] == 5


def test_free_root_and_the_robots_legs_are_the_defaults(tmp_path):
    from _retarget_poses import robot_without_feet

    from controller import session_options as so
    from controller.cli import build_parser
    from controller.cli.loop_options import retarget_options
    from controller.sinks.sim import SimSink
    from retarget.robots import load_robot
    from sim.scene import build_scene

    o = so.SessionOptions(so.SourceOptions("a.h5"))
    assert o.sinks.sim_mode is None and o.retarget.legs == "robot"
    for cmd in (["run", "--source", "a.h5"], ["demo"], ["bench", "loop"]):
        args = build_parser().parse_args(cmd)
        assert args.sim_mode is None and retarget_options(args).legs == "robot"
    assert retarget_options(build_parser().parse_args(["demo", "--legs", "none"])).legs is None
    assert SimSink(build_scene(load_robot("op3"), actor=False)).mode == "free"
    # a robot whose body map names no feet cannot stand: pinned
    assert SimSink(build_scene(load_robot(robot_without_feet(tmp_path)), actor=False)).mode == "pinned"


def test_the_first_command_sets_the_free_robot_down_where_its_reaction_starts():
    from controller.retarget_stage import rest_frame
    from controller.sinks.sim import SimSink
    from retarget.robots import load_robot
    from sim.scene import build_scene

    robot = load_robot("op3")
    rest = rest_frame(robot, "robot")
    sink = SimSink(build_scene(robot, actor=False), keep_frames=False)
    sink.start(rest.q, rest.root_pos, rest.root_quat, 0.0)
    sink.idle(0.2)  # the wait for the first answer: stands at rest
    turn = np.array([np.cos(0.4), 0.0, 0.0, np.sin(0.4)])  # 0.8 rad about z
    target = rest.root_pos + (0.9, -0.3, 0.0)
    sink.command(0.21, rest.q, target, turn)
    pos, quat = sink.physics.root_pose()
    assert np.allclose(pos[:2], target[:2], atol=1e-6) and abs(pos[2] - rest.root_pos[2]) < 0.01
    heading = np.arctan2(2 * (quat[0] * quat[3] + quat[1] * quat[2]), 1 - 2 * (quat[2] ** 2 + quat[3] ** 2))
    assert heading == pytest.approx(0.8, abs=1e-3)
    sink.command(0.5, rest.q, rest.root_pos, rest.root_quat)  # later commands do not move it
    assert np.allclose(sink.physics.root_pose()[0][:2], target[:2], atol=0.01)
    m = sink.close()
    assert not m["fell"] and m["stance_slide_m"] < 0.005  # the placing is no slide
