"""The actor stream: the wire frame, validation counters, sequencing, and the UDP source
on 127.0.0.1 (bounded loops only)."""

from __future__ import annotations

import socket
import time

import numpy as np
import pytest

from controller.sources import frame as wire
from controller.sources.frame import BadPacket, Packet, decode
from controller.sources.sequencer import Sequencer
from controller.sources.udp import UdpSource


def pose(k: float = 0.0) -> np.ndarray:
    p = np.zeros((56, 3), np.float32)
    p[:55] = 0.1 * np.sin(k + np.arange(55))[:, None]
    p[55] = (0.0, 0.9, k * 0.01)
    return p


def test_binary_and_json_round_trip():
    p = pose(1.0)
    a = decode(wire.encode(7, 1.25, p))
    assert (a.kind, a.seq, a.timestamp) == ("frame", 7, 1.25) and np.array_equal(a.pose, p)
    assert len(wire.encode(7, 1.25, p)) == wire.FRAME_BYTES == 692
    b = decode(wire.encode_json(8, 2.5, p))
    assert b.seq == 8 and np.allclose(b.pose, p, atol=1e-6)
    assert decode(wire.encode_command(wire.KIND_ESTOP)).kind == "estop"
    assert decode(b'{"v": 1, "cmd": "end"}').kind == "end"


@pytest.mark.parametrize("data, reason", [
    (b"\x00" * 5, "size"),
    (b"XXXX" + wire.encode(0, 0.0, pose())[4:], "magic"),
    (wire.encode(0, 0.0, pose())[:4] + b"\x09" + wire.encode(0, 0.0, pose())[5:], "version"),
    (wire.encode(0, 0.0, pose())[:5] + b"\x07" + wire.encode(0, 0.0, pose())[6:], "kind"),
    (wire.encode(0, 0.0, pose())[:-4], "size"),
    (wire.encode(0, 0.0, np.full((56, 3), np.nan, np.float32)), "nonfinite"),
    (wire.encode(0, 0.0, np.full((56, 3), 9.0, np.float32)), "range"),
    (b"{not json", "json"),
    (b'{"v": 1, "seq": 1, "t": 0, "pose": [[0, 0]]}', "shape"),
    (b'{"v": 2, "seq": 1, "t": 0, "pose": []}', "version"),
])
def test_malformed_packets_are_rejected_with_a_reason(data, reason):
    with pytest.raises(BadPacket) as e:
        decode(data)
    assert e.value.reason == reason


def packets(seqs, t0=0.0):
    return [Packet("frame", s, t0 + s / 30, pose(s)) for s in seqs]


def test_sequencer_drops_duplicates_and_old_frames_and_fills_short_gaps():
    sq = Sequencer(max_fill=3)
    out = []
    for p in packets([0, 1, 1, 3, 2, 4, 9, 10]):
        out += sq.accept(p, p.timestamp)
    seqs = [f.seq for f in out]
    assert seqs == [0, 1, 2, 3, 4, 9, 10]  # 2 filled, the late 2 dropped, 5..8 lost
    assert [f.index for f in out] == list(range(7))
    assert out[2].filled and np.allclose(out[2].pose, (pose(1) + pose(3)) / 2, atol=1e-6)
    assert out[5].new_segment  # after a gap too long to fill
    c = sq.counts
    assert (c["duplicate"], c["out_of_order"], c["gap_filled"], c["gap_lost"]) == (1, 1, 1, 4)


def test_sequencer_counts_late_frames_and_sender_restarts():
    sq = Sequencer(late_s=0.1)
    for p in packets(range(5)):
        sq.accept(p, p.timestamp + 0.001)
    late = packets([5])[0]
    assert sq.accept(late, late.timestamp + 0.5)  # delivered, but counted
    assert sq.counts["late"] == 1
    # a restarted sender: the first packet of the new numbering is held, the second confirms it
    assert sq.accept(packets([0])[0]._replace(seq=0xFFFF_0000), 1.0) == []
    f = sq.accept(packets([0])[0]._replace(seq=0xFFFF_0001), 1.03)
    assert [x.seq for x in f] == [0xFFFF_0000, 0xFFFF_0001] and f[0].new_segment and not f[1].new_segment
    assert sq.counts["restart"] == 1 and sq.counts["outlier"] == 1


