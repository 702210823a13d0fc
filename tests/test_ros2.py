"""ROS 2 without rclpy: the sink's JointState and TF topics as a Cyclone DDS subscriber
sees them (ROS 2's DDS names and types), the actor taken from a TF topic, and bad input
(domain ids, topic names, incomplete TF)."""

from __future__ import annotations

import os
import threading
import time

import numpy as np
import pytest
from model_util import micro_config, random_model  # noqa: E402

from controller.errors import ControllerError  # noqa: E402
from controller.ros2 import Ros2Options, dds_topic, persons_tf, pose_from_tf  # noqa: E402
from controller.ros2.messages import (  # noqa: E402
    Header,
    JointState,
    Quaternion,
    TFMessage,
    Transform,
    TransformStamped,
    Vector3,
    stamp,
)
from controller.sources.replay import load_actor  # noqa: E402
from marrs.kinematics import forward_kinematics  # noqa: E402
from marrs.skeleton import JOINT_NAMES  # noqa: E402

CLIP = "controller/data/demo_actor.h5"
KEY = "S001C001P005R019A058"
# a domain of this test run's own, so parallel runs on one machine do not hear each other
DOMAIN = 1 + os.getpid() % 200


@pytest.fixture(scope="module")
def model():
    import torch

    torch.set_num_threads(1)
    return random_model(micro_config(), dtype=torch.float32)


@pytest.fixture(scope="module")
def actor():
    a, _ = load_actor(CLIP, [KEY])
    return a[:60]


def _reader(dp, name, kind, qos):
    from cyclonedds.sub import DataReader
    from cyclonedds.topic import Topic

    return DataReader(dp, Topic(dp, name, kind, qos=qos), qos=qos)


def _drain(reader, into):
    from cyclonedds.internal import InvalidSample

    while True:
        got = reader.take(N=256)
        if not got:
            return
        into.extend(m for m in got if not isinstance(m, InvalidSample))  # a writer going away


def test_ros2_names_and_types_follow_ros2_conventions():
    assert dds_topic("/joint_states") == "rt/joint_states"
    assert dds_topic("/robot1/tf") == "rt/robot1/tf"
    assert JointState.__idl_typename__ == "sensor_msgs::msg::dds_::JointState_"
    assert TFMessage.__idl_typename__ == "tf2_msgs::msg::dds_::TFMessage_"
    assert TransformStamped.__idl_typename__ == "geometry_msgs::msg::dds_::TransformStamped_"
    assert Header.__idl_typename__ == "std_msgs::msg::dds_::Header_"
    t = stamp(1234.5678)
    assert (t.sec, abs(t.nanosec - 567_800_000) < 1000) == (1234, True)


def test_pose_survives_the_tf_round_trip_and_tf_places_joints_as_the_scene_does():
    from marrs.rotations import quaternion_to_matrix
    from retarget.frames import positions_to_mujoco

    rng = np.random.default_rng(1)
    pose = np.zeros((56, 3))
    pose[:55] = rng.normal(0, 0.6, (55, 3))
    pose[55] = (0.4, 0.95, -0.3)
    tf = persons_tf(pose, "actor/")
    assert [f for f, *_ in tf] == ["actor/" + n for n in JOINT_NAMES] and tf[0][1] == ""
    back = pose_from_tf({f: (t, q) for f, _, t, q in tf}, "actor/")
    fk = forward_kinematics(pose[None]).positions[0]
    np.testing.assert_allclose(forward_kinematics(back[None].astype(float)).positions[0], fk, atol=1e-5)
    world = {}
    for f, parent, t, q in tf:  # compose the TF tree as tf2 would
        r = quaternion_to_matrix(np.array([q[3], q[0], q[1], q[2]]))
        world[f] = (np.asarray(t), r) if not parent else (world[parent][0] + world[parent][1] @ t,
                                                          world[parent][1] @ r)
    np.testing.assert_allclose([world[f][0] for f, *_ in tf], positions_to_mujoco(fk), atol=1e-9)
    with pytest.raises(ControllerError, match="lacks 1 joint frame.*actor/head"):
        pose_from_tf({f: (t, q) for f, _, t, q in tf if f != "actor/head"}, "actor/")


@pytest.mark.parametrize("bad", [-1, 233, 1000])
def test_a_domain_id_out_of_range_is_refused(bad):
    from controller.cli import build_parser

    with pytest.raises(ControllerError, match=f"domain id {bad} outside 0..232"):
        Ros2Options(domain=bad)
    with pytest.raises(SystemExit):
        build_parser().parse_args(["run", "--source", "x.h5", "--ros2-domain", str(bad)])


