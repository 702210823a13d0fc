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
from marrs.skeleton import MAX_ROOT_DISTANCE, MAX_ROTATION, N_ROWS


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


def check_motion(motion, where: str, min_frames: int = 1) -> np.ndarray:
    """The one check every command applies to motion it reads: one person's [T, 56, 3] or a
    clip's [T, 56, 6] (actor 0:3, reactor 3:6), at least `min_frames` frames, floating
    point, every value finite, every rotation within a full turn and every root within
    MAX_ROOT_DISTANCE of the origin. -> float32; DataError naming `where`, the frame and row."""
    a = np.asarray(motion)
    if a.ndim != 3 or a.shape[1] != N_ROWS or a.shape[2] not in (3, 6):
        raise DataError(f"{where}: motion of shape {tuple(a.shape)}; expected [T, {N_ROWS}, 3] (one person: "
                        f"55 axis-angle rows + root translation) or [T, {N_ROWS}, 6] (actor 0:3, reactor 3:6)")
    if not (np.issubdtype(a.dtype, np.floating) or np.issubdtype(a.dtype, np.integer)):
        raise DataError(f"{where}: motion of dtype {a.dtype}; expected float32")
    if a.shape[0] < min_frames:
        raise DataError(f"{where}: {a.shape[0]} frame(s); at least {min_frames} needed")
    a = a.astype(np.float32, copy=False)
    bad = ~np.isfinite(a)
    if bad.any():
        t, row, ch = np.argwhere(bad)[0]
        raise DataError(f"{where}: a non-finite value at frame {t}, row {row}, channel {ch} "
                        f"({int(bad.sum())} in all); every value must be finite")
    for p in range(a.shape[2] // 3):
        person = a[..., 3 * p : 3 * p + 3].astype(np.float64)
        who = ("actor", "reactor")[p] if a.shape[2] == 6 else "person"
        rot = np.linalg.norm(person[:, : N_ROWS - 1], axis=-1)
        if rot.max() > MAX_ROTATION:
            t, row = np.unravel_index(int(rot.argmax()), rot.shape)
            raise DataError(f"{where}: {who} frame {t}, row {row} rotates {rot.max():.3g} rad; an axis-angle "
                            f"rotation is at most 2 pi")
        root = np.linalg.norm(person[:, N_ROWS - 1], axis=-1)
        if root.max() > MAX_ROOT_DISTANCE:
            t = int(root.argmax())
            raise DataError(f"{where}: {who} root at frame {t} is {root.max():.3g} m from the origin; at most "
                            f"{MAX_ROOT_DISTANCE:g} m")
    return a


def validate_clip(array: np.ndarray, where: str, key: str) -> np.ndarray:
    """Check one clip array's shape and values; the error names file, key and expectation."""
    if array.ndim != 3 or array.shape[1:] != (N_ROWS, 6):
        raise DataError(f"{where}: clip {key!r} has shape {tuple(array.shape)}; "
                        f"expected [T, {N_ROWS}, 6] (55 axis-angle rows + translation, actor 0:3, reactor 3:6)")
    if array.shape[0] < 1:
        raise DataError(f"{where}: clip {key!r} has no frames")
    if not np.issubdtype(array.dtype, np.floating):
        raise DataError(f"{where}: clip {key!r} has dtype {array.dtype}; expected float32")
    check_motion(array, f"{where}: clip {key!r}")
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


def add_clip(path: str | Path, key: str, array: np.ndarray, replace: bool = False) -> Path:
    """Add one clip [T, 56, 6] to a file (made if missing), keeping the clips it has."""
    path = Path(path)
    parse_label(key, str(path))
    clips: dict[str, np.ndarray] = {}
    attrs: dict[str, str] = {}
    if path.exists():
        with _open(path) as f:
            clips = {k: f[k][()] for k in f.keys() if isinstance(f[k], h5py.Dataset)}
            attrs = dict(f.attrs)
        if key in clips and not replace:
            raise DataError(f"{path}: already has a clip {key!r} (--replace overwrites it)")
    clips[key] = validate_clip(np.asarray(array), str(path), key)
    return write_clips(path, clips, attrs)
