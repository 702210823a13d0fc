"""A torch Dataset of fixed-length windows of a ReGenNet HDF5 file, as normalised unit
features of both persons.

Items are addressed by (clip index, epoch): the crop start is drawn from a generator
seeded by (seed, epoch, index), so an epoch's data is the same however it is split over
processes or resumed. Evaluation windows (`random_crop=False`) start at frame 0.
Translation is made relative to the actor's root at the window's first frame.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import h5py
import numpy as np
import torch

from marrs.data.features import clip_features
from marrs.data.labels import parse_label
from marrs.data.regennet import list_keys, validate_clip
from marrs.data.stats import FeatureStats
from marrs.data.window import crop_or_pad
from marrs.errors import DataError


class WindowDataset(torch.utils.data.Dataset):
    def __init__(self, path: str | Path, stats: FeatureStats, window: int, seed: int = 0,
                 random_crop: bool = True, keys: list[str] | None = None):
        self.path = Path(path)
        self.keys = keys if keys is not None else list_keys(self.path)
        if not self.keys:
            raise DataError(f"{self.path}: no clips")
        self.stats, self.window, self.seed, self.random_crop = stats, window, seed, random_crop
        self._file: h5py.File | None = None

    def __len__(self) -> int:
        return len(self.keys)

    def __getstate__(self) -> dict:  # DataLoader workers open their own handle
        return {**self.__dict__, "_file": None}

    def __getitem__(self, item: int | tuple[int, int]) -> dict[str, np.ndarray]:
        idx, epoch = item if isinstance(item, tuple) else (item, 0)
        if self._file is None:
            self._file = h5py.File(self.path, "r")
        key = self.keys[idx]
        clip = validate_clip(np.asarray(self._file[key][()]), str(self.path), key)
        if self.random_crop:
            rng = np.random.default_rng([self.seed, epoch, idx])
            clip = crop_or_pad(clip, self.window, rng=rng)
        else:
            clip = crop_or_pad(clip, self.window, start=0)
        fa, fr, _ = clip_features(clip[..., 0:3], clip[..., 3:6])
        out = {f"{p}_{u}": self.stats.normalise(u, getattr(f, u)).astype(np.float32)
               for p, f in (("actor", fa), ("reactor", fr)) for u in ("body", "hands")}
        out["label"] = np.int64(parse_label(key, str(self.path)))
        return out


class StepBatches(torch.utils.data.Sampler):
    """Batches of (index, epoch) for steps start..stop-1: step s draws batch s % K of epoch
    s // K, from this rank's share of the epoch's permutation (drop-last). The batch of a
    step depends on (seed, step, rank, world) only, which makes resuming exact."""

    def __init__(self, n: int, batch: int, seed: int, start: int, stop: int, rank: int = 0,
                 world: int = 1):
        self.n, self.batch, self.seed, self.start, self.stop = n, batch, seed, start, stop
        self.rank, self.world = rank, world
        self.per_epoch = (n // world) // batch
        if self.per_epoch < 1:
            raise DataError(f"{n} clips over {world} process(es) make no batch of {batch}; "
                            f"use a smaller batch")

    def __len__(self) -> int:
        return max(0, self.stop - self.start)

    def __iter__(self) -> Iterator[list[tuple[int, int]]]:
        perm, perm_epoch = None, -1
        for s in range(self.start, self.stop):
            epoch, j = divmod(s, self.per_epoch)
            if epoch != perm_epoch:
                full = np.random.default_rng([self.seed, epoch]).permutation(self.n)
                perm, perm_epoch = full[self.rank:: self.world], epoch
            yield [(int(i), epoch) for i in perm[j * self.batch:(j + 1) * self.batch]]


def to_person_batch(batch: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    """Actor and reactor stacked on the batch axis (the VAE is shared): unit -> (2B, T, D)."""
    return {u: torch.cat([batch[f"actor_{u}"], batch[f"reactor_{u}"]], 0) for u in ("body", "hands")}
