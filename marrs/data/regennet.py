"""Read and write interaction clips in the ReGenNet HDF5 layout.

Each key of the file is one clip: float32 `[T, 56, 6]`; rows 0..54 are SMPL-X axis-angle
rotations, row 55 the root translation [m]; channels 0:3 are the actor, 3:6 the reactor.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np

from marrs.data.labels import parse_label
from marrs.errors import DataError
from marrs.skeleton import N_ROWS


@dataclass(frozen=True)
class Clip:
    key: str
    actor: np.ndarray  # (T, 56, 3) float32
    reactor: np.ndarray  # (T, 56, 3) float32

    @property
    def label(self) -> int:
        return parse_label(self.key)

    @property
    def frames(self) -> int:
        return self.actor.shape[0]

    def stacked(self) -> np.ndarray:
        """The clip in file layout, (T, 56, 6) float32."""
        return np.concatenate([self.actor, self.reactor], axis=-1).astype(np.float32)


def validate_clip(array: np.ndarray, where: str, key: str) -> np.ndarray:
    """Check one clip array's shape and values; the error names file, key and expectation."""
    if array.ndim != 3 or array.shape[1:] != (N_ROWS, 6):
        raise DataError(f"{where}: clip {key!r} has shape {tuple(array.shape)}; "
                        f"expected [T, {N_ROWS}, 6] (55 axis-angle rows + translation, actor 0:3, reactor 3:6)")
    if array.shape[0] < 1:
        raise DataError(f"{where}: clip {key!r} has no frames")
    if not np.issubdtype(array.dtype, np.floating):
        raise DataError(f"{where}: clip {key!r} has dtype {array.dtype}; expected float32")
    bad = ~np.isfinite(array)
    if bad.any():
        t, row, ch = np.argwhere(bad)[0]
        raise DataError(f"{where}: clip {key!r} has a non-finite value at frame {t}, row {row}, "
                        f"channel {ch} ({int(bad.sum())} in all); every value must be finite")
    return array


def _open(path: Path) -> h5py.File:
    if not path.exists():
        raise DataError(f"{path}: no such file")
    try:
        return h5py.File(path, "r")
    except OSError as e:
        raise DataError(f"{path}: not a readable HDF5 file (truncated or corrupt?): {e}") from None


def list_keys(path: str | Path) -> list[str]:
    path = Path(path)
    with _open(path) as f:
        return sorted(k for k in f.keys() if isinstance(f[k], h5py.Dataset))


def read_clip(path: str | Path, key: str) -> Clip:
    path = Path(path)
    with _open(path) as f:
        if key not in f:
            some = ", ".join(sorted(f.keys())[:5])
            raise DataError(f"{path}: no clip {key!r}; the file has {len(f)} keys, e.g. {some}")
        return _clip(f, path, key)


def _clip(f: h5py.File, path: Path, key: str) -> Clip:
    try:
        a = f[key][()]
    except (OSError, KeyError) as e:
        raise DataError(f"{path}: clip {key!r} cannot be read (truncated file?): {e}") from None
    a = validate_clip(np.asarray(a), str(path), key).astype(np.float32, copy=False)
    return Clip(key, a[..., 0:3], a[..., 3:6])


def iter_clips(path: str | Path, keys: list[str] | None = None) -> Iterator[Clip]:
    """Clips of a file in key order (or the given keys)."""
    path = Path(path)
    with _open(path) as f:
        for key in keys if keys is not None else sorted(f.keys()):
            if key not in f:
                raise DataError(f"{path}: no clip {key!r}")
            yield _clip(f, path, key)


def read_clips(path: str | Path) -> list[Clip]:
    return list(iter_clips(path))


def write_clips(path: str | Path, clips: Mapping[str, np.ndarray] | list[Clip],
                attrs: Mapping[str, str] | None = None,
                key_attrs: Mapping[str, Mapping[str, str]] | None = None) -> Path:
    """Write clips in the ReGenNet layout; atomically (a temp file renamed into place).
    `attrs` go on the file, `key_attrs[key]` on that clip's dataset."""
    path = Path(path)
    items = ((c.key, c.stacked()) for c in clips) if isinstance(clips, list) else clips.items()
    tmp = path.with_name(path.name + ".partial")
    path.parent.mkdir(parents=True, exist_ok=True)
    with h5py.File(tmp, "w") as f:
        for key, arr in items:
            arr = validate_clip(np.asarray(arr), str(path), key)
            d = f.create_dataset(key, data=arr.astype(np.float32))
            for k, v in (key_attrs or {}).get(key, {}).items():
                d.attrs[k] = v
        for k, v in (attrs or {}).items():
            f.attrs[k] = v
    tmp.replace(path)
    return path
