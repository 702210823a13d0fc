"""One entry for mocap files: `load_mocap(path, **options)` reads a BVH or an AMASS .npz."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from marrs.errors import MocapError
from marrs.mocap.amass import is_amass, read_amass
from marrs.mocap.clip import MocapClip, ground_shift
from marrs.mocap.retarget import load_bvh
from marrs.skeleton import TRANSL_ROW

# Options a mocap file takes (as `PATH?name=value&...` in a source spec), and their types.
OPTIONS = {"names": str, "unit": str, "up": str, "forward": str, "ground": bool}


def is_mocap(path: str | Path) -> bool:
    p = Path(path)
    return p.suffix.lower() == ".bvh" or (p.suffix.lower() == ".npz" and is_amass(p))


def parse_options(pairs: dict[str, str]) -> dict:
    """Typed options from strings; names what is unknown or malformed."""
    out: dict = {}
    for key, value in pairs.items():
        if key not in OPTIONS:
            raise MocapError(f"unknown mocap option {key!r}; options are: {', '.join(OPTIONS)}")
        if OPTIONS[key] is bool:
            if value.lower() not in ("1", "0", "true", "false", "yes", "no"):
                raise MocapError(f"mocap option {key}={value!r}: use true or false")
            out[key] = value.lower() in ("1", "true", "yes")
        elif key == "unit":
            try:
                out[key] = float(value)
            except ValueError:
                out[key] = value
        else:
            out[key] = value
    return out


def load_mocap(path: str | Path, **options) -> MocapClip:
    p = Path(path)
    if not p.exists():
        raise MocapError(f"{p}: no such file")
    if p.suffix.lower() == ".bvh":
        return load_bvh(p, **options)
    bvh_only = sorted(set(options) - {"ground"})
    if bvh_only:
        raise MocapError(f"{p}: option(s) {', '.join(bvh_only)} apply to BVH files only")
    return read_amass(p, **options)


def mocap_pair(actor: str | Path, reactor: str | Path, **options) -> tuple[np.ndarray, dict]:
    """Two performers' files of one capture -> a clip in the ReGenNet layout [T, 56, 6]
    (cut to the shorter) and what was read. Both keep the capture's shared world; with
    grounding, one lift (the actor's) is applied to both so their heights stay true."""
    ground = options.pop("ground", True)
    a = load_mocap(actor, ground=False, **options)
    r = load_mocap(reactor, ground=False, **options)
    n = min(len(a.pose), len(r.pose))
    pose_a, pose_r = a.pose[:n].copy(), r.pose[:n].copy()
    shift = ground_shift(pose_a) if ground else 0.0
    pose_a[:, TRANSL_ROW, 1] += shift
    pose_r[:, TRANSL_ROW, 1] += shift
    info = {"frames": n, "actor": a.info, "reactor": r.info, "ground_shift_m": round(shift, 4),
            "cut_frames": {"actor": len(a.pose) - n, "reactor": len(r.pose) - n}}
    return np.concatenate([pose_a, pose_r], -1).astype(np.float32), info
