"""The VMC protocol as an actor source: `vmc://HOST:PORT` (OSC over UDP; performers send
to port 39539 by default).

A frame is the state of every bone after one bundle (or, for senders that send bare
messages, at each `/VMC/Ext/T`, `/VMC/Ext/OK` or `/VMC/Ext/Blend/Apply`); its time is the
sender's `/VMC/Ext/T` when one came with it, else the arrival. Bones map onto SMPL-X in
marrs.mocap.vmc. What is not OSC, or a bone/root message with the wrong arguments or
non-finite values, is dropped and counted (`rejected`: osc, args, nonfinite, bone).
"""

from __future__ import annotations

import logging
import os

import numpy as np
from pythonosc.osc_bundle_builder import IMMEDIATELY, OscBundleBuilder
from pythonosc.osc_message_builder import OscMessageBuilder
from pythonosc.osc_packet import OscPacket, ParseError

from controller.sources.stream import StreamSource
from marrs.mocap.vmc import UNITY_TO_JOINT, bones_to_pose, pose_to_bones

DEFAULT_PORT = 39539
ROOT, BONE, TIME = "/VMC/Ext/Root/Pos", "/VMC/Ext/Bone/Pos", "/VMC/Ext/T"
FRAME_ENDS = ("/VMC/Ext/T", "/VMC/Ext/OK", "/VMC/Ext/Blend/Apply")


def _not_from_pythonosc(record: logging.LogRecord) -> bool:
    """python-osc logs a warning on the root logger for every malformed bundle part; the
    source counts those instead (a flood of garbage must not flood stderr)."""
    return f"{os.sep}pythonosc{os.sep}" not in record.pathname


logging.getLogger().addFilter(_not_from_pythonosc)


class VmcSource(StreamSource):
    def __init__(self, host: str = "127.0.0.1", port: int = DEFAULT_PORT, clock=None):
        super().__init__(f"vmc://{host}:{port}", clock)
        self._root: tuple[np.ndarray, np.ndarray] | None = None
        self._bones: dict[str, tuple[np.ndarray, np.ndarray]] = {}
        self._dirty = False
        self._sender_time: float | None = None
        self.listen_udp(host, port, self.handle)

    def handle(self, data: bytes, arrival: float) -> None:
        """One datagram: an OSC bundle or message."""
        try:
            messages = [m.message for m in OscPacket(data).messages]
        except (ParseError, ValueError, IndexError, TypeError, OverflowError):
            messages = []
        if not messages:  # not OSC, or a bundle with nothing readable inside
            self.reject("osc")
            return
        ends = False
        for msg in messages:
            self._message(msg.address, list(msg.params))
            ends = ends or msg.address in FRAME_ENDS
        if self._dirty and (data.startswith(b"#bundle") or ends):
            t = self._sender_time if self._sender_time is not None else arrival
            self._sender_time = None
            self._dirty = False
            if "Hips" in self._bones:
                self.deliver(t, bones_to_pose(self._root, self._bones), arrival)
            else:
                self.counts["frames_without_hips"] += 1

    def _message(self, address: str, args: list) -> None:
        if address in (ROOT, BONE):
            if len(args) < 8 or not isinstance(args[0], str) or not all(
                    isinstance(a, int | float) and not isinstance(a, bool) for a in args[1:8]):
                self.reject("args")
                return
            values = np.asarray(args[1:8], dtype=np.float64)
            if not np.isfinite(values).all():
                self.reject("nonfinite")
                return
            norm = np.linalg.norm(values[3:])
            if norm < 1e-6:
                self.reject("args")
                return
            transform = (values[:3], values[3:] / norm)
            if address == ROOT:
                self._root = transform
            elif args[0] in UNITY_TO_JOINT:
                self._bones[args[0]] = transform
            else:
                self.reject("bone")
                return
            self._dirty = True
        elif address == TIME:
            if len(args) >= 1 and isinstance(args[0], int | float) and np.isfinite(args[0]):
                self._sender_time = float(args[0])
            else:
                self.reject("args")
        elif address not in FRAME_ENDS:
            self.counts["other_messages"] += 1


def encode_vmc(pose: np.ndarray, t: float) -> bytes:
    """One pose (56, 3) as a VMC performer's bundle: OK, T, Root/Pos and every Bone/Pos
    (float32 arguments, as OSC carries them)."""
    root, bones = pose_to_bones(pose)
    bundle = OscBundleBuilder(IMMEDIATELY)

    def message(address: str, *args) -> None:
        m = OscMessageBuilder(address=address)
        for a in args:
            m.add_arg(a)
        bundle.add_content(m.build())

    message("/VMC/Ext/OK", 1)
    message(TIME, float(t))
    message(ROOT, "root", *(float(v) for v in root[0]), *(float(v) for v in root[1]))
    for name, pos, q in bones:
        message(BONE, name, *(float(v) for v in pos), *(float(v) for v in q))
    return bundle.build().dgram
