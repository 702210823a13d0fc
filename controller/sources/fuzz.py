"""Hostile traffic for the actor stream: a seeded generator of datagrams over both wire
formats (binary and JSON) and every kind (frame, e-stop, end), valid and mutated.

Used by the fuzz tests, `reactor bench fuzz` (millions of packets through `decode`) and
`reactor bench soak` (the same traffic at a running controller). Mutations: bit flips,
truncation and extension, header fields replaced (magic, version, kind, sequence number,
timestamp), poses of NaN, inf, huge and denormal values; for JSON, every field replaced by
a value of another type or an absurd size (huge integers, 1e308, deep nesting, strings,
booleans, nulls, ragged or long lists), broken UTF-8 and truncated text.
"""

from __future__ import annotations

import json
import socket
import struct
import time
from collections.abc import Iterator

import numpy as np

from controller.sources import frame as wire
from controller.sources.udp import UdpSource
from marrs.skeleton import N_ROWS

# Values of the wrong type or an absurd size, for any JSON field.
_ODD = [None, True, False, 0, -1, 1.0, 1.5, 2**31, 2**32, 2**63, 2**64, -(2**70), 10**400, 1e308, -1e308,
        "1", "", "estop", "nan", "NaN", [], [1], [[1, 2, 3]], {}, {"a": 1}, [None] * 56,
        [[0, 0, "x"]] * 56, [[1e308, 1e308, 1e308]] * 56, [[10**400, 0, 0]] * 56, [[True, 0, 0]] * 56,
        [[0.0, 0.0]] * 56, [[0.0, 0.0, 0.0, 0.0]] * 56, [[0.0, 0.0, 0.0]] * 57, [[[0.0, 0.0, 0.0]]] * 56]
_ODD_FLOATS = np.array([np.nan, np.inf, -np.inf, 3.4e38, -3.4e38, 1e-45, 7.0, 1e6], np.float32)


def valid_pose(rng: np.random.Generator) -> np.ndarray:
    p = np.zeros((N_ROWS, 3), np.float32)
    p[: N_ROWS - 1] = rng.uniform(-0.5, 0.5, (N_ROWS - 1, 3))
    p[N_ROWS - 1] = (rng.uniform(-1, 1), 0.9, rng.uniform(-1, 1))
    return p


def _json_frame(rng, seq: int, t: float) -> dict:
    return {"v": 1, "seq": seq, "t": t, "pose": np.round(valid_pose(rng).astype(float), 4).tolist()}


def _deep(depth: int) -> bytes:
    return b'{"v": 1, "seq": 1, "t": 0, "pose": ' + b"[" * depth + b"]" * depth + b"}"


def _mutate_json(rng: np.random.Generator, doc: dict) -> bytes:
    doc = dict(doc)
    how = int(rng.integers(7))
    keys = ["v", "seq", "t", "pose", "cmd"]
    if how <= 2:  # one field (or a new one) replaced by an odd value
        k = keys[int(rng.integers(len(keys)))]
        doc[k] = _ODD[int(rng.integers(len(_ODD)))]
    elif how == 3:  # a field removed
        if doc:
            doc.pop(list(doc)[int(rng.integers(len(doc)))])
    elif how == 4 and isinstance(doc.get("pose"), list):  # one pose entry replaced
        rows = [list(r) for r in doc["pose"]]
        r, c = int(rng.integers(len(rows))), int(rng.integers(3))
        rows[r][c] = _ODD[int(rng.integers(len(_ODD)))]
        doc["pose"] = rows
    elif how == 5:
        return _deep(int(rng.choice([10, 100, 1000, 20000])))
    text = json.dumps(doc, allow_nan=True).encode()
    if how == 6:  # the text itself damaged: cut, or a byte replaced (broken UTF-8 too)
        b = bytearray(text)
        if rng.random() < 0.5:
            return bytes(b[: int(rng.integers(1, len(b)))])
        b[int(rng.integers(1, len(b)))] = int(rng.integers(256))
        return bytes(b)
    return text


def _mutate_binary(rng: np.random.Generator, data: bytes) -> bytes:
    b = bytearray(data)
    how = int(rng.integers(6))
    if how == 0:  # bit flips anywhere
        for _ in range(int(rng.integers(1, 8))):
            i = int(rng.integers(len(b)))
            b[i] ^= 1 << int(rng.integers(8))
    elif how == 1:  # truncated or extended
        if rng.random() < 0.5:
            return bytes(b[: int(rng.integers(0, len(b)))])
        return bytes(b) + rng.bytes(int(rng.integers(1, 64)))
    elif how == 2:  # a header field replaced
        field = int(rng.integers(5))
        if field == 0:
            b[0:4] = rng.bytes(4)
        elif field == 1:
            b[4] = int(rng.integers(256))
        elif field == 2:
            b[5] = int(rng.integers(256))
        elif field == 3:
            b[8:12] = struct.pack("<I", int(rng.integers(2**32)))
        else:
            b[12:20] = struct.pack("<d", float(rng.choice([np.nan, np.inf, -np.inf, 1e300, -1e300, 0.0])))
    elif how == 3 and len(b) == wire.FRAME_BYTES:  # odd floats in the pose
        pose = np.frombuffer(bytes(b[wire.HEADER.size :]), "<f4").copy()
        idx = rng.integers(len(pose), size=int(rng.integers(1, 6)))
        pose[idx] = _ODD_FLOATS[rng.integers(len(_ODD_FLOATS), size=len(idx))]
        b[wire.HEADER.size :] = pose.tobytes()
    elif how == 4:  # random bytes of a random length, sometimes with a good magic
        n = int(rng.choice([0, 1, 19, 20, 21, 691, 692, 693, 2000]))
        out = bytearray(rng.bytes(n))
        if n >= 4 and rng.random() < 0.5:
            out[0:4] = wire.MAGIC
        return bytes(out)
    else:  # a far sequence number or timestamp in an otherwise valid packet
        b[8:12] = struct.pack("<I", int(rng.integers(2**32)))
        b[12:20] = struct.pack("<d", float(rng.uniform(-1e9, 1e9)))
    return bytes(b)