def test_bad_topic_names_and_qos_are_refused_naming_them():
    from controller.cli import build_parser
    from controller.sources.ros2 import parse_spec

    for name in ["joint states", "/9x", "", "/a//b"]:
        with pytest.raises(ControllerError, match="not valid"):
            dds_topic(name)
    with pytest.raises(ControllerError, match="unknown ROS 2 topic kind"):
        Ros2Options(topics={"odom": "/odom"})
    with pytest.raises(ControllerError, match="reliability 'sometimes'"):
        Ros2Options(reliability="sometimes")
    for args in (["--ros2-topic", "odom=/odom"], ["--ros2-depth", "0"], ["--ros2-reliability", "x"]):
        with pytest.raises(SystemExit):
            build_parser().parse_args(["run", "--source", "x.h5", *args])
    assert parse_spec("ros2:/mocap/tf?prefix=m/&fps=60") == ("/mocap/tf", "m/", 60.0)
    assert parse_spec("ros2:") == ("/tf", "actor/", 30.0)
    with pytest.raises(ControllerError, match="unknown option"):
        parse_spec("ros2:/tf?rate=3")


def test_the_sink_publishes_joint_states_and_tf_to_a_dds_subscriber(tmp_path, model, actor):
    from cyclonedds.domain import DomainParticipant

    from controller import session_options as so
    from controller.session import run_session
    from controller.sinks.recorder import read_recording
    from retarget.robots import load_robot

    np.savez(tmp_path / "a.npz", actor=actor)
    o = Ros2Options(domain=DOMAIN, topics={"joint_commands": "/op3/joint_commands"}, depth=50)
    qos = o.qos()
    dp = DomainParticipant(DOMAIN)
    readers = {"cmd": _reader(dp, "rt/op3/joint_commands", JointState, qos),
               "meas": _reader(dp, "rt/joint_states", JointState, qos),
               "tf": _reader(dp, "rt/tf", TFMessage, qos)}
    got = {k: [] for k in readers}
    stop = threading.Event()

    def collect():
        while not stop.is_set():
            for k, r in readers.items():
                _drain(r, got[k])
            time.sleep(0.005)
    th = threading.Thread(target=collect, daemon=True)
    th.start()
    rec = str(tmp_path / "s.jsonl")
    rep, _ = run_session(so.SessionOptions(so.SourceOptions(str(tmp_path / "a.npz")), robot="op3",
                                        model=so.ModelOptions(worker=False), sinks=so.SinkOptions(("sim", "ros2"), sim_mode="pinned"),
                                        outputs=so.OutputOptions(record=rec, video=so.VideoOptions(width=160, height=120)),
                                        run=so.RunOptions(virtual_time=True), ros2=o), given=(model, False))
    time.sleep(0.5)
    stop.set()
    th.join()
    for k, r in readers.items():
        _drain(r, got[k])
    ros = next(s for s in rep["sinks"] if s["sink"] == "ros2")
    assert ros["fault"] is None and ros["published"] + ros["dropped"] == rep["commands"]
    assert ros["topics"]["joint_commands"] == "rt/op3/joint_commands"
    robot = load_robot("op3")
    r = read_recording(rec)
    # every commanded JointState is one of the commands sent, in order, names and frame set
    assert len(got["cmd"]) == ros["published"] >= 0.3 * rep["commands"]
    sent = {tuple(np.round(q, 4)) for q in r.q}
    for m in got["cmd"]:
        assert list(m.name) == list(robot.joint_names) and m.header.frame_id == "world"
        assert tuple(np.round(np.float32(m.position), 4)) in sent
    stamps = [m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec for m in got["cmd"]]
    assert np.all(np.diff(stamps) >= 0) and abs(stamps[-1] - time.time()) < 60
    # the measured joints: the simulation's, within the joint limits
    assert len(got["meas"]) == ros["published"]
    lo, hi = np.asarray(robot.joint_limits).T
    for m in got["meas"]:
        p = np.asarray(m.position)
        assert p.shape == (len(robot.joint_names),) and np.all(p >= lo - 0.05) and np.all(p <= hi + 0.05)
    # TF: the actor's tree on every message, the reactor's once the model answered
    assert len(got["tf"]) == ros["published"]
    last = got["tf"][-1]
    frames = {t.child_frame_id: t for t in last.transforms}
    assert {f"actor/{n}" for n in JOINT_NAMES} <= set(frames) and {f"reactor/{n}" for n in JOINT_NAMES} <= set(frames)
    assert frames["actor/pelvis"].header.frame_id == "world"
    assert frames["actor/left_knee"].header.frame_id == "actor/left_hip"
    tf = {f: (np.array([t.transform.translation.x, t.transform.translation.y, t.transform.translation.z]),
              np.array([t.transform.rotation.x, t.transform.rotation.y, t.transform.rotation.z,
                        t.transform.rotation.w])) for f, t in frames.items()}
    pose = pose_from_tf(tf, "actor/")
    fk = forward_kinematics(pose[None].astype(float)).positions[0]
    # it is one of the actor frames that streamed in
    dist = [np.abs(forward_kinematics(a[None].astype(float)).positions[0] - fk).max() for a in r.actor]
    assert min(dist) < 1e-4
    reactor = pose_from_tf(tf, "reactor/")
    assert min(np.abs(reactor - g).max() for g in r.reactor) < 1e-3


