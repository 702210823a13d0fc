"""Replay a clip's actor as a stream: ReGenNet HDF5, NPZ/NPY, or one of our recordings.

Frames "arrive" at `fps` on the loop's clock (real time, or virtual time that skips the
waits); they pass through the same sequencer as network frames.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from controller.errors import ControllerError
from controller.sources.frame import Packet
from controller.sources.sequencer import ActorFrame, Sequencer
from marrs.data.regennet import check_motion


def load_actor(path: str | Path, keys: list[str] | None = None) -> tuple[np.ndarray, list[tuple[str, int]]]:
    """Actor frames (T, 56, 3) float32 of a clip file (marrs.data.clips), a mocap file or a
    recording, and its parts [(key, frames)]; several HDF5 keys are played one after the
    other. Mocap files (.bvh, AMASS .npz) take options as `PATH?names=mixamo&unit=cm&up=z`
    (marrs.mocap.files.OPTIONS)."""
    # Imported here: the camera's capture process imports controller.sources (for the wire
    # format) in its own environment, which lacks tqdm and others these pull in (the synthetic
    # data's manifest, the recorder): tests/test_capture.py holds it.
    from controller.sinks.recorder import read_recording
    from marrs.data.clips import SUFFIXES, load_motion
    from marrs.mocap.files import is_mocap, load_mocap, parse_options

    path, _, query = str(path).partition("?")
    p = Path(path)
    if not p.exists():
        raise ControllerError(f"{p}: no such clip file")
    suf = p.suffix.lower()
    if is_mocap(p):
        pairs = dict(kv.partition("=")[::2] for kv in query.split("&") if kv)
        clip = load_mocap(p, **parse_options(pairs))
        return check_motion(clip.pose, str(p)), [(p.stem, len(clip.pose))]
    if query:
        raise ControllerError(f"{p}: options ({query!r}) apply to mocap files (.bvh, AMASS .npz) only")
    if suf == ".jsonl" or p.name.endswith(".rec"):
        a = read_recording(p).actor
        if not len(a):
            raise ControllerError(f"{p}: the recording holds no actor frames")
        return check_motion(a, str(p)), [(p.stem, len(a))]
    if suf not in SUFFIXES:
        raise ControllerError(f"{p}: unknown clip format {suf!r}; use .h5, .npz, .npy, .bvh, an AMASS .npz "
                              "or a recording (.jsonl)")
    motions = [load_motion(p, k) for k in keys] if keys else [load_motion(p)]
    return (np.concatenate([m.actor for m in motions]).astype(np.float32),
            [(m.name, len(m.actor)) for m in motions])


class FileSource:
    """Frames of `actor (T, 56, 3)` at `fps`, starting when first polled."""

    def __init__(self, actor: np.ndarray, clock, fps: float = 30.0, loop: bool = False,
                 name: str = "file"):
        actor = check_motion(actor, name)[..., 0:3]
        self.actor, self.clock, self.fps, self.loop, self.name = actor, clock, fps, loop, name
        self.sequencer = Sequencer()
        self.ended = False
        self.estop_requested = False
        self.fault: str | None = None  # a file has no thread to die (controller.stages.Source)
        self._i = 0
        self._t0: float | None = None

    def _due(self) -> float:
        return self._t0 + self._i / self.fps

    def poll(self, timeout: float) -> list[ActorFrame]:
        """The frames due by now; else waits up to `timeout` [s] for the next one."""
        if self._t0 is None:
            self._t0 = self.clock.now()
        out: list[ActorFrame] = []
        while not self.ended:
            if self._i >= len(self.actor) and not self.loop:
                self.ended = True
                break
            due = self._due()
            now = self.clock.now()
            if due > now:
                if out or due > now + timeout:
                    break
                self.clock.sleep_until(due)
            k = self._i % len(self.actor)
            pkt = Packet("frame", self._i, due, self.actor[k])
            out += self.sequencer.accept(pkt, due)  # due time = arrival; a busy loop finds it queued
            self._i += 1
        if not out and not self.ended:
            self.clock.sleep_until(self.clock.now() + timeout)
        return out

    def stats(self) -> dict:
        return {"source": self.name, **dict(self.sequencer.counts)}

    def close(self) -> None:
        pass