def packets(seed: int, valid_share: float = 0.3) -> Iterator[bytes]:
    """Endless datagrams: about `valid_share` of them valid, the rest mutated; both
    formats, all kinds. The same seed gives the same datagrams."""
    rng = np.random.default_rng(seed)
    seq = 0
    while True:
        seq += 1
        fmt_json = rng.random() < 0.5
        kind = int(rng.choice([wire.KIND_FRAME, wire.KIND_ESTOP, wire.KIND_END], p=[0.8, 0.1, 0.1]))
        t = seq / 30.0
        if fmt_json:
            doc = _json_frame(rng, seq, t) if kind == wire.KIND_FRAME else \
                {"v": 1, "cmd": wire.KINDS[kind], "seq": seq, "t": t}
            yield json.dumps(doc).encode() if rng.random() < valid_share else _mutate_json(rng, doc)
        else:
            data = wire.encode(seq, t, valid_pose(rng)) if kind == wire.KIND_FRAME else \
                wire.encode_command(kind, seq, t)
            yield data if rng.random() < valid_share else _mutate_binary(rng, data)


def decode_all(datagrams) -> dict:
    """Decode every datagram; {"accepted": {kind: n}, "rejected": {reason: n}, "crashes":
    n, "first_crash": text}: a crash is any exception other than BadPacket."""
    accepted: dict[str, int] = {}
    rejected: dict[str, int] = {}
    crashes, first = 0, None
    for d in datagrams:
        try:
            p = wire.decode(d)
        except wire.BadPacket as e:
            rejected[e.reason] = rejected.get(e.reason, 0) + 1
            continue
        except Exception as e:  # noqa: BLE001 - counted: the point of fuzzing
            crashes += 1
            first = first or f"{type(e).__name__}: {e} on {d[:80]!r}"
            continue
        accepted[p.kind] = accepted.get(p.kind, 0) + 1
    return {"accepted": accepted, "rejected": rejected, "crashes": crashes, "first_crash": first}


def through_receiver(datagrams, pace_every: int = 100) -> dict:
    """Send datagrams (e-stops left out) to a fresh `UdpSource` on 127.0.0.1, then one
    binary e-stop: every datagram must be counted (accepted or rejected by reason), the
    receiver alive, and the e-stop obeyed."""

    src = UdpSource("127.0.0.1", 0)
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sent = 0
    drops0 = kernel_udp_drops()
    try:
        for d in datagrams:
            if is_estop(d):
                continue
            tx.sendto(d, src.address)
            sent += 1
            if sent % pace_every == 0:  # stay inside the socket buffer, and drain the frames
                time.sleep(0.002)
                src.poll(0.0)
        deadline = time.perf_counter() + 10.0
        while sum(src.accepted.values()) + sum(src.rejected.values()) < sent and time.perf_counter() < deadline:
            src.poll(0.01)
        counted = sum(src.accepted.values()) + sum(src.rejected.values())
        tx.sendto(wire.encode_command(wire.KIND_ESTOP), src.address)
        deadline = time.perf_counter() + 5.0
        while not src.estop_requested and time.perf_counter() < deadline:
            src.poll(0.01)
        st = src.stats()
        drops = None if drops0 is None else kernel_udp_drops() - drops0
        return {"sent": sent, "counted": counted, "uncounted": sent - counted,
                "kernel_drops": drops,  # full socket buffers (this host, every socket): never read
                "uncounted_beyond_kernel_drops": None if drops is None else max(sent - counted - drops, 0),
                "receiver_alive": st["receiver_alive"], "fault": st["fault"],
                "estop_after_obeyed": src.estop_requested, "accepted": st["accepted"],
                "rejected": st["rejected"], "sequencer": {k: v for k, v in st.items() if isinstance(v, int)}}
    finally:
        tx.close()
        src.close()


def command_kind(d: bytes) -> str | None:
    """"estop" or "end" when a datagram decodes as that command, else None."""
    try:
        kind = wire.decode(d).kind
    except Exception:  # noqa: BLE001
        return None
    return kind if kind != "frame" else None


def is_estop(d: bytes) -> bool:
    """Whether a datagram decodes as an e-stop."""
    return command_kind(d) == "estop"


def kernel_udp_drops() -> int | None:
    """The host's count of UDP datagrams dropped on full receive buffers (RcvbufErrors in
    /proc/net/snmp), None where it cannot be read."""
    try:
        lines = [ln.split() for ln in open("/proc/net/snmp").read().splitlines() if ln.startswith("Udp:")]
        return int(lines[1][lines[0].index("RcvbufErrors")])
    except (OSError, ValueError, IndexError):
        return None
