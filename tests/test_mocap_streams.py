"""Live mocap streams as actor sources: VMC over OSC/UDP and BVH broadcast over TCP/UDP,
round trips from a project clip over real sockets, garbage counted and dropped."""

import socket
import threading
import time

import numpy as np
import pytest
from mocap_util import angle_error, turned_clip
from pythonosc.osc_message_builder import OscMessageBuilder

from controller.clock import RealClock, VirtualClock
from controller.errors import ControllerError
from controller.sources import open_source
from controller.sources.bvh_stream import BvhStreamSource, format_frame
from controller.sources.vmc import VmcSource, encode_vmc
from marrs.mocap.bvh import parse_bvh
from marrs.mocap.names import writing_names
from marrs.mocap.retarget import smplx_to_bvh
from marrs.skeleton import JOINT_INDEX


@pytest.fixture(scope="module")
def clip():
    return turned_clip(40, seed=3, spread=0.5)


def collect(src, n, timeout=10.0):
    frames, t_end = [], time.monotonic() + timeout
    while len(frames) < n and time.monotonic() < t_end:
        frames += src.poll(0.05)
    return frames


def msg(address, *args):
    m = OscMessageBuilder(address=address)
    for a in args:
        m.add_arg(a)
    return m.build().dgram


def test_vmc_round_trip_within_float32(clip):
    src = VmcSource("127.0.0.1", 0)
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        for i, pose in enumerate(clip):
            tx.sendto(encode_vmc(pose, 100.0 + i / 30.0), src.address)  # sender time: 30 Hz
            time.sleep(0.002)
        frames = collect(src, len(clip))
    finally:
        tx.close()
        src.close()
    assert len(frames) == len(clip)
    got = np.array([f.pose for f in frames])
    err = angle_error(got, clip)
    # float32 OSC arguments: a quaternion component's rounding (6e-8) is ~1e-7 rad
    assert err.max() < 2e-6, err.max()
    assert np.abs(got[:, 55] - clip[:, 55]).max() < 1e-6
    assert [f.seq for f in frames] == list(range(len(clip)))
    assert src.stats()["rejected_total"] == 0


def test_vmc_garbage_is_counted_and_dropped(clip):
    src = VmcSource("127.0.0.1", 0)
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    rng = np.random.default_rng(0)
    good = [encode_vmc(p, i / 30.0) for i, p in enumerate(clip[:6])]
    try:
        junk = [
            rng.bytes(200),  # noise
            b"#bundle\x00" + rng.bytes(40),  # a broken bundle
            good[0][:-7],  # a bundle cut short
            msg("/VMC/Ext/Bone/Pos", "Hips", 1.0, 2.0),  # too few arguments
            msg("/VMC/Ext/Bone/Pos", 3, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0),  # name not a string
            msg("/VMC/Ext/Bone/Pos", "Hips", 0.0, float("nan"), 0.0, 0.0, 0.0, 0.0, 1.0),  # NaN
            msg("/VMC/Ext/Bone/Pos", "Hips", 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0),  # zero quaternion
            msg("/VMC/Ext/Bone/Pos", "Tail", 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0),  # no such bone
            msg("/VMC/Ext/T", "soon"),
        ]
        for k, g in enumerate(good):
            tx.sendto(junk[k % len(junk)], src.address)
            tx.sendto(g, src.address)
            time.sleep(0.002)
        for j in junk[len(good):]:
            tx.sendto(j, src.address)
        tx.sendto(msg("/VMC/Ext/Blend/Val", "A", 0.5), src.address)  # other messages: ignored
        frames = collect(src, len(good))
        time.sleep(0.1)
        stats = src.stats()
    finally:
        tx.close()
        src.close()
    assert len(frames) == len(good)
    assert angle_error(np.array([f.pose for f in frames]), clip[:6]).max() < 2e-6
    r = stats["rejected"]
    assert r["osc"] == 3 and r["args"] == 4 and r["nonfinite"] == 1 and r["bone"] == 1
    assert stats["rejected_total"] == 9 and stats["other_messages"] == 1


