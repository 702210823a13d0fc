"""Write the synthetic interaction dataset in the ReGenNet layout.

DIR/xsub.train.h5 and DIR/xsub.test.h5 (NTU-style keys, so labels parse as for
NTU120-AS), DIR/manifest.json (classes, modes, subjects, seed, counts, per-clip
metadata) and DIR/feature_stats.npz (normalisation statistics of the train split).
The split is cross-subject: half the subjects perform only in train clips, half only in
test clips. Every clip's randomness derives from (seed, split, index), so the output is
the same whatever the number of worker processes.
"""

from __future__ import annotations

import json
import os
from collections import Counter
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict
from pathlib import Path

import numpy as np
from tqdm import tqdm

from marrs.data.regennet import write_clips
from marrs.data.stats import STATS_NAME, compute_stats
from marrs.synth.actions import ACTIONS
from marrs.synth.curves import FPS
from marrs.synth.generate import generate
from marrs.synth.stage import Subject

TRAIN_NAME, TEST_NAME, MANIFEST_NAME = "xsub.train.h5", "xsub.test.h5", "manifest.json"
SPLITS = {"train": 0, "test": 1}


def make_subjects(seed: int, count: int) -> tuple[list[Subject], dict[str, list[int]]]:
    rng = np.random.default_rng([seed, 7])
    subjects = [Subject.sample(i + 1, rng) for i in range(count)]
    order = rng.permutation(count) + 1
    half = count // 2
    return subjects, {"train": sorted(order[:half].tolist()), "test": sorted(order[half:].tolist())}


def clip_key(index: int, actor: int, code: int) -> str:
    """An NTU-style key: SsssCcccPpppRrrrAaaa, with setup/replication numbering clips."""
    return f"S{index // 999 + 1:03d}C001P{actor:03d}R{index % 999 + 1:03d}A{code:03d}"


def _one(job: tuple[int, str, int, list[Subject], list[int]]) -> tuple[str, np.ndarray, dict]:
    seed, split, index, subjects, pool = job
    rng = np.random.default_rng([seed, SPLITS[split], index])
    action = ACTIONS[index % len(ACTIONS)]
    a_id, r_id = rng.choice(pool, size=2, replace=False)
    actor, reactor = subjects[a_id - 1], subjects[r_id - 1]
    s = generate(action, actor, reactor, rng)
    key = clip_key(index, int(a_id), action.code)
    meta = {"action": action.name, "mode": s.mode, "actor": int(a_id), "reactor": int(r_id),
            "delay": round(s.delay, 4), "distance": round(s.distance, 4), "frames": int(s.actor.shape[0])}
    return key, np.concatenate([s.actor, s.reactor], -1), meta


def synthesize(out: str | Path, train: int = 6000, test: int = 2000, seed: int = 0,
               subjects: int = 40, workers: int | None = None, progress: bool = True) -> dict:
    """Generate and write the dataset; returns the manifest."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    people, split_ids = make_subjects(seed, subjects)
    workers = workers or min(os.cpu_count() or 1, 8)
    manifest = {
        "name": "reactor-synthetic-interactions", "version": 1, "seed": seed, "fps": FPS,
        "layout": "ReGenNet [T, 56, 6]: SMPL-X axis-angle rows 0..54 + root translation row 55; "
                  "actor channels 0:3, reactor 3:6; y up, ground at y = 0",
        "classes": [{"name": a.name, "ntu_code": f"A{a.code:03d}", "label": a.label,
                     "modes": list(a.modes)} for a in ACTIONS],
        "subjects": {str(s.id): asdict(s) for s in people},
        "split_subjects": split_ids, "files": {}, "clips": {},
    }
    for split, count, name in (("train", train, TRAIN_NAME), ("test", test, TEST_NAME)):
        jobs = [(seed, split, i, people, split_ids[split]) for i in range(count)]
        clips: dict[str, np.ndarray] = {}
        with ProcessPoolExecutor(workers) if workers > 1 else Serial() as pool:
            it = pool.map(_one, jobs, chunksize=16)
            for key, arr, meta in tqdm(it, total=count, desc=f"synth {split}", unit="clip",
                                       disable=not progress):
                clips[key] = arr
                meta["split"] = split
                manifest["clips"][key] = meta
        write_clips(out / name, clips, attrs={"source": "reactor dataset synth", "seed": str(seed)})
        per_class = Counter(m["action"] for m in manifest["clips"].values() if m["split"] == split)
        manifest["files"][split] = {"file": name, "clips": count, "per_class": dict(sorted(per_class.items()))}
    compute_stats(out / TRAIN_NAME).save(out / STATS_NAME)
    tmp = out / (MANIFEST_NAME + ".partial")
    tmp.write_text(json.dumps(manifest, indent=1))
    tmp.replace(out / MANIFEST_NAME)
    return manifest


class Serial:
    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False

    @staticmethod
    def map(fn, jobs, chunksize=1):
        return map(fn, jobs)


def load_manifest(directory: str | Path) -> dict | None:
    p = Path(directory) / MANIFEST_NAME
    return json.loads(p.read_text()) if p.exists() else None


def subject_skeletons(manifest: dict, key: str):
    """(actor Skeleton, reactor Skeleton) of a synthetic clip from its manifest."""
    meta = manifest["clips"][key]
    subs = manifest["subjects"]
    return (Subject(**subs[str(meta["actor"])]).skeleton(),
            Subject(**subs[str(meta["reactor"])]).skeleton())
