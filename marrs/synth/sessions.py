"""Write and read the synthetic sessions: DIR/sessions.train.h5 and DIR/sessions.test.h5.

Each key is one session in the ReGenNet layout (float32 [T, 56, 6], actor 0:3, reactor
3:6), with dataset attributes `segments` (JSON: each segment's kind, frame span [start,
end) and, for interactions and aborted starts, the action, its label, mode and reaction
delay), `actor` and `reactor` (JSON: the subjects, so a file alone gives the skeletons).
DIR/sessions.json repeats the annotations. The split is the clips' cross-subject split;
every session derives from (seed, split, index), whatever the number of processes.
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterator
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass
from pathlib import Path

import h5py
import numpy as np
from tqdm import tqdm

from marrs.data.regennet import validate_clip, write_clips
from marrs.errors import DataError
from marrs.synth.curves import FPS
from marrs.synth.dataset import SPLITS, Serial, make_subjects
from marrs.synth.session import generate_session
from marrs.synth.stage import Subject

FILES = {"train": "sessions.train.h5", "test": "sessions.test.h5"}
MANIFEST_NAME = "sessions.json"


@dataclass(frozen=True)
class Recording:
    key: str
    actor: np.ndarray  # (T, 56, 3) float32
    reactor: np.ndarray
    segments: list[dict]
    actor_subject: Subject
    reactor_subject: Subject

    @property
    def seconds(self) -> float:
        return len(self.actor) / FPS


def session_key(index: int, actor: int, reactor: int) -> str:
    return f"session{index:04d}P{actor:03d}Q{reactor:03d}"


def _one(job: tuple[int, str, int, list[Subject], list[int]]) -> tuple[str, np.ndarray, dict]:
    seed, split, index, subjects, pool = job
    rng = np.random.default_rng([seed, 10 + SPLITS[split], index])
    a_id, r_id = rng.choice(pool, size=2, replace=False)
    actor, reactor = subjects[a_id - 1], subjects[r_id - 1]
    a, r, notes = generate_session(actor, reactor, rng)
    return session_key(index, int(a_id), int(r_id)), np.concatenate([a, r], -1), attributes(notes, actor, reactor)


def attributes(segments: list[dict], actor: Subject, reactor: Subject) -> dict[str, str]:
    """A session dataset's attributes: its segments and both subjects, as JSON."""
    return {"segments": json.dumps(segments), "actor": json.dumps(asdict(actor)),
            "reactor": json.dumps(asdict(reactor))}


def synthesize_sessions(out: str | Path, count: int, seed: int = 0, subjects: int = 40,
                        workers: int | None = None, progress: bool = True,
                        splits: tuple[str, ...] = ("train", "test")) -> dict:
    """Write `count` sessions per split; returns the sessions manifest."""

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    people, split_ids = make_subjects(seed, subjects)
    workers = workers or min(os.cpu_count() or 1, 8)
    manifest = {"name": "reactor-synthetic-sessions", "version": 1, "seed": seed, "fps": FPS,
                "split_subjects": split_ids, "files": {}, "sessions": {}}
    for split in splits:
        jobs = [(seed, split, i, people, split_ids[split]) for i in range(count)]
        arrays, attrs = {}, {}
        with ProcessPoolExecutor(workers) if workers > 1 else Serial() as pool:
            for key, arr, at in tqdm(pool.map(_one, jobs), total=count, desc=f"sessions {split}",
                                     unit="session", disable=not progress):
                arrays[key], attrs[key] = arr, at
                manifest["sessions"][key] = {"split": split, "frames": int(arr.shape[0]),
                                             "segments": json.loads(at["segments"])}
        write_clips(out / FILES[split], arrays, attrs={"source": "reactor dataset synth --sessions",
                                                       "seed": str(seed), "content": "sessions"},
                    key_attrs=attrs)
        manifest["files"][split] = {"file": FILES[split], "sessions": count,
                                    "minutes": round(sum(a.shape[0] for a in arrays.values()) / FPS / 60, 2)}
    tmp = out / (MANIFEST_NAME + ".partial")
    tmp.write_text(json.dumps(manifest, indent=1))
    tmp.replace(out / MANIFEST_NAME)
    return manifest


def session_keys(path: str | Path) -> list[str]:
    """The keys of `path` that are sessions; DataError if the file holds none."""
    path = Path(path)
    if not path.exists():
        raise DataError(f"{path}: no such file")
    try:
        with h5py.File(path, "r") as f:
            keys = sorted(k for k in f.keys() if isinstance(f[k], h5py.Dataset) and "segments" in f[k].attrs)
            total = len(f.keys())
    except OSError as e:
        raise DataError(f"{path}: not a readable HDF5 file (truncated or corrupt?): {e}") from None
    if not keys:
        raise DataError(f"{path}: no sessions in this file ({total} datasets, none with segment "
                        f"annotations); write some with `reactor dataset synth --sessions N`, e.g. "
                        f"{FILES['test']}")
    return keys


def iter_sessions(path: str | Path, keys: list[str] | None = None) -> Iterator[Recording]:
    path = Path(path)
    keys = session_keys(path) if keys is None else keys
    with h5py.File(path, "r") as f:
        for key in keys:
            try:
                d = f[key]
                arr = validate_clip(np.asarray(d[()]), str(path), key).astype(np.float32, copy=False)
                notes = json.loads(d.attrs["segments"])
                a, r = (Subject(**json.loads(d.attrs[n])) for n in ("actor", "reactor"))
            except (KeyError, OSError, ValueError, TypeError) as e:
                raise DataError(f"{path}: session {key!r} cannot be read (truncated file or bad "
                                f"annotations?): {e}") from None
            yield Recording(key, arr[..., :3], arr[..., 3:], notes, a, r)
