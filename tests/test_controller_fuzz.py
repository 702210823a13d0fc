"""Hostile input on the actor stream: no datagram, of either wire format and any kind, can
make the decoder raise anything but BadPacket, kill the receiver, or hide a later e-stop;
a thread of the session that dies anyway (receiver, bus, recorder) stops the session
safely with the cause in the report."""

from __future__ import annotations

import itertools
import json
import socket
import time

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from controller.sources import frame as wire  # noqa: E402
from controller.sources import fuzz  # noqa: E402
from controller.sources.frame import REASONS, BadPacket, decode  # noqa: E402
from controller.sources.udp import UdpSource  # noqa: E402


def test_seeded_fuzz_over_both_formats_and_all_kinds_never_crashes_the_decoder():
    r = fuzz.decode_all(itertools.islice(fuzz.packets(seed=18), 20_000))
    assert r["crashes"] == 0, r["first_crash"]
    assert set(r["rejected"]) <= set(REASONS)
    assert set(r["accepted"]) == {"frame", "estop", "end"}  # every kind both accepted...
    assert {"json", "type", "shape", "size", "magic", "version", "kind", "nonfinite", "range"} <= set(r["rejected"])


# JSON values of every type and absurd sizes, nested
json_values = st.recursive(
    st.none() | st.booleans() | st.integers() | st.integers(min_value=2**60, max_value=2**1200)
    | st.floats(allow_nan=False) | st.text(max_size=8),
    lambda inner: st.lists(inner, max_size=60) | st.dictionaries(st.text(max_size=4), inner, max_size=4),
    max_leaves=200)


@given(field=st.sampled_from(["v", "seq", "t", "pose", "cmd"]), value=json_values,
       cmd=st.sampled_from([None, "estop", "end"]))
def test_any_json_value_in_any_field_is_accepted_or_rejected_with_a_reason(field, value, cmd):
    doc = {"v": 1, "seq": 3, "t": 0.1, "pose": [[0.0, 0.9, 0.0]] * 56}
    if cmd:
        doc = {"v": 1, "cmd": cmd}
    doc[field] = value
    try:
        p = decode(json.dumps(doc).encode())
    except BadPacket as e:
        assert e.reason in REASONS
        return
    assert p.kind in ("frame", "estop", "end")
    if p.kind == "frame":
        assert p.pose.shape == (56, 3) and np.isfinite(p.pose).all() and 0 <= p.seq <= 0xFFFFFFFF
        assert np.isfinite(p.timestamp)


@pytest.mark.parametrize("data, reason", [
    (b'{"v": 1, "seq": "12", "t": 0, "pose": []}', "type"),
    (b'{"v": 1, "seq": 1e400, "t": 0, "pose": []}', "type"),
    (b'{"v": 1, "seq": 1, "t": 1' + b"0" * 400 + b', "pose": []}', "range"),
    (b'{"v": 1, "seq": 1, "t": "now", "pose": []}', "type"),
    (b'{"v": true, "seq": 1, "t": 0, "pose": []}', "version"),
    (b'{"v": 1, "seq": 1, "t": 0, "pose": [' + b",".join([b'["1", 0, 0]'] * 56) + b"]}", "type"),
    (b'{"v": 1, "seq": 1, "t": 0, "pose": [' + b",".join([b"[1e39, 0, 0]"] * 56) + b"]}", "nonfinite"),
    (b'{"v": 1, "seq": 1, "t": 0, "pose": ' + b"[" * 100_00 + b"]" * 100_00 + b"}", "json"),
    (b'{"v": 1, "cmd": ["estop"]}', "kind"),
    (b'{"v": 1, "cmd": "end", "seq": -5}', "range"),
])
def test_wrong_types_and_absurd_sizes_are_rejected_by_reason(data, reason):
    with pytest.raises(BadPacket) as e:
        decode(data)
    assert e.value.reason == reason


def test_an_estop_with_junk_fields_still_stops():
    for junk in (b'"seq": "x"', b'"t": [1]', b'"seq": 1e400', b'"t": null'):
        assert decode(b'{"v": 1, "cmd": "estop", ' + junk + b"}").kind == "estop"


def _wait(cond, timeout=10.0):
    deadline = time.perf_counter() + timeout
    while not cond() and time.perf_counter() < deadline:
        time.sleep(0.01)
    return cond()