def test_vmc_bare_messages_make_a_frame_at_each_time_message(clip):
    """Senders that send single messages: the frame closes at /VMC/Ext/T."""
    src = VmcSource("127.0.0.1", 0)
    try:
        from marrs.mocap.vmc import pose_to_bones

        for i, pose in enumerate(clip[:3]):
            root, bones = pose_to_bones(pose)
            src.handle(msg("/VMC/Ext/Root/Pos", "root", *map(float, root[0]), *map(float, root[1])), 0.0)
            for name, p, q in bones:
                src.handle(msg("/VMC/Ext/Bone/Pos", name, *map(float, p), *map(float, q)), 0.0)
            assert len(src._frames) == i  # no frame before the time message closes it
            src.handle(msg("/VMC/Ext/T", i / 30.0), 0.0)
        frames = src.poll(0.0)
    finally:
        src.close()
    assert len(frames) == 3
    assert angle_error(np.array([f.pose for f in frames]), clip[:3]).max() < 2e-6


@pytest.fixture()
def skeleton(tmp_path, clip):
    """The performer's hierarchy as Axis Studio would export it, and its motion rows."""
    path = tmp_path / "performer.bvh"
    text = smplx_to_bvh(clip, names="mixamo", unit="cm", arms_down_deg=30.0)
    path.write_text(text)
    return path, parse_bvh(text).motion


def _server():
    srv = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    srv.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    srv.bind(("127.0.0.1", 0))
    srv.listen(1)
    return srv


def test_bvh_broadcast_tcp_round_trip(clip, skeleton):
    path, motion = skeleton
    srv = _server()
    conns = []
    threading.Thread(target=lambda: conns.append(srv.accept()[0]), daemon=True).start()
    src = open_source(f"bvh://127.0.0.1:{srv.getsockname()[1]}?skeleton={path}&names=mixamo", RealClock())
    try:
        t_end = time.monotonic() + 5
        while not conns and time.monotonic() < t_end:
            time.sleep(0.01)
        conn = conns[0]
        t0 = time.monotonic()
        for i, row in enumerate(motion):
            data = format_frame(row, avatar="Avatar00" if i % 2 else None)
            # frames split across TCP segments at awkward places, at the file's 30 Hz
            conn.sendall(data[:17])
            time.sleep(max(0.0, t0 + i / 30 - time.monotonic()))
            conn.sendall(data[17:])
        frames = collect(src, len(motion))
    finally:
        src.close()
        srv.close()
    assert len(frames) == len(clip)
    got = np.array([f.pose for f in frames])
    carried = [JOINT_INDEX[n] for n in writing_names("mixamo")]
    assert angle_error(got, clip)[:, carried].max() < 1e-4
    assert np.abs(got[:, 55] - clip[:, 55]).max() < 1e-4


def test_bvh_broadcast_udp_garbage_counted(clip, skeleton):
    path, motion = skeleton
    src = BvhStreamSource("127.0.0.1", 0, str(path), transport="udp", names="mixamo")
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        bad = [b"0 Avatar00 1 2 3 ||",  # too few values
               format_frame(np.where(np.arange(len(motion[0])) == 4, np.nan, motion[0])),  # NaN
               format_frame(motion[0]).replace(b" ||", b" word ||"),  # a word among the values
               bytes(range(200, 256))]  # not text
        for i, row in enumerate(motion[:5]):
            tx.sendto(bad[i % len(bad)], src.address)
            tx.sendto(format_frame(row), src.address)
            time.sleep(1 / 30)
        frames = collect(src, 5)
        stats = src.stats()
    finally:
        tx.close()
        src.close()
    assert len(frames) == 5
    assert stats["rejected"] == {"channels": 2, "nonfinite": 1, "text": 2}


def test_stream_specs_and_their_errors(tmp_path, skeleton):
    path, _ = skeleton
    with pytest.raises(ControllerError, match="names no|carries no hierarchy"):
        open_source("bvh://127.0.0.1:7002", RealClock())
    srv = _server()
    port = srv.getsockname()[1]
    srv.close()
    with pytest.raises(ControllerError, match=f"cannot connect to the BVH broadcast at 127.0.0.1:{port}"):
        open_source(f"bvh://127.0.0.1:{port}?skeleton={path}", RealClock())
    with pytest.raises(ControllerError, match="drop --fast"):
        open_source("vmc://127.0.0.1:0", VirtualClock())
    with pytest.raises(ControllerError, match="unknown mocap option|transport"):
        open_source(f"bvh://127.0.0.1:0?skeleton={path}&transport=carrier", RealClock())
    with pytest.raises(ControllerError, match="unknown scheme"):
        open_source("osc://127.0.0.1:9", RealClock())
    busy = VmcSource("127.0.0.1", 0)
    try:
        with pytest.raises(ControllerError, match=f"cannot listen on vmc://127.0.0.1:{busy.address[1]}"):
            open_source(f"vmc://127.0.0.1:{busy.address[1]}", RealClock())
    finally:
        busy.close()


