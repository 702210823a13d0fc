"""The bus's fast paths compute exactly what the plain code they replaced computes:
the rate limiter's stopping rule batched over joints and candidates, the word-table
CRC-16, the SDK packet handler's CRC and stuffing, the virtual servo's register access.
Each is checked bit for bit against a reference written out here (the earlier code, or
the protocol's definition) on random inputs and on the edges."""

from __future__ import annotations

import numpy as np
import pytest

from controller.safety import RateLimiter, SafetyConfig, SafetyFilter


# -- the rate limiter: the earlier implementation, verbatim -------------------------------
def _ref_v_stop(distance, adt, dt):
    d = np.maximum(distance, 0.0) / dt
    approx = adt * (np.sqrt(0.25 + 2 * d / adt) - 0.5)
    best = np.minimum(d, adt * (1 - 1e-12))
    for dm in (-1, 0, 1):
        m = np.maximum(np.floor(approx / adt) + dm, 0.0)
        v = (d + adt * m * (m + 1) / 2) / (m + 1)
        ok = (v >= m * adt - 1e-12) & (v < (m + 1) * adt)
        best = np.where(ok, np.maximum(best, v), best)
    return best


def _ref_propose(r: RateLimiter, target, dt, v_prev=None):
    if dt <= 1e-6:
        return r.q.copy(), r.v.copy(), False
    v_prev = r.v if v_prev is None else v_prev
    a, vmax = r.max_acceleration, r.max_velocity
    err = np.clip(target, r.lo, r.hi) - r.q
    adt = a * dt
    h = max(dt, r.dt_max)
    v_want = np.sign(err) * np.minimum(np.abs(err) / dt, _ref_v_stop(np.abs(err), a * h, h))
    v = np.clip(v_want, v_prev - adt, v_prev + adt)
    v = np.clip(v, -vmax, vmax)
    v = np.minimum(v, _ref_v_stop(r.hi - r.q, a * h, h))
    v = np.maximum(v, -_ref_v_stop(r.q - r.lo, a * h, h))
    limited = bool(np.any(np.abs(v - v_want) > 1e-9))
    q = np.clip(r.q + v * dt, r.lo, r.hi)
    return q, (q - r.q) / dt, limited


def _same(a, b):
    """Bit for bit, signed zeros included."""
    a, b = np.asarray(a), np.asarray(b)
    return a.shape == b.shape and a.tobytes() == b.tobytes()


def test_v_stop_matches_the_reference_bit_for_bit():
    from controller.safety import _v_stop

    rng = np.random.default_rng(1)
    for _ in range(300):
        n = int(rng.integers(1, 70))
        dt = float(rng.choice([0.001, 0.004, 0.008, 0.02, rng.uniform(1e-5, 0.05)]))
        adt = float(rng.uniform(0.1, 200.0)) * dt
        d = rng.choice([rng.uniform(-0.1, 3.0, n), rng.exponential(1e-4, n), np.zeros(n), -np.zeros(n),
                        np.round(rng.uniform(0, 2, n), 3)])
        assert _same(_v_stop(d, adt, dt), _ref_v_stop(d, adt, dt))


def test_rate_limiter_matches_the_reference_over_random_streams():
    rng = np.random.default_rng(2)
    for trial in range(40):
        n = int(rng.integers(1, 25))
        lo = rng.uniform(-3, 0, n)
        hi = lo + rng.uniform(0, 4, n)
        if trial % 5 == 0:
            hi[0] = lo[0]  # an empty range
        r = RateLimiter(lo, hi, float(rng.uniform(0.5, 8)), float(rng.uniform(5, 80)), 0.02)
        ref = RateLimiter(lo, hi, r.max_velocity, r.max_acceleration, 0.02)
        q0 = rng.uniform(lo - 0.5, hi + 0.5)
        assert _same(r.reset(q0), ref.reset(q0))
        for _ in range(150):
            kind = rng.integers(4)
            target = (rng.uniform(lo - 1, hi + 1) if kind == 0 else r.q + rng.normal(0, 0.05, n) if kind == 1
                      else np.where(rng.random(n) < 0.5, lo, hi) if kind == 2 else r.q.copy())
            dt = float(rng.choice([0.0, 1e-7, 0.001, 0.003, 0.008, 0.02, 0.05]))
            v_prev = None if rng.random() < 0.7 else np.zeros(n)
            got, want = r.propose(target, dt, v_prev), _ref_propose(ref, target, dt, v_prev)
            assert _same(got[0], want[0]) and _same(got[1], want[1]) and got[2] == want[2]
            if rng.random() < 0.9:  # sometimes the caller could not send it
                r.accept(got[0], got[1])
                ref.accept(want[0], want[1])
    assert _same(r.propose([0.0] * n, 0.01)[0], _ref_propose(ref, [0.0] * n, 0.01)[0])  # a list target


