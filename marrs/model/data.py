"""Torch Datasets of fixed-length windows, as normalised unit features of both persons:
`WindowDataset` (one window per clip of a ReGenNet HDF5 file), `StreamWindows` (many
windows per long recording, e.g. the synthetic sessions, in proportion to its length) and
`Mixture` (several of them as one index space).

Items are addressed by (index, epoch): the crop start is drawn from a generator seeded by
(seed, epoch, index), so an epoch's data is the same however it is split over processes
or resumed. Evaluation windows (`random_crop=False`) start at frame 0 (of a clip; of its
stretch, for a recording). Translation is made relative to the actor's root at the
window's first frame.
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
from marrs.skeleton import N_ROWS

NO_LABEL = -1  # the label of a window of a recording with no class (a session)


def window_item(clip: np.ndarray, stats: FeatureStats, label: int) -> dict[str, np.ndarray]:
    """One training item of a (window, 56, 6) clip: both persons' normalised unit features."""
    fa, fr, _ = clip_features(clip[..., 0:3], clip[..., 3:6])
    out = {f"{p}_{u}": stats.normalise(u, getattr(f, u)).astype(np.float32)
           for p, f in (("actor", fa), ("reactor", fr)) for u in ("body", "hands")}
    out["label"] = np.int64(label)
    return out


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
        return window_item(clip, self.stats, parse_label(key, str(self.path)))


def share_out(count: int, weights: list[int]) -> list[int]:
    """`count` items shared in proportion to `weights` (largest remainder, ties to the first)."""
    w = np.asarray(weights, dtype=np.float64)
    exact = count * w / w.sum()
    n = np.floor(exact).astype(int)
    for i in np.argsort(-(exact - n), kind="stable")[: count - int(n.sum())]:
        n[i] += 1
    return [int(v) for v in n]


class StreamWindows(torch.utils.data.Dataset):
    """Windows of long recordings (the ReGenNet layout, [T, 56, 6] per key, labels not
    needed: e.g. the synthetic sessions) from one or more files: `count` windows per epoch
    (default: as many as fit end to end, sum of T // window), shared among the recordings in
    proportion to their length. Window j of a recording with n windows starts uniformly in
    the j-th of n equal stretches of its start positions, so an epoch covers every
    recording end to end; `random_crop=False` takes each stretch's first start."""

    def __init__(self, paths: list[str | Path] | str | Path, stats: FeatureStats, window: int,
                 seed: int = 0, count: int | None = None, random_crop: bool = True):
        paths = [paths] if isinstance(paths, (str, Path)) else list(paths)
        if not paths:
            raise DataError("no recording files given")
        self.paths = [Path(p) for p in paths]
        self.stats, self.window, self.seed, self.random_crop = stats, window, seed, random_crop
        self.recordings: list[tuple[int, str, int]] = []  # (file, key, frames)
        for fi, path in enumerate(self.paths):
            if not path.exists():
                raise DataError(f"{path}: no such file")
            try:
                with h5py.File(path, "r") as f:
                    for key in sorted(f.keys()):
                        d = f[key]
                        if not isinstance(d, h5py.Dataset):
                            continue
                        if d.ndim != 3 or d.shape[1:] != (N_ROWS, 6) or d.shape[0] < 1:
                            raise DataError(f"{path}: recording {key!r} has shape {tuple(d.shape)}; "
                                            f"expected [T, {N_ROWS}, 6] with T >= 1")
                        self.recordings.append((fi, key, int(d.shape[0])))
            except OSError as e:
                raise DataError(f"{path}: not a readable HDF5 file (truncated or corrupt?): {e}") from None
            if not any(r[0] == fi for r in self.recordings):
                raise DataError(f"{path}: no recordings")
        self.starts = [max(1, n - window + 1) for _, _, n in self.recordings]
        natural = sum(max(1, n // window) for _, _, n in self.recordings)
        count = natural if count is None else int(count)
        if count < 1:
            raise DataError(f"{count} windows per epoch of {len(self.recordings)} recordings: need >= 1")
        self.per = share_out(count, [n for _, _, n in self.recordings])
        self.owner = np.repeat(np.arange(len(self.per)), self.per)
        self.rank = np.concatenate([np.arange(n) for n in self.per])
        self._files: dict[int, h5py.File] = {}

    @property
    def frames(self) -> int:
        return sum(n for _, _, n in self.recordings)

    def __len__(self) -> int:
        return len(self.owner)

    def __getstate__(self) -> dict:  # DataLoader workers open their own handles
        return {**self.__dict__, "_files": {}}

    def span(self, idx: int) -> tuple[int, int]:
        """Window idx's recording and its start positions [lo, hi)."""
        k, j = int(self.owner[idx]), int(self.rank[idx])
        s, n = self.starts[k], self.per[k]
        lo, hi = j * s // n, (j + 1) * s // n
        return k, lo, max(hi, lo + 1)

    def __getitem__(self, item: int | tuple[int, int]) -> dict[str, np.ndarray]:
        idx, epoch = item if isinstance(item, tuple) else (item, 0)
        k, lo, hi = self.span(int(idx))
        fi, key, _ = self.recordings[k]
        start = int(np.random.default_rng([self.seed, epoch, 1, idx]).integers(lo, hi)) \
            if self.random_crop else lo
        if fi not in self._files:
            self._files[fi] = h5py.File(self.paths[fi], "r")
        try:
            part = np.asarray(self._files[fi][key][start:start + self.window])
        except (OSError, KeyError) as e:
            raise DataError(f"{self.paths[fi]}: recording {key!r} cannot be read (truncated file?): {e}") from None
        part = validate_clip(part, f"{self.paths[fi]} frames {start}..{start + len(part)}", key)
        return window_item(crop_or_pad(part, self.window, start=0), self.stats, NO_LABEL)


class Mixture(torch.utils.data.Dataset):
    """Datasets addressed by (index, epoch) as one: indices run through the parts in order."""

    def __init__(self, parts: list[torch.utils.data.Dataset]):
        if not parts:
            raise DataError("a mixture of no datasets")
        self.parts = list(parts)
        self.offsets = np.cumsum([0] + [len(p) for p in self.parts])

    def __len__(self) -> int:
        return int(self.offsets[-1])

    def __getitem__(self, item: int | tuple[int, int]) -> dict[str, np.ndarray]:
        idx, epoch = item if isinstance(item, tuple) else (item, 0)
        if not 0 <= idx < len(self):
            raise IndexError(f"window {idx} of a mixture of {len(self)}")
        p = int(np.searchsorted(self.offsets, idx, side="right")) - 1
        return self.parts[p][(int(idx - self.offsets[p]), epoch)]


def session_count(share: float | None, clips: int) -> int | None:
    """Windows per epoch the recordings get so that they make `share` of an epoch beside
    `clips` clip windows; None (no share given) keeps their natural count."""
    if share is None:
        return None
    if not 0.0 < share < 1.0:
        raise DataError(f"session share {share}: expected a fraction strictly between 0 and 1")
    return max(1, round(share / (1.0 - share) * clips))


def training_windows(clips: str | Path, sessions: list[str | Path], stats: FeatureStats, window: int,
                     seed: int = 0, share: float | None = None) -> torch.utils.data.Dataset:
    """The training set: one window per clip of `clips`, plus windows of the `sessions`
    files (`share` of the epoch, or their natural count)."""
    clip_set = WindowDataset(clips, stats, window, seed=seed)
    if not sessions:
        return clip_set
    return Mixture([clip_set, StreamWindows(sessions, stats, window, seed=seed,
                                            count=session_count(share, len(clip_set)))])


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