def test_the_receiver_survives_hostile_traffic_counts_every_datagram_and_obeys_a_later_estop():
    r = fuzz.through_receiver(itertools.islice(fuzz.packets(seed=7), 3000))
    assert r["sent"] > 2500 and r["uncounted"] == 0, r
    assert r["receiver_alive"] and r["fault"] is None and "internal" not in r["rejected"]
    assert r["estop_after_obeyed"] and sum(r["accepted"].values()) > 500


def test_a_decoder_bug_is_counted_not_fatal(monkeypatch):
    import controller.sources.udp as udp

    src = UdpSource("127.0.0.1", 0)
    try:
        real = udp.decode
        monkeypatch.setattr(udp, "decode", lambda d: (_ for _ in ()).throw(ZeroDivisionError("bug"))
                            if d == b"boom" else real(d))
        tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        tx.sendto(b"boom", src.address)
        tx.sendto(wire.encode_command(wire.KIND_ESTOP), src.address)
        assert _wait(lambda: src.estop_requested)
        assert src.rejected["internal"] == 1 and "ZeroDivisionError: bug" in src.stats()["first_internal_error"]
        tx.close()
    finally:
        src.close()


# -- a thread that dies anyway stops the session safely ------------------------------------

@pytest.fixture(scope="module")
def model():
    import torch
    from model_util import micro_config, random_model

    torch.set_num_threads(1)
    return random_model(micro_config(), dtype=torch.float32)


def _options(source, sinks=("sim",), port=None, fast=False, max_seconds=None, record=None):
    from controller import session_options as so

    return so.SessionOptions(so.SourceOptions(source), robot="op3", model=so.ModelOptions(worker=False),
                          sinks=so.SinkOptions(sinks, sim_mode="pinned", bus=so.BusOptions(port)),
                          outputs=so.OutputOptions(record=record, video=so.VideoOptions(width=160, height=120)),
                          run=so.RunOptions(virtual_time=fast, max_seconds=max_seconds))


def test_a_dead_receiver_thread_stops_the_session_with_a_fault(monkeypatch, model):
    from controller.loop_bench import free_port
    from controller.session import run_session

    def die(self, data, arrival):
        raise RuntimeError("receiver broke")

    monkeypatch.setattr(UdpSource, "handle", die)
    port = free_port()

    def poke():
        tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        for _ in range(200):
            tx.sendto(b"x", ("127.0.0.1", port))
            time.sleep(0.05)
        tx.close()
    import threading

    threading.Thread(target=poke, daemon=True).start()
    rep, sink = run_session(_options(f"udp://127.0.0.1:{port}", max_seconds=20), given=(model, False))
    assert rep["stopped_by"].startswith("fault: udp://127.0.0.1") and "receiver broke" in rep["stopped_by"]
    assert rep["exit_status"] == 4 and sink.limp and rep["seconds"] < 15


def test_a_dead_bus_thread_stops_the_session_with_a_fault(monkeypatch, model, tmp_path):
    from test_controller_loop import CLIP, KEY, FakeBus

    import controller.session
    from controller.session import run_session
    from controller.sinks.recorder import read_recording
    from controller.sources.replay import load_actor

    class Breaking(FakeBus):
        def cycle(self, q):
            if len(self.goals) > 30:
                raise TypeError("a bug in the bus thread")
            return super().cycle(q)

    made = []
    monkeypatch.setattr(controller.session, "DynamixelBus", lambda *a, **k: made.append(Breaking(*a, **k)) or made[-1])
    actor, _ = load_actor(CLIP, [KEY])
    np.savez(tmp_path / "a.npz", actor=actor[:200])
    rec = tmp_path / "r.jsonl"
    rep, _ = run_session(_options(str(tmp_path / "a.npz"), sinks=("dynamixel",), port="/dev/fake",
                                  record=str(rec)), given=(model, False))
    assert rep["stopped_by"] == "fault: dynamixel: bus thread died: TypeError: a bug in the bus thread"
    assert rep["exit_status"] == 4 and made[0].torque is False
    end = read_recording(rec).end
    assert end["stopped_by"] == rep["stopped_by"] and end["exit_status"] == 4


def test_an_unwritable_recording_stops_the_session_with_a_fault(model, tmp_path):
    from test_controller_loop import CLIP, KEY

    from controller.session import run_session
    from controller.sources.replay import load_actor

    actor, _ = load_actor(CLIP, [KEY])
    np.savez(tmp_path / "a.npz", actor=actor[:60])
    rep, sink = run_session(_options(str(tmp_path / "a.npz"), fast=True, record="/dev/full"), given=(model, False))
    assert rep["stopped_by"].startswith("fault: recorder /dev/full: cannot write /dev/full")
    assert rep["exit_status"] == 4 and sink.limp
