"""`reactor dataset from-mocap | to-mocap`: a two-person mocap capture (BVH, AMASS) into a
ReGenNet-layout file, and one person of a clip out as BVH or AMASS."""

from __future__ import annotations

import argparse
import json
from pathlib import Path


def register(ds) -> None:
    """Add from-mocap and to-mocap to `reactor dataset`'s subparsers."""
    fm = ds.add_parser(
        "from-mocap", help="add a two-person mocap capture to a ReGenNet-layout file",
        description="Read the actor's and the reactor's files of one capture (BVH: any of the "
                    "smplx, mixamo/noitom, cmu, xsens namings, rest poses, units and axes; or AMASS "
                    ".npz, z-up) onto SMPL-X at 30 fps and add them as clip KEY [T, 56, 6] to OUT "
                    "(made if missing). Both keep the capture's world; --ground lifts both by the "
                    "amount that puts the actor's first-frame feet on the floor.")
    fm.add_argument("--actor", required=True, help="the actor's file (.bvh or AMASS .npz)")
    fm.add_argument("--reactor", required=True, help="the reactor's file (.bvh or AMASS .npz)")
    fm.add_argument("--key", required=True,
                    help="clip key with its label, NTU style (S001C001P001R001A058) or Chi3D (s02_Hug_1)")
    fm.add_argument("--out", required=True, help="HDF5 file in the ReGenNet layout, e.g. xsub.train.h5")
    fm.add_argument("--replace", action="store_true", help="overwrite a clip of the same key")
    _mocap_options(fm)
    fm.set_defaults(func=_from_mocap)

    tm = ds.add_parser(
        "to-mocap", help="write one person of a clip as BVH or AMASS .npz",
        description="Write the actor (or reactor) of clip KEY of FILE on the project's skeleton "
                    "as BVH (.bvh: the chosen joint naming, unit, up axis, rest pose, rotation "
                    "order and frame rate) or as an AMASS SMPL-X .npz (z-up).")
    tm.add_argument("file", help="HDF5 file in the ReGenNet layout")
    tm.add_argument("--key", help="clip key (default: the first)")
    tm.add_argument("--person", choices=("actor", "reactor"), default="actor", help="(default: actor)")
    tm.add_argument("--out", required=True, help="output .bvh or .npz")
    tm.add_argument("--names", default="smplx", help="BVH joint naming: smplx, mixamo, cmu, xsens "
                                                     "(default: smplx)")
    tm.add_argument("--unit", default="m", help="BVH length unit: m, cm, mm, inch, ... (default: m)")
    tm.add_argument("--up", default="y", help="BVH up axis, e.g. y or z (default: y)")
    tm.add_argument("--arms-down", type=float, default=0.0,
                    help="BVH rest pose: arms lowered by this many degrees (0 = T-pose, 45 = A-pose)")
    tm.add_argument("--order", default="ZXY", help="BVH rotation channel order (default: ZXY)")
    tm.add_argument("--fps", type=float, default=30.0, help="frame rate of the file (default: 30)")
    tm.set_defaults(func=_to_mocap)


def _mocap_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--names", help="BVH joint naming: smplx, mixamo (also noitom), cmu, xsens, or a "
                                   "JSON file {\"SMPL-X joint\": \"file joint\"} (default: the "
                                   "map that matches most joints)")
    p.add_argument("--unit", help="BVH length unit: m, cm, mm, inch, ft or a number of metres "
                                  "(default: the one that gives a human height)")
    p.add_argument("--up", help="BVH up axis, e.g. y or z (default: from the rest pose)")
    p.add_argument("--forward", help="the way the BVH subject faces at rest, e.g. z or -y "
                                     "(default: from the rest pose)")
    p.add_argument("--no-ground", dest="ground", action="store_false",
                   help="keep the file's heights (default: feet of the first frame on the floor)")


def _from_mocap(args: argparse.Namespace) -> int:
    from marrs.data.regennet import add_clip
    from marrs.mocap.files import mocap_pair
    from marrs.mocap.retarget import load_names

    opts = {"names": load_names(args.names), "unit": args.unit and _unit(args.unit), "up": args.up,
            "forward": args.forward, "ground": args.ground}
    opts = {k: v for k, v in opts.items() if v is not None}
    clip, info = mocap_pair(args.actor, args.reactor, **opts)
    add_clip(args.out, args.key, clip, replace=args.replace)
    print(json.dumps({"out": args.out, "key": args.key, **info}, indent=1))
    return 0


def _unit(value: str):
    try:
        return float(value)
    except ValueError:
        return value


def _to_mocap(args: argparse.Namespace) -> int:
    from marrs.data.regennet import list_keys, read_clip
    from marrs.errors import MocapError

    key = args.key or list_keys(args.file)[0]
    clip = read_clip(args.file, key)
    pose = clip.actor if args.person == "actor" else clip.reactor
    suffix = Path(args.out).suffix.lower()
    if suffix == ".bvh":
        from marrs.mocap.retarget import write_bvh

        write_bvh(args.out, pose, names=args.names, unit=_unit(args.unit), up=args.up,
                  arms_down_deg=args.arms_down, order=args.order, file_fps=args.fps)
    elif suffix == ".npz":
        from marrs.mocap.amass import write_amass

        write_amass(args.out, pose, file_fps=args.fps)
    else:
        raise MocapError(f"{args.out}: write .bvh or .npz (AMASS SMPL-X)")
    print(f"wrote {args.out}: the {args.person} of {key}, {len(pose)} frames at 30 fps"
          + (f" as {args.fps:g} fps" if args.fps != 30 else ""))
    return 0