def test_the_actor_comes_from_a_ros2_tf_topic(tmp_path, model, actor):
    from cyclonedds.domain import DomainParticipant
    from cyclonedds.pub import DataWriter
    from cyclonedds.topic import Topic

    from controller import session_options as so
    from controller.session import run_session
    from controller.sinks.recorder import read_recording

    o = Ros2Options(domain=DOMAIN, depth=50)
    dp = DomainParticipant(DOMAIN)
    w = DataWriter(dp, Topic(dp, "rt/mocap/tf", TFMessage, qos=o.qos()), qos=o.qos())
    n = 45
    started = threading.Event()

    def send():
        started.wait(60)
        time.sleep(0.5)
        t0 = time.time()
        for i in range(n):
            st = stamp(t0 + i / 30)
            tfs = [TransformStamped(Header(st, parent or "world"), f,
                                    Transform(Vector3(*map(float, t)), Quaternion(*map(float, q))))
                   for f, parent, t, q in persons_tf(actor[i], "mocap/")]
            # another tree on the same topic is ignored
            tfs.append(TransformStamped(Header(st, "world"), "camera", Transform()))
            if i == 10:  # half a tree, then the rest: assembled by stamp
                w.write(TFMessage(tfs[:20]))
                w.write(TFMessage(tfs[20:]))
            elif i != 20:  # one frame lost: a gap the sequencer fills
                w.write(TFMessage(tfs))
            time.sleep(1 / 30)
        bad = [TransformStamped(Header(stamp(t0 + n / 30), parent or "world"), f,
                                Transform(Vector3(*map(float, t)), Quaternion(float("nan"), 0.0, 0.0, 1.0)))
               for f, parent, t, q in persons_tf(actor[0], "mocap/")]
        w.write(TFMessage(bad))

    import controller.sources.ros2 as src

    orig = src.Ros2Source.__init__

    def init(self, *a, **k):
        orig(self, *a, **k)
        started.set()
    src.Ros2Source.__init__ = init
    th = threading.Thread(target=send, daemon=True)
    th.start()
    rec = str(tmp_path / "r.jsonl")
    try:
        rep, _ = run_session(so.SessionOptions(so.SourceOptions("ros2:/mocap/tf?prefix=mocap/"), robot="op3",
                                            sinks=so.SinkOptions(sim_mode="pinned"),
                                            model=so.ModelOptions(worker=False),
                                            outputs=so.OutputOptions(record=rec, video=so.VideoOptions(width=160, height=120)),
                                            run=so.RunOptions(max_seconds=4.5), ros2=o), given=(model, False))
    finally:
        src.Ros2Source.__init__ = orig
        th.join()
    s = rep["source"]
    assert s["source"].startswith("ros2:/mocap/tf") and s["rejected"] == {"nonfinite": 1}
    assert s["gap_filled"] == 1 and s["delivered"] == n and rep["frames_in"] == n
    r = read_recording(rec)
    got = forward_kinematics(r.actor.astype(float)).positions
    want = forward_kinematics(actor[:n].astype(float)).positions
    keep = [i for i in range(n) if i != 20]
    np.testing.assert_allclose(got[keep], want[keep], atol=1e-4)
    assert rep["commands"] > 0  # (how many: the machine's load decides)


def test_a_ros2_source_refuses_virtual_time():
    from controller.clock import VirtualClock
    from controller.sources import open_source

    with pytest.raises(ControllerError, match="ROS 2 stream runs in real time"):
        open_source("ros2:/tf", VirtualClock())