def test_safety_filter_unchanged_by_the_batched_rule():
    rng = np.random.default_rng(3)
    limits = np.stack([rng.uniform(-2, -0.1, 20), rng.uniform(0.1, 2, 20)], 1)
    f = SafetyFilter(limits, 0.008, SafetyConfig())
    ref = RateLimiter(f.lo, f.hi, 4.0, 40.0, 0.008)
    q = f.reset(np.zeros(20))
    ref.reset(np.zeros(20))
    for k in range(400):
        target = rng.uniform(-2.5, 2.5, 20) if k % 50 == 0 else q + rng.normal(0, 0.02, 20)
        q = f(target)
        want = _ref_propose(ref, target, 0.008)
        ref.accept(want[0], want[1])
        assert _same(q, want[0])


# -- CRC-16: word table against the bitwise definition -------------------------------------
def _random_packets(rng, count=400):
    """Random byte strings, half of them with FF FF FD (FD) runs spliced in."""
    for _ in range(count):
        body = bytearray(rng.integers(0, 256, int(rng.integers(0, 300))).astype(np.uint8).tobytes())
        if rng.random() < 0.5 and len(body) > 8:
            for _ in range(int(rng.integers(1, 4))):
                k = int(rng.integers(0, len(body) - 4))
                body[k : k + 4] = bytes((0xFF, 0xFF, 0xFD, 0xFD if rng.random() < 0.5 else 0x00))
        yield bytes(body)


def test_crc16_matches_the_bitwise_definition():
    from dynamixel.packet import crc16, crc16_bitwise

    rng = np.random.default_rng(4)
    assert crc16(b"") == 0 and crc16(b"", 0x1234) == 0x1234
    for data in _random_packets(rng):
        start = int(rng.integers(0, 0x10000))
        want = crc16_bitwise(data, start)
        assert crc16(data, start) == want
        assert crc16(bytearray(data), start) == want and crc16(list(data), start) == want
        assert crc16(memoryview(data), start) == want
    # a ping's example packet from the ROBOTIS e-manual: FF FF FD 00 01 03 00 01 | CRC 19 4E
    assert crc16(bytes.fromhex("FFFFFD00010300 01".replace(" ", ""))) == 0x4E19


def test_tuned_packet_handler_computes_what_the_sdks_does():
    from dynamixel_sdk import PacketHandler

    from controller.bus.port import TunedPacketHandler

    sdk, fast = PacketHandler(2.0), TunedPacketHandler()
    rng = np.random.default_rng(5)
    for data in _random_packets(rng):
        words = list(data)
        for size in {0, len(words), max(len(words) - 2, 0)}:
            for start in (0, int(rng.integers(0, 0x10000))):
                assert fast.updateCRC(start, words, size) == sdk.updateCRC(start, words, size)
        # a packet whose LEN covers INST..CRC: stuffing in, stuffing out, as the SDK does
        if len(data) < 3:
            continue
        n = len(data) + 2
        packet = [0xFF, 0xFF, 0xFD, 0x00, int(rng.integers(0, 253)), n & 0xFF, n >> 8, *words, 0x12, 0x34]
        for method in ("addStuffing", "removeStuffing"):
            a, b = list(packet), list(packet)
            ra, rb = getattr(fast, method)(a), getattr(sdk, method)(b)
            assert a == b and ra == rb, method


def test_stuffing_fast_paths_match_the_byte_loops():
    import dynamixel.packet as P

    rng = np.random.default_rng(6)
    for data in _random_packets(rng):
        s = P.stuff(data)
        assert P.unstuff(s) == data
        # the loops themselves, on data that forces them (a pattern appended)
        assert P.stuff(data + b"\xff\xff\xfd")[:-4] == s
        assert P.unstuff(data + b"\xff\xff\xfd\xfd") == P.unstuff(data) + b"\xff\xff\xfd"


