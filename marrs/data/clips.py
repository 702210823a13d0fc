"""One loader for the motion files every command reads, and one way to find a clip's subjects.

    motion = load_motion("xsub.test.h5", key=None, index=0)   # -> Motion(name, actor, reactor)
    actor_sk, reactor_sk = ClipSkeletons("xsub.test.h5")(motion.name)

Files: `.h5`/`.hdf5` in the ReGenNet layout (a clip by key, or the `index`-th key), `.npy`
or `.npz` arrays `[T, 56, 6]` (actor 0:3, reactor 3:6) or `[T, 56, 3]` (one person: it is
`actor`, `reactor` is None). Every array is checked by `regennet.check_motion`, as a
file's clips are (shape, dtype, finite values, rotations and root in range); the error
names the file.

Subject skeletons: a file may carry its clips' skeletons in an HDF5 attribute `skeletons`
(JSON `{key: {"actor": offsets, "reactor": offsets}}`, as the bundled demo clip does), or
sit beside a synthetic dataset's manifest.json that names each clip's subjects; otherwise
the default skeleton (None) is used.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import NamedTuple

import h5py
import numpy as np

from marrs.data.regennet import check_motion, list_keys, read_clip
from marrs.errors import DataError
from marrs.skeleton import Skeleton
from marrs.synth.dataset import load_manifest, subject_skeletons

SUFFIXES = (".h5", ".hdf5", ".npy", ".npz")


class Motion(NamedTuple):
    name: str  # the clip's key, or the file's stem
    actor: np.ndarray  # (T, 56, 3) float32; the one person of a single-person file
    reactor: np.ndarray | None  # (T, 56, 3) float32; None in a single-person file


def load_motion(path: str | Path, key: str | None = None, index: int = 0) -> Motion:
    """The clip `key` (or the `index`-th) of an HDF5 file, or the array of a .npy/.npz file."""
    p = Path(path)
    suffix = p.suffix.lower()
    if suffix not in SUFFIXES:
        raise DataError(f"{p}: unknown clip format {p.suffix!r}; use {', '.join(SUFFIXES)}")
    if not p.exists():
        raise DataError(f"{p}: no such file")
    if suffix in (".h5", ".hdf5"):
        if key is None:
            keys = list_keys(p)
            if not 0 <= index < len(keys):
                raise DataError(f"{p}: clip index {index} out of range; the file has {len(keys)} clips")
            key = keys[index]
        clip = read_clip(p, key)
        return Motion(key, clip.actor, clip.reactor)
    try:
        data = np.load(p)
        if suffix == ".npz":
            names = data.files
            if not names:
                raise DataError(f"{p}: the archive holds no array")
            a = data["actor" if "actor" in names else names[0]]
        else:
            a = data
    except (OSError, ValueError) as e:
        raise DataError(f"{p}: not a readable NumPy file (truncated or corrupt?): {e}") from None
    a = check_motion(a, str(p))  # shape, values, ranges: the check every command shares
    if a.shape[2] == 3:
        return Motion(p.stem, a, None)
    return Motion(p.stem, a[..., 0:3], a[..., 3:6])


class ClipSkeletons:
    """(actor, reactor) Skeletons of a file's clips by key; (None, None) where the file does
    not know its subjects. The file's attribute and manifest are read once."""

    def __init__(self, path: str | Path):
        p = Path(path)
        self._embedded: dict = {}
        self._manifest: dict | None = None
        if p.suffix.lower() not in (".h5", ".hdf5") or not p.exists():
            return
        with h5py.File(p, "r") as f:
            doc = f.attrs.get("skeletons")
        if doc is not None:
            self._embedded = json.loads(doc)
        self._manifest = load_manifest(p.parent)

    def __call__(self, key: str) -> tuple[Skeleton | None, Skeleton | None]:
        sk = self._embedded.get(key)
        if sk:
            return tuple(Skeleton(offsets=np.asarray(sk[who])) if who in sk else None
                         for who in ("actor", "reactor"))
        if self._manifest and key in self._manifest.get("clips", {}):
            return subject_skeletons(self._manifest, key)
        return None, None

    @property
    def source(self) -> str:
        """Where the skeletons come from, as results files record it (marrs/eval/protocol.py);
        "default skeleton" where the file knows none (its callers use the default body)."""
        if self._embedded:
            return "skeletons attribute of the file"
        return "subjects of manifest.json" if self._manifest else "default skeleton"

    def action(self, key: str) -> str | None:
        """The clip's class name where the manifest says it."""
        meta = (self._manifest or {}).get("clips", {}).get(key)
        return meta.get("action") if meta else None
