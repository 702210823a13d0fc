"""The model stage in the loop's own process: an online MARRS model behind a StreamingReactor.

`load_model()` loads marrs/weights/nano (the shipped weights) or a checkpoint folder.
Until the shipped weights exist it falls back, loudly, to a randomly initialised nano
model, so the pipeline can still be run and timed; its motion means nothing.
`InProcessModel` is the `controller.stages.ModelStage` that computes inside the tick;
model_process.py `ModelProcess` is the one whose worker computes in another process.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import NamedTuple

import numpy as np

from controller.errors import ControllerError
from marrs.skeleton import TRANSL_ROW

SHIPPED = Path(__file__).resolve().parents[1] / "marrs" / "weights" / "nano"


class ModelInfo(NamedTuple):
    path: str  # checkpoint folder, or "random:<size>"
    trained: bool
    r: int  # frames per token
    parameters: int
    lag: int  # actor frames after frame k before reactor frame k is out (r - 1; 0 anticipating)


# torch is imported inside these functions: it loads only in the process that runs the
# model (the worker, by default), never in the loop's.


def given_model(model, trained: bool, threads: int = 1):
    """(model, ModelInfo) for a MARRS model built in this process (a notebook's, a test's);
    `trained` False makes its outputs retargetable, as for the untrained fallback."""
    import torch

    from marrs.model import count_parameters

    torch.set_num_threads(threads)  # as load_model: small per-token ops, 2 shared cores
    return model, ModelInfo("given", trained, model.r, count_parameters(model), lag_frames(model))


def load_model(path: str | Path | None = None, size: str = "nano", seed: int = 0, threads: int = 1):
    """(MARRS model, ModelInfo). `path` None: the shipped weights, else a random `size` model.
    `path` may end in sampling overrides, PATH,KEY=VALUE... (checkpoint.load_spec)."""
    import torch

    from marrs.model import MARRS, checkpoint, count_parameters, model_config

    torch.set_num_threads(threads)  # small per-token ops: more threads only contend
    spec = str(path) if path is not None else str(SHIPPED)
    p = Path(spec.split(",")[0])
    if (p / checkpoint.CONFIG).exists() or p.with_name(p.name + ".old").exists():
        model, _ = checkpoint.load_spec(spec)
        info = ModelInfo(spec, True, model.r, count_parameters(model), lag_frames(model))
    elif path is not None and str(path) != str(SHIPPED):
        raise ControllerError(f"{p}: no checkpoint there (needs {checkpoint.CONFIG} and "
                              f"{checkpoint.WEIGHTS}); omit --model for the shipped weights")
    else:
        print(f"warning: no shipped weights at {p}; using an UNTRAINED, randomly initialised "
              f"{size} model: the pipeline runs and is timed, but the reaction is meaningless",
              file=sys.stderr)
        torch.manual_seed(seed)
        model = MARRS(model_config(size)).eval()
        info = ModelInfo(f"random:{size}", False, model.r, count_parameters(model), lag_frames(model))
    return model, info


def lag_frames(model) -> int:
    """Actor frames that must follow frame k before the model's reactor frame k is out."""
    return max(0, model.r - 1 - model.generator.lead * model.r)


class InProcessModel:
    """Actor frames in, reactor frames out, each tagged with the actor frame index it
    answers (frame k of the reactor answers actor frame k); computed inside `submit`."""

    def __init__(self, model, seed: int = 0, reanchor: bool = True, untrained: bool = False,
                 **sampling):
        from marrs.model.streaming import StreamingReactor

        # An untrained model's reactor wanders off at once, and re-anchoring would then
        # rebuild every cache on every token: off for it.
        self.stream = StreamingReactor(model, seed=seed, reanchor_distance=1.5 if reanchor else None,
                                       **sampling)
        self.r = self.stream.r
        self.lag = self.stream.lag_frames
        self.start = 0  # actor index of this segment's first frame
        # An untrained model's root flies off and its rotations exceed a turn; so that the
        # rest of the pipeline can still be run and timed, its frames are made retargetable:
        # rotations wrapped to the same rotation of norm <= pi, the root held 1 m in front
        # of the actor's first frame. Trained models are passed through untouched.
        self.untrained = untrained
        self._root: np.ndarray | None = None
        self._done: list[tuple[int, object]] = []  # computed, not yet collected

    def reset(self, start: int) -> None:
        self.stream.reset()
        self.start = start
        self._root = None
        self._done = []

    def push(self, first_index: int, poses) -> list[tuple[int, object]]:
        if self.stream.frames_in == 0:
            self.start = first_index
        if self.untrained and self._root is None:
            self._root = np.asarray(poses[0][TRANSL_ROW], np.float32) + np.float32([0, 0, 1.0])
        out = self.stream.push(poses)
        if self.untrained and len(out):
            out = out.copy()
            rot = out[:, :TRANSL_ROW]
            n = np.linalg.norm(rot, axis=-1, keepdims=True)
            wrapped = np.remainder(n + np.pi, 2 * np.pi) - np.pi
            out[:, :TRANSL_ROW] = np.where(n > np.pi, rot * wrapped / np.maximum(n, 1e-9), rot)
            out[:, TRANSL_ROW] = self._root
        # the m frames out are the stream's latest, ending at frames_out
        k0 = self.start + self.stream.frames_out - len(out)
        return [(k0 + j, out[j]) for j in range(len(out))]

    # -- controller.stages.ModelStage -----------------------------------------------------
    in_process = True
    pending = 0  # computed at once: nothing is ever outstanding

    def submit(self, first_index: int, poses) -> None:
        self._done += self.push(first_index, poses)

    def collect(self) -> list[tuple[int, object]]:
        out, self._done = self._done, []
        return out

    def wait(self, timeout: float) -> bool:
        return bool(self._done)

    def stats(self) -> dict:
        return {"process": "loop (in-process)"}

    def close(self) -> dict:
        return self.stats()
