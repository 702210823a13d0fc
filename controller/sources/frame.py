"""The actor frame on the wire: a versioned binary packet and a JSON variant.

Binary (little-endian), 20-byte header then the payload:

    offset size  field
    0      4     magic  b"RXAF"
    4      1     version (1)
    5      1     kind: 0 = frame, 1 = e-stop, 2 = end of stream
    6      2     reserved (0)
    8      4     sequence number (uint32, +1 per frame)
    12     8     timestamp (float64, sender's clock [s])
    20     672   frame only: 56 x 3 float32, ReGenNet rows (55 axis-angle [rad] + root [m])

JSON (one UTF-8 object per datagram, first byte "{"):

    {"v": 1, "seq": 12, "t": 0.4, "pose": [[x, y, z], ... 56 rows]}
    {"v": 1, "cmd": "estop"}      {"v": 1, "cmd": "end"}

`decode` validates everything (size, magic, version, kind, field types, shape, finite,
plausible ranges) and raises `BadPacket` with a short `reason` that the source counts; it
raises nothing else for any input (tests/test_controller_fuzz.py, `reactor bench fuzz`).
JSON fields are typed strictly: "v" and "seq" integers (not booleans, not 1.0), "t" a
finite number, "pose" 56 rows of 3 numbers (no strings, no nesting deeper than that).
"""

from __future__ import annotations

import json
import struct
from typing import NamedTuple

import numpy as np

from controller.errors import ControllerError
from marrs.skeleton import (  # the limits every command checks
    MAX_ROOT_DISTANCE,
    MAX_ROTATION,
    N_JOINTS,
    N_ROWS,
)

MAGIC = b"RXAF"
VERSION = 1
HEADER = struct.Struct("<4sBBHId")  # magic, version, kind, reserved, seq, timestamp
FRAME_BYTES = HEADER.size + N_ROWS * 3 * 4  # 692
KIND_FRAME, KIND_ESTOP, KIND_END = 0, 1, 2
KINDS = {KIND_FRAME: "frame", KIND_ESTOP: "estop", KIND_END: "end"}
MAX_DATAGRAM = 65_507
MAX_SEQ = 0xFFFFFFFF

# Every reason a packet can be rejected for (the source keeps one counter each).
REASONS = ("size", "magic", "version", "kind", "json", "type", "shape", "nonfinite", "range")


class BadPacket(ControllerError):
    def __init__(self, reason: str, detail: str):
        super().__init__(f"{reason}: {detail}")
        self.reason = reason


class Packet(NamedTuple):
    kind: str  # "frame" | "estop" | "end"
    seq: int
    timestamp: float  # [s] sender's clock
    pose: np.ndarray | None  # (56, 3) float32 for frames


def encode(seq: int, timestamp: float, pose: np.ndarray) -> bytes:
    pose = np.ascontiguousarray(pose, dtype="<f4")
    if pose.shape != (N_ROWS, 3):
        raise ControllerError(f"a frame must have shape ({N_ROWS}, 3), got {pose.shape}")
    return HEADER.pack(MAGIC, VERSION, KIND_FRAME, 0, seq & 0xFFFFFFFF, timestamp) + pose.tobytes()


def encode_command(kind: int, seq: int = 0, timestamp: float = 0.0) -> bytes:
    if kind not in (KIND_ESTOP, KIND_END):
        raise ControllerError(f"unknown command kind {kind}; kinds are {KIND_ESTOP} (estop), "
                              f"{KIND_END} (end)")
    return HEADER.pack(MAGIC, VERSION, kind, 0, seq & 0xFFFFFFFF, timestamp)


def encode_json(seq: int, timestamp: float, pose: np.ndarray) -> bytes:
    return json.dumps({"v": VERSION, "seq": seq, "t": timestamp,
                       "pose": np.asarray(pose, float).round(6).tolist()}).encode()


def check_pose(pose: np.ndarray) -> np.ndarray:
    if pose.shape != (N_ROWS, 3):
        raise BadPacket("shape", f"pose has shape {pose.shape}, expected ({N_ROWS}, 3)")
    if not np.isfinite(pose).all():
        row = int(np.argwhere(~np.isfinite(pose))[0][0])
        raise BadPacket("nonfinite", f"row {row} is not finite")
    with np.errstate(over="ignore"):  # float32 near its max: the norm is inf, still "range"
        norms = np.linalg.norm(pose[:N_JOINTS].astype(np.float64), axis=1)
        root = float(np.linalg.norm(pose[N_JOINTS].astype(np.float64)))
    if norms.max() > MAX_ROTATION:
        raise BadPacket("range", f"row {int(norms.argmax())} rotates {norms.max():.3g} rad > 2 pi")
    if root > MAX_ROOT_DISTANCE:
        raise BadPacket("range", f"root {pose[N_JOINTS].tolist()} is more than "
                                 f"{MAX_ROOT_DISTANCE} m from the origin")
    return pose