# -- the virtual servo's registers and the driver's state decoding -----------------------
def test_servo_register_access_matches_register_decode():
    from dynamixel.control_table import Reg
    from sim.dxl.servo import VirtualServo

    rng = np.random.default_rng(7)
    s = VirtualServo(5)
    for _ in range(20):
        s.memory[:] = rng.integers(0, 256, len(s.memory)).astype(np.uint8).tobytes()
        s._dirty = False
        for name, reg in s.table.registers.items():
            assert s.get(name) == reg.decode(s.memory[reg.address : reg.end]), name
            value = int(rng.integers(-(2 ** (8 * reg.size - 1)) if reg.signed else 0,
                                     2 ** (8 * reg.size - 1 if reg.signed else 8 * reg.size)))
            s._set(name, value)
            assert s.memory[reg.address : reg.end] == reg.encode(value)
        assert s.torque_on == (s.get(Reg.TORQUE_ENABLE) == 1)
        assert s.id == s.get(Reg.ID)


def test_driver_state_decoding_matches_register_decode():
    from controller.bus.driver import DynamixelBus, _fields_struct
    from dynamixel.control_table import Reg
    from dynamixel.servo_table import demo_table

    bus = DynamixelBus("/dev/null", 2_000_000, demo_table(range(1, 21)))
    assert bus._state_struct is not None
    address, length = bus._state_span
    rng = np.random.default_rng(8)
    got = {i: rng.integers(0, 256, length).astype(np.uint8).tobytes() for i in bus.ids}
    regs = [bus.reg(r) for r in (Reg.PRESENT_CURRENT, Reg.PRESENT_VELOCITY, Reg.PRESENT_POSITION)]
    want = tuple([r.decode(got[i][r.address - address : r.end - address]) for i in bus.ids] for r in regs)
    assert bus._state_fields(got) == want
    bus._state_struct = None  # the general path gives the same
    assert bus._state_fields(got) == want
    assert _fields_struct(bus._state_span, regs[::-1]) is None  # not in address order


# -- the emulator's writes: one per status packet ----------------------------------------
def test_fast_sync_read_blocks_go_out_as_one_packet_split_only_by_a_stall():
    from sim.dxl import VirtualChain
    from sim.dxl.chain import Reply
    from sim.dxl.link import VirtualBus

    with VirtualBus(VirtualChain([1]), baud=2_000_000) as link:
        blocks = [Reply(1, b"a" * 12, 2e-6, True), Reply(2, b"b" * 14, 0.0, True), Reply(3, b"c" * 14, 0.0, False),
                  Reply(4, b"d" * 21, 2e-6)]
        t0 = link.wire.free_at = 1e9  # a wire clock far ahead: dues are pure model times
        out = list(link._packets(iter(blocks)))
        assert [d for d, _ in out] == [b"a" * 12 + b"b" * 14 + b"c" * 14, b"d" * 21]
        byte = 10 / 2_000_000
        assert out[0][1] == pytest.approx(t0 + 2e-6 + 40 * byte) and out[1][1] == pytest.approx(out[0][1] + 2e-6 + 21 * byte)
        stalled = [blocks[0], blocks[1]._replace(delay=0.01), blocks[2]]
        assert [d for d, _ in link._packets(iter(stalled))] == [b"a" * 12, b"b" * 14 + b"c" * 14]
        cut = [blocks[0], blocks[1]]  # a silent servo: the packet ends where its blocks end
        assert [d for d, _ in link._packets(iter(cut))] == [b"a" * 12 + b"b" * 14]


def test_clamp_ticks_and_step_cap_match_np_clip():
    from controller.bus.conversion import Converter
    from controller.bus.safety import StepLimiter
    from dynamixel.servo_table import demo_table

    conv = Converter(demo_table(range(1, 21), lower=-1.0, upper=1.0))
    cap = StepLimiter(0.1)
    rng = np.random.default_rng(9)
    for _ in range(200):
        q = rng.uniform(-2, 2, 20)
        q[rng.random(20) < 0.2] = rng.choice([-1.0, 1.0, 0.0, -0.0])
        assert _same(conv.clamp(q), np.clip(q, conv.lower, conv.upper))
        t = np.rint(conv._raw_ticks(np.clip(q, conv.lower, conv.upper)))
        assert _same(conv.to_ticks(q), np.clip(t, conv.tick_min, conv.tick_max).astype(np.int64))
        last = rng.uniform(-1, 1, 20)
        cap.reset(last)
        assert _same(cap.limit(q), last + np.clip(q - last, -0.1, 0.1))
