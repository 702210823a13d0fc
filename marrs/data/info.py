"""A summary of a dataset: clips per class and split, lengths, sanity figures."""

from __future__ import annotations

import json
from collections import Counter
from pathlib import Path

import numpy as np

from marrs.data.labels import key_style, label_name, parse_label, test_path
from marrs.data.regennet import iter_clips
from marrs.errors import DataError
from marrs.skeleton import TRANSL_ROW

FPS = 30.0


def _files(path: Path) -> dict[str, Path]:
    if path.is_dir():
        found = sorted(path.glob("*train*.h5"))
        if not found:
            raise DataError(f"{path}: no *train*.h5 file in this directory")
        train = found[0]
    elif path.suffix == ".h5":
        train = path
        if "train" not in path.name:
            return {"file": path}
    else:
        raise DataError(f"{path}: expected a dataset directory or an .h5 file")
    files = {"train": train}
    test = test_path(train)
    if test.exists():
        files["test"] = test
    return files


def describe_file(path: Path) -> dict:
    frames, labels = [], Counter()
    nonfinite, speed, rot, dmin, dmax = 0, 0.0, 0.0, np.inf, 0.0
    style = None
    for clip in iter_clips(path):
        style = style or key_style(clip.key, str(path))
        labels[parse_label(clip.key, str(path))] += 1
        frames.append(clip.frames)
        both = clip.stacked()
        nonfinite += int((~np.isfinite(both)).sum())
        for person in (clip.actor, clip.reactor):
            if clip.frames > 1:
                v = np.linalg.norm(np.diff(person[:, TRANSL_ROW], axis=0), axis=-1) * FPS
                speed = max(speed, float(v.max()))
            rot = max(rot, float(np.linalg.norm(person[:, :TRANSL_ROW], axis=-1).max()))
        d = np.linalg.norm(clip.actor[:, TRANSL_ROW] - clip.reactor[:, TRANSL_ROW], axis=-1)
        dmin, dmax = min(dmin, float(d.min())), max(dmax, float(d.max()))
    if not frames:
        raise DataError(f"{path}: the file holds no clips")
    return {
        "file": str(path), "clips": len(frames), "style": style,
        "frames_min": int(min(frames)), "frames_max": int(max(frames)),
        "frames_mean": float(np.mean(frames)),
        "per_class": [{"label": k, "name": label_name(k, style), "clips": v}
                      for k, v in sorted(labels.items())],
        "sanity": {"nonfinite": nonfinite, "max_root_speed": speed, "max_rotation": rot,
                   "distance_min": dmin, "distance_max": dmax},
    }


def describe(path: Path) -> dict:
    if not path.exists():
        raise DataError(f"{path}: no such file or directory")
    files = _files(path)
    report = {"splits": {name: describe_file(p) for name, p in files.items()}}
    manifest = (path if path.is_dir() else path.parent) / "manifest.json"
    if manifest.exists():
        m = json.loads(manifest.read_text())
        report["manifest"] = {"seed": m["seed"], "subjects": len(m["subjects"]),
                              "train_subjects": len(m["split_subjects"]["train"]),
                              "test_subjects": len(m["split_subjects"]["test"]),
                              "classes": m["classes"]}
    return report