def decode(data: bytes) -> Packet:
    if data[:1] == b"{":
        return _decode_json(data)
    if len(data) < HEADER.size:
        raise BadPacket("size", f"{len(data)} bytes, shorter than the {HEADER.size}-byte header")
    magic, version, kind, _, seq, ts = HEADER.unpack_from(data)
    if magic != MAGIC:
        raise BadPacket("magic", f"magic {magic!r}, expected {MAGIC!r}")
    if version != VERSION:
        raise BadPacket("version", f"version {version}, this controller speaks {VERSION}")
    if kind not in KINDS:
        raise BadPacket("kind", f"kind {kind}; kinds are {KINDS}")
    if kind != KIND_FRAME:
        return Packet(KINDS[kind], seq, ts, None)
    if len(data) != FRAME_BYTES:
        raise BadPacket("size", f"frame of {len(data)} bytes, expected {FRAME_BYTES}")
    if not np.isfinite(ts):
        raise BadPacket("nonfinite", "timestamp is not finite")
    pose = np.frombuffer(data, "<f4", offset=HEADER.size).reshape(N_ROWS, 3)
    return Packet("frame", seq, ts, check_pose(pose.astype(np.float32)))


def _is_int(x) -> bool:
    return isinstance(x, int) and not isinstance(x, bool)


def _is_number(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool)


def _seq(doc: dict, default: int | None) -> int:
    if "seq" not in doc and default is not None:
        return default
    seq = doc.get("seq")
    if not _is_int(seq):
        raise BadPacket("type", f"'seq' is {_show(seq)}; it must be an integer 0..{MAX_SEQ}")
    if not 0 <= seq <= MAX_SEQ:
        raise BadPacket("range", f"sequence number {_show(seq)} outside 0..{MAX_SEQ}")
    return seq


def _timestamp(doc: dict, default: float | None) -> float:
    if "t" not in doc and default is not None:
        return default
    t = doc.get("t")
    if not _is_number(t):
        raise BadPacket("type", f"'t' is {_show(t)}; it must be a number [s]")
    try:
        t = float(t)
    except OverflowError:  # an integer too large for a float
        raise BadPacket("range", f"'t' = {_show(t)} does not fit a float64") from None
    if not np.isfinite(t):
        raise BadPacket("nonfinite", "timestamp is not finite")
    return t


def _pose(rows) -> np.ndarray:
    if not isinstance(rows, list) or len(rows) != N_ROWS:
        n = len(rows) if isinstance(rows, list) else _show(rows)
        raise BadPacket("shape", f"'pose' must be a list of {N_ROWS} rows [x, y, z], got {n}")
    for k, row in enumerate(rows):
        if not isinstance(row, list) or len(row) != 3:
            raise BadPacket("shape", f"pose row {k} is {_show(row)}, expected [x, y, z]")
        if not all(_is_number(x) for x in row):
            raise BadPacket("type", f"pose row {k} is {_show(row)}; its entries must be numbers")
    try:
        pose = np.array(rows, dtype=np.float64)
    except OverflowError:  # an integer beyond float64
        raise BadPacket("range", "a pose entry does not fit a float64") from None
    with np.errstate(over="ignore", invalid="ignore"):
        return check_pose(pose.astype(np.float32))  # beyond float32 -> inf -> "nonfinite"


def _show(x, n: int = 40) -> str:
    """A short, safe rendering of a value from the wire (it may be huge)."""
    if _is_int(x) and x.bit_length() > 64:
        return f"an integer of {x.bit_length()} bits"
    text = repr(x) if isinstance(x, (int, float, str, bool)) or x is None else type(x).__name__
    return text if len(text) <= n else text[: n - 3] + "..."


def _decode_json(data: bytes) -> Packet:
    try:
        doc = json.loads(data.decode("utf-8"))
    except (UnicodeDecodeError, ValueError) as e:  # JSONDecodeError, and ints too long to parse
        raise BadPacket("json", f"not JSON ({str(e)[:80]})") from None
    except RecursionError:
        raise BadPacket("json", "JSON nested too deeply") from None
    if not isinstance(doc, dict):
        raise BadPacket("json", f"expected an object, got {type(doc).__name__}")
    v = doc.get("v")
    if not _is_int(v) or v != VERSION:
        raise BadPacket("version", f"version {_show(v)}, this controller speaks {VERSION}")
    if "cmd" in doc:
        cmd = doc["cmd"]
        if cmd not in ("estop", "end") or not isinstance(cmd, str):
            raise BadPacket("kind", f"command {_show(cmd)}; commands are 'estop', 'end'")
        # an e-stop acts even when its optional fields are junk: stopping is always safe
        try:
            seq, t = _seq(doc, 0), _timestamp(doc, 0.0)
        except BadPacket:
            if cmd != "estop":
                raise
            seq, t = 0, 0.0
        return Packet(cmd, seq, t, None)
    for key in ("seq", "t", "pose"):
        if key not in doc:
            raise BadPacket("json", f"a frame needs 'seq', 't' and 'pose'; {key!r} is missing")
    return Packet("frame", _seq(doc, None), _timestamp(doc, None), _pose(doc["pose"]))