class _BrokenVmc(VmcSource):
    def handle(self, data, arrival):
        raise RuntimeError("a bug in the OSC handler")


@pytest.mark.parametrize("how", ["handler", "socket"])
def test_a_mocap_receiver_that_fails_says_so_instead_of_going_quiet(how):
    """Every network source's receiver is guarded like the UDP one: a failure its source does
    not handle sets `fault` (the loop stops the session safely on it) and wakes `poll`."""
    src = _BrokenVmc("127.0.0.1", 0) if how == "handler" else VmcSource("127.0.0.1", 0)
    try:
        if how == "handler":
            socket.socket(socket.AF_INET, socket.SOCK_DGRAM).sendto(b"x", src.address)
        else:
            src.sock.close()  # the socket fails under the receiver, which was not told to stop
        deadline = time.monotonic() + 5
        while src.fault is None and time.monotonic() < deadline:
            src.poll(0.05)
        assert src.fault and "receiver thread died" in src.fault and src.stats()["fault"] == src.fault
    finally:
        src.close()


def _free_port() -> int:
    s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


def _send_in_background(args):
    from controller.cli import main

    out = {}
    th = threading.Thread(target=lambda: out.setdefault("rc", main(["send", *args])), daemon=True)
    th.start()
    return th, out


@pytest.mark.parametrize("how", ["vmc", "bvh-tcp", "bvh-udp"])
def test_reactor_send_streams_vmc_and_bvh_broadcast_to_the_sources(tmp_path, how, capsys):
    """`reactor send --format vmc | bvh` (the test streams a user points a source at): every
    frame of a clip arrives through `vmc://` / `bvh://` as the clip."""
    clip_path = tmp_path / "clip.npy"
    pose = turned_clip(30, seed=5, spread=0.3).astype(np.float32)
    np.save(clip_path, pose)
    skel = tmp_path / "performer.bvh"
    if how == "vmc":
        src = VmcSource("127.0.0.1", 0)
        th, out = _send_in_background([str(clip_path), "--format", "vmc", "--to", f"127.0.0.1:{src.address[1]}"])
    elif how == "bvh-udp":
        # the receiver reads the hierarchy at start: the sender writes it first (same clip, same file)
        from marrs.mocap.retarget import smplx_to_bvh

        skel.write_text(smplx_to_bvh(pose.astype(np.float64)))
        src = BvhStreamSource("127.0.0.1", 0, str(skel), transport="udp")
        th, out = _send_in_background([str(clip_path), "--format", "bvh", "--transport", "udp", "--skeleton",
                                       str(skel), "--to", f"127.0.0.1:{src.address[1]}"])
    else:
        port = _free_port()
        from marrs.mocap.retarget import smplx_to_bvh

        skel.write_text(smplx_to_bvh(pose.astype(np.float64)))
        th, out = _send_in_background([str(clip_path), "--format", "bvh", "--skeleton", str(skel),
                                       "--to", f"127.0.0.1:{port}", "--wait", "10"])
        time.sleep(0.3)  # the sender serves, the source connects (and would reconnect)
        src = open_source(f"bvh://127.0.0.1:{port}?skeleton={skel}", RealClock())
    try:
        frames = collect(src, len(pose))
        th.join(15)
    finally:
        src.close()
    assert out.get("rc") == 0
    assert f"sent {len(pose)}" in capsys.readouterr().out
    assert len(frames) == len(pose)
    got = np.array([f.pose for f in frames])
    tol = 2e-6 if how == "vmc" else 1e-4
    assert angle_error(got, pose).max() < tol
    assert np.abs(got[:, 55] - pose[:, 55]).max() < 1e-4


def test_reactor_send_bvh_needs_a_skeleton_and_has_no_end_packet(tmp_path, capsys):
    from controller.cli import main

    clip_path = tmp_path / "clip.npy"
    np.save(clip_path, turned_clip(3, seed=5, spread=0.3).astype(np.float32))
    assert main(["send", str(clip_path), "--format", "bvh", "--to", "127.0.0.1:9"]) == 2
    assert "--format bvh needs --skeleton PATH" in capsys.readouterr().err
    assert main(["send", str(clip_path), "--format", "vmc", "--end", "--to", "127.0.0.1:9"]) == 2
    assert "a vmc stream has none" in capsys.readouterr().err
