"""A split held in memory, and the fixed-length windows the protocol draws from it.

Windows follow ReGenNet's rule (marrs.data.window): a random consecutive crop of longer
clips, shorter clips padded by repeating the last frame. A draw picks `n` clips (without
replacement when the split has that many, else with) and one crop start each, all from
the caller's generator.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from pathlib import Path
from typing import NamedTuple

import h5py
import numpy as np

from marrs.data.labels import key_style, label_name, parse_label
from marrs.data.regennet import list_keys, validate_clip
from marrs.eval.errors import EvalError


def fingerprint(path: str | Path, probes: int = 16) -> str:
    """A short hash of a data file: its keys and the bytes of `probes` evenly spaced clips,
    so that an evaluator can tell the data it was trained on from regenerated data."""
    keys = list_keys(path)
    h = hashlib.sha256("\n".join(keys).encode())
    with h5py.File(path, "r") as f:
        for i in np.linspace(0, len(keys) - 1, min(probes, len(keys))).astype(int):
            h.update(np.ascontiguousarray(f[keys[i]][()], dtype=np.float32).tobytes())
    return h.hexdigest()[:16]


class Windows(NamedTuple):
    index: np.ndarray  # (n,) clip indices into the ClipSet
    start: np.ndarray  # (n,) first frame of each window
    actor: np.ndarray  # (n, W, 56, 3) float32
    reactor: np.ndarray  # (n, W, 56, 3) float32
    labels: np.ndarray  # (n,) dataset labels


@dataclass(frozen=True)
class ClipSet:
    path: str
    keys: tuple[str, ...]
    labels: np.ndarray  # (N,) int
    offsets: np.ndarray  # (N + 1,) first frame of each clip in `frames`
    frames: np.ndarray  # (sum T, 56, 6) float32, clips back to back

    @staticmethod
    def load(path: str | Path, limit: int | None = None, keys: list[str] | None = None) -> ClipSet:
        """Every clip of a ReGenNet-layout file (or the first `limit`, or `keys`)."""
        path = Path(path)
        keys = list(keys) if keys is not None else list_keys(path)
        if limit is not None:
            keys = keys[:limit]
        if not keys:
            raise EvalError(f"{path}: no clips to evaluate on")
        arrays = []
        with h5py.File(path, "r") as f:
            for k in keys:
                arrays.append(validate_clip(np.asarray(f[k][()]), str(path), k).astype(np.float32))
        offsets = np.concatenate([[0], np.cumsum([len(a) for a in arrays])])
        return ClipSet(str(path), tuple(keys), np.array([parse_label(k) for k in keys]), offsets,
                       np.concatenate(arrays))

    def __len__(self) -> int:
        return len(self.keys)

    @property
    def lengths(self) -> np.ndarray:
        return np.diff(self.offsets)

    @property
    def style(self) -> str:
        return key_style(self.keys[0])

    def class_labels(self) -> list[int]:
        return sorted(set(self.labels.tolist()))

    def class_name(self, label: int) -> str:
        return label_name(label, self.style)

    def clip(self, i: int) -> np.ndarray:
        return self.frames[self.offsets[i]:self.offsets[i + 1]]

    def windows(self, index: np.ndarray, start: np.ndarray, window: int) -> Windows:
        index, start = np.asarray(index), np.asarray(start)
        last = self.offsets[index + 1] - 1  # (n,)
        rows = np.minimum(self.offsets[index, None] + start[:, None] + np.arange(window), last[:, None])
        x = self.frames[rows]  # (n, W, 56, 6)
        return Windows(index, start, x[..., 0:3], x[..., 3:6], self.labels[index])

    def draw(self, n: int, window: int, rng: np.random.Generator, subset: np.ndarray | None = None
             ) -> Windows:
        """`n` random windows (from `subset` of the clip indices if given)."""
        pool = np.arange(len(self)) if subset is None else np.asarray(subset)
        index = rng.choice(pool, size=n, replace=n > len(pool))
        room = np.maximum(self.lengths[index] - window, 0)
        start = (rng.random(n) * (room + 1)).astype(np.int64)
        return self.windows(index, start, window)
