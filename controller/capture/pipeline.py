"""Frames -> landmarks -> SMPL-X -> the 30 fps grid -> packets, with the figures of each
stage (landmarks, fit, capture-to-packet latency) and a status on every change (a person
found, lost)."""

from __future__ import annotations

import socket
import sys
import time
from collections.abc import Callable, Iterable
from pathlib import Path

import numpy as np

from controller.sources import frame as wire
from marrs.mocap.clip import StreamResampler
from marrs.mocap.fit import FitConfig, LandmarkFit


def _pct(x: list[float], q: float) -> float | None:
    return round(float(np.percentile(x, q)), 3) if x else None


class Capture:
    """One capture session; `step(t, rgb)` per frame returns the packets it released."""

    def __init__(self, landmarker, fit: LandmarkFit | None = None, fps: float = 30.0,
                 status: Callable[[str], None] | None = None):
        self.landmarker = landmarker
        self.fit = fit or LandmarkFit(FitConfig())
        self.resampler = StreamResampler(fps)
        self.status = status or (lambda msg: print(f"capture: {msg}", file=sys.stderr, flush=True))
        self.person: bool | None = None
        self.frames = self.with_person = 0
        self.landmark_ms: list[float] = []
        self.fit_ms: list[float] = []
        self.latency_ms: list[float] = []
        self.poses: list[tuple[int, float, np.ndarray]] = []  # the 30 fps frames sent

    def step(self, t: float, rgb: np.ndarray) -> list[bytes]:
        self.frames += 1
        a = time.perf_counter()
        lm = self.landmarker(rgb)
        b = time.perf_counter()
        pose = self.fit.fit(t, lm.body, lm.visibility, lm.hands, lm.aspect)
        c = time.perf_counter()
        self.landmark_ms.append((b - a) * 1e3)
        if lm.body is not None:
            self.fit_ms.append((c - b) * 1e3)
        found = pose is not None
        if found != self.person:
            self.status(f"person found (height {self.fit.height:.2f} m so far)" if found else
                        "no person in view: no frames are sent (the controller holds)")
            self.person = found
        if not found:
            return []
        self.with_person += 1
        out = self.resampler.push(t, pose)
        self.poses += out
        return [wire.encode(k & 0xFFFFFFFF, t_k, p.astype(np.float32)) for k, t_k, p in out]

    def sent(self, t_capture: float) -> None:
        """The packets of the frame captured at `t_capture` are out: its latency."""
        self.latency_ms.append((time.perf_counter() - t_capture) * 1e3)

    def report(self) -> dict:
        return {"frames": self.frames, "frames_with_person": self.with_person,
                "packets": len(self.poses), "height_m": round(self.fit.height, 3),
                "landmarks_ms_p50": _pct(self.landmark_ms, 50), "landmarks_ms_p99": _pct(self.landmark_ms, 99),
                "fit_ms_p50": _pct(self.fit_ms, 50), "fit_ms_p99": _pct(self.fit_ms, 99),
                "capture_to_packet_ms_p50": _pct(self.latency_ms, 50),
                "capture_to_packet_ms_p99": _pct(self.latency_ms, 99)}


def run_capture(capture: Capture, frames: Iterable[tuple[float, np.ndarray]],
                to: tuple[str, int] | None = None, seconds: float | None = None,
                end: bool = False, out: str | Path | None = None) -> dict:
    """Drive `capture` over `frames`, sending to `to`; the end-of-stream packet when the
    frames run out (with `end`); the sent frames to `out` (.npz, `actor` [T, 56, 3])."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM) if to else None
    t_start = time.perf_counter()
    try:
        for t, rgb in frames:
            packets = capture.step(t, rgb)
            for p in packets:
                if sock is not None:
                    sock.sendto(p, to)
            if packets:
                capture.sent(t)
            if seconds is not None and time.perf_counter() - t_start >= seconds:
                break
        if end and sock is not None:
            sock.sendto(wire.encode_command(wire.KIND_END, len(capture.poses), time.perf_counter()), to)
    finally:
        if sock is not None:
            sock.close()
        if out is not None and capture.poses:
            np.savez(out, actor=np.array([p for _, _, p in capture.poses], dtype=np.float32),
                     times=np.array([t for _, t, _ in capture.poses]))
    return capture.report()