def test_one_far_sequence_number_is_dropped_not_a_reset_nor_billions_lost():
    """A packet numbered far ahead (or far back) among a live stream: counted once as an
    outlier, the stream goes on without a new segment and with no frames counted lost."""
    sq = Sequencer()
    out = []
    for p in packets(range(10)):
        out += sq.accept(p, p.timestamp)
    for bad in (0x7FFF_FFFF, 3_000_000_000, 5, 0xFFFF_FF00):
        p = packets([10])[0]._replace(seq=bad)
        out += sq.accept(p, p.timestamp)
    for p in packets(range(10, 20)):
        out += sq.accept(p, p.timestamp)
    assert [f.seq for f in out] == list(range(20)) and not any(f.new_segment for f in out)
    c = sq.counts
    assert c["outlier"] == 3 and c["out_of_order"] == 1  # 5 is just old
    assert c["gap_lost"] == 0 and c["restart"] == 0


def test_a_long_gap_counts_at_most_what_the_time_allows():
    sq = Sequencer()
    for p in packets(range(5)):
        sq.accept(p, p.timestamp)
    p = packets([400])[0]  # 13 s later by its number, and it arrives 13 s later: a real gap
    f = sq.accept(p, p.timestamp)
    assert f[0].new_segment and sq.counts["gap_lost"] == 395
    p = packets([100_000])[0]._replace(timestamp=400 / 30 + 0.1)  # arrives 0.1 s later: no
    assert sq.accept(p, p.timestamp) == [] and sq.counts["gap_lost"] == 395


def test_one_far_future_timestamp_marks_nothing_late():
    sq = Sequencer(late_s=0.1)
    out = []
    for p in packets(range(30)):
        out += sq.accept(p, p.timestamp + 0.01)
    poison = packets([30])[0]._replace(timestamp=1e9)
    out += sq.accept(poison, 30 / 30 + 0.01)
    for p in packets(range(31, 200)):
        out += sq.accept(p, p.timestamp + 0.01)
    assert len(out) == 200 and sq.counts["late"] == 0 and sq.counts["clock_outlier"] == 1
    # a truly late frame is still seen
    p = packets([200])[0]
    sq.accept(p, p.timestamp + 0.5)
    assert sq.counts["late"] == 1


def test_a_sender_whose_clock_jumps_is_followed_after_a_few_frames():
    sq = Sequencer(late_s=0.1, confirm=3)
    for p in packets(range(30)):
        sq.accept(p, p.timestamp)
    for p in packets(range(30, 100)):  # the sender's clock jumped 1000 s ahead
        sq.accept(p._replace(timestamp=p.timestamp + 1000), p.timestamp)
    assert sq.counts["clock_reset"] == 1 and sq.counts["clock_outlier"] == 2 and sq.counts["late"] == 0
    p = packets([100])[0]
    sq.accept(p._replace(timestamp=p.timestamp + 1000), p.timestamp + 0.5)
    assert sq.counts["late"] == 1


def test_udp_source_burst_malformed_and_counts():
    src = UdpSource("127.0.0.1", 0)
    try:
        tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        for s in range(20):  # a burst: 20 frames at once
            tx.sendto(wire.encode(s, time.perf_counter(), pose(s)), src.address)
        tx.sendto(b"garbage!", src.address)
        tx.sendto(wire.encode(5, 0.0, pose()), src.address)  # out of order
        tx.sendto(wire.encode_json(20, time.perf_counter(), pose(20)), src.address)
        got, deadline = [], time.perf_counter() + 5.0
        while len(got) < 21 and time.perf_counter() < deadline:
            got += src.poll(0.1)
        assert [f.seq for f in got] == list(range(21))
        time.sleep(0.05)
        st = src.stats()
        assert st["rejected"] == {"size": 1} and st["out_of_order"] == 1
        tx.sendto(wire.encode_command(wire.KIND_ESTOP), src.address)
        deadline = time.perf_counter() + 2.0
        while not src.estop_requested and time.perf_counter() < deadline:
            src.poll(0.05)
        assert src.estop_requested
        tx.close()
    finally:
        src.close()


def test_udp_source_binds_localhost_by_default():
    src = UdpSource(port=0)
    try:
        assert src.address[0] == "127.0.0.1"
    finally:
        src.close()
