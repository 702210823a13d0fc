"""The session recorder: one JSON object per line, appended as the session runs.

Kinds: "header" (robot, joint names, fps, source, model), "actor" (a frame in, with its
arrival time), "reactor" (a generated frame), "command" (the safe joint command sent, root
pose, latency, per-stage timings, the watchdog's state and the safety filter's counters
so far), "event" (watchdog, e-stop, errors, source problems)
and "end" (final counters). Arrays are base64 float32. Every record is one write() to the
file (unbuffered), so a killed process loses nothing written; os.fsync runs at least once
a second, so a power cut loses at most the last second. A torn last line is skipped when
reading. A write that fails (disk full, file gone) never raises into the loop: `fault`
says why (the loop then stops the session safely) and later records are counted as lost.
"""

from __future__ import annotations

import base64
import json
import os
import threading
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from controller.errors import ControllerError

FORMAT = "reactor-recording"
VERSION = 1


def _b64(a: np.ndarray) -> str:
    return base64.b64encode(np.ascontiguousarray(a, "<f4").tobytes()).decode()


def _unb64(s: str, shape) -> np.ndarray:
    return np.frombuffer(base64.b64decode(s), "<f4").reshape(shape)


class Recorder:
    def __init__(self, path: str | Path, header: dict[str, Any], fsync_every: float = 1.0):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._fd = os.open(self.path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._dirty = False
        self.fault: str | None = None
        self.lost = 0  # records not written after a fault
        self.name = f"recorder {self.path}"
        self.write({"kind": "header", "format": FORMAT, "version": VERSION, **header})
        self._sync = threading.Thread(target=self._fsync_loop, args=(fsync_every,),
                                      name="recorder-fsync", daemon=True)
        self._sync.start()

    def write(self, record: dict[str, Any]) -> None:
        try:
            line = (json.dumps(record, separators=(",", ":"), default=_default) + "\n").encode()
        except (TypeError, ValueError) as e:
            self._failed(f"a {record.get('kind')!r} record cannot be written as JSON ({e})")
            return
        with self._lock:
            if self._fd < 0:
                return
            if self.fault:
                self.lost += 1
                return
            try:
                n = os.write(self._fd, line)
                if n != len(line):
                    raise OSError(f"short write: {n} of {len(line)} bytes")
            except OSError as e:
                self.fault = f"cannot write {self.path} ({e})"
                self.lost += 1
                return
            self._dirty = True

    def _failed(self, why: str) -> None:
        with self._lock:
            self.fault = self.fault or why
            self.lost += 1

    def actor(self, t: float, frame) -> None:
        self.write({"kind": "actor", "t": round(t, 6), "i": frame.index, "seq": frame.seq,
                    "filled": frame.filled, "pose": _b64(frame.pose)})

    def reactor(self, t: float, index: int, pose: np.ndarray) -> None:
        self.write({"kind": "reactor", "t": round(t, 6), "i": index, "pose": _b64(pose)})

    def command(self, t: float, index: int | None, q: np.ndarray, root: np.ndarray,
                latency: float | None, stages: dict[str, float], state: str,
                clamps: dict[str, int] | None = None) -> None:
        rec = {"kind": "command", "t": round(t, 6), "i": index, "q": _b64(q),
               "root": np.round(root, 6).tolist(), "latency": latency, "stages": stages, "state": state}
        if clamps is not None:
            rec["clamps"] = clamps
        self.write(rec)

    def event(self, t: float, what: str, **info) -> None:
        """An event line; an event's own `kind` (a stop's: estop, fault, fall) is written
        as `stop_kind`, so it does not take the place of the line's kind."""
        if "kind" in info:
            info["stop_kind"] = info.pop("kind")
        self.write({"kind": "event", "t": round(t, 6), "what": what, **info})

    def _fsync_loop(self, every: float) -> None:
        try:
            while not self._stop.wait(every):
                self._flush()
        except BaseException as e:  # noqa: BLE001 - never silently
            self.fault = self.fault or f"recorder thread died: {type(e).__name__}: {e}"

    def _flush(self) -> None:
        with self._lock:
            if self._fd >= 0 and self._dirty:
                try:
                    os.fsync(self._fd)
                except OSError as e:
                    self.fault = self.fault or f"cannot sync {self.path} ({e})"
                self._dirty = False

    def close(self, summary: dict[str, Any] | None = None) -> None:
        if self._fd < 0:
            return
        self.write({"kind": "end", **(summary or {}), **({"lost_records": self.lost} if self.lost else {})})
        self._stop.set()
        self._sync.join(timeout=2.0)
        self._flush()
        with self._lock:
            os.close(self._fd)
            self._fd = -1


def _default(x):
    if isinstance(x, np.generic):
        return x.item()
    if isinstance(x, np.ndarray):
        return x.tolist()
    raise TypeError(f"cannot record {type(x).__name__}")


class Recording(NamedTuple):
    header: dict
    actor: np.ndarray  # (T, 56, 3)
    actor_t: np.ndarray  # (T,) [s] arrival
    reactor: np.ndarray  # (R, 56, 3)
    q: np.ndarray  # (N, n) commands [rad]
    q_t: np.ndarray  # (N,) [s]
    root: np.ndarray  # (N, 7) root position [m] and quaternion (w, x, y, z)
    latency: list  # (N,) [s] or None
    events: list[dict]
    end: dict | None  # None: the session did not end cleanly
    torn: bool  # the last line was cut short (a crash mid-write)
    reactor_index: np.ndarray  # (R,) the actor frame each reactor frame answers
    q_index: np.ndarray  # (N,) the reactor frame each command carries (-1: the watchdog's)
    stages: list  # (N,) per-command stage times [ms]
    state: list  # (N,) the watchdog's state at each command
    clamps: list  # (N,) the safety filter's counters so far ({} in older recordings)


def read_recording(path: str | Path) -> Recording:
    path = Path(path)
    try:
        lines = path.read_bytes().split(b"\n")
    except OSError as e:
        raise ControllerError(f"{path}: cannot read the recording ({e})") from None
    header, end, torn = None, None, False
    actor, actor_t, reactor, q, q_t, root, lat, events = [], [], [], [], [], [], [], []
    reactor_i, q_i, stages, state, clamps = [], [], [], [], []
    for n, raw in enumerate(lines):
        if not raw.strip():
            continue
        try:
            r = json.loads(raw)
        except json.JSONDecodeError:
            if n >= len(lines) - 2:  # the torn tail of a killed session
                torn = True
                break
            raise ControllerError(f"{path}:{n + 1}: not a recording line") from None
        kind = r.get("kind")
        if kind == "header":
            header = r
        elif kind == "actor":
            actor.append(_unb64(r["pose"], (56, 3)))
            actor_t.append(r["t"])
        elif kind == "reactor":
            reactor.append(_unb64(r["pose"], (56, 3)))
            reactor_i.append(r.get("i", -1))
        elif kind == "command":
            q.append(_unb64(r["q"], (-1,)))
            q_t.append(r["t"])
            root.append(r["root"])
            lat.append(r.get("latency"))
            q_i.append(-1 if r.get("i") is None else r["i"])
            stages.append(r.get("stages", {}))
            state.append(r.get("state", ""))
            clamps.append(r.get("clamps", {}))
        elif kind == "event":
            events.append(r)
        elif kind == "end":
            end = r
    if header is None or header.get("format") != FORMAT:
        raise ControllerError(f"{path}: not a {FORMAT} file (no header line)")
    n = len(header.get("joint_names", [])) or (len(q[0]) if q else 0)
    return Recording(header, np.array(actor, np.float32).reshape(-1, 56, 3), np.array(actor_t),
                     np.array(reactor, np.float32).reshape(-1, 56, 3),
                     np.array(q, np.float32).reshape(len(q), n), np.array(q_t),
                     np.array(root, float).reshape(-1, 7), lat, events, end, torn,
                     np.array(reactor_i, int), np.array(q_i, int), stages, state, clamps)
