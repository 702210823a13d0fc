"""Normalisation statistics of the unit features, stored beside the data.

One mean and std per feature dimension and unit, pooled over both persons (the UD-VAE
is shared by actor and reactor), computed on the training split.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from marrs.data.features import UNIT_DIMS, clip_features
from marrs.data.regennet import iter_clips
from marrs.errors import DataError

STATS_NAME = "feature_stats.npz"
STD_FLOOR = 1e-2  # channels that never move (eyes in synthetic data) must not blow up


@dataclass(frozen=True)
class FeatureStats:
    mean: dict[str, np.ndarray]  # unit -> (D,)
    std: dict[str, np.ndarray]  # unit -> (D,)
    source: str = ""

    def normalise(self, unit: str, x: np.ndarray) -> np.ndarray:
        return (x - self.mean[unit]) / self.std[unit]

    def denormalise(self, unit: str, x: np.ndarray) -> np.ndarray:
        return x * self.std[unit] + self.mean[unit]

    def save(self, path: str | Path) -> Path:
        path = Path(path)
        arrays = {f"{u}_{k}": v for u in UNIT_DIMS for k, v in
                  (("mean", self.mean[u]), ("std", self.std[u]))}
        tmp = path.with_name(path.name + ".partial.npz")
        np.savez(tmp, meta=np.array(json.dumps({"source": self.source})), **arrays)
        tmp.replace(path)
        return path

    @staticmethod
    def load(path: str | Path) -> FeatureStats:
        path = Path(path)
        if not path.exists():
            raise DataError(f"{path}: no feature statistics; make them with "
                            f"`reactor dataset stats TRAIN.h5`")
        with np.load(path) as z:
            missing = [f"{u}_{k}" for u in UNIT_DIMS for k in ("mean", "std") if f"{u}_{k}" not in z]
            if missing:
                raise DataError(f"{path}: missing arrays {missing}")
            mean = {u: z[f"{u}_mean"].astype(np.float32) for u in UNIT_DIMS}
            std = {u: z[f"{u}_std"].astype(np.float32) for u in UNIT_DIMS}
            meta = json.loads(str(z["meta"])) if "meta" in z else {}
        for u, d in UNIT_DIMS.items():
            if mean[u].shape != (d,) or std[u].shape != (d,):
                raise DataError(f"{path}: {u} statistics have shape {mean[u].shape}; expected ({d},)")
        return FeatureStats(mean, std, meta.get("source", ""))


def compute_stats(train_path: str | Path) -> FeatureStats:
    """Mean and std of both persons' unit features over every frame of the file."""
    sums = {u: np.zeros(d) for u, d in UNIT_DIMS.items()}
    sq = {u: np.zeros(d) for u, d in UNIT_DIMS.items()}
    n = 0
    for clip in iter_clips(train_path):
        fa, fr, _ = clip_features(clip.actor, clip.reactor)
        for u in UNIT_DIMS:
            x = np.concatenate([getattr(fa, u), getattr(fr, u)], 0).astype(np.float64)
            sums[u] += x.sum(0)
            sq[u] += (x * x).sum(0)
        n += 2 * clip.frames
    if n == 0:
        raise DataError(f"{train_path}: no clips to compute statistics from")
    mean = {u: sums[u] / n for u in UNIT_DIMS}
    std = {u: np.sqrt(np.maximum(sq[u] / n - mean[u] ** 2, 0.0)) for u in UNIT_DIMS}
    return FeatureStats({u: mean[u].astype(np.float32) for u in UNIT_DIMS},
                        {u: np.maximum(std[u], STD_FLOOR).astype(np.float32) for u in UNIT_DIMS},
                        source=str(Path(train_path).name))
