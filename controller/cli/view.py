"""`reactor view CLIP`: a video of both persons of a clip (actor blue, reactor red)."""

from __future__ import annotations

import argparse
from pathlib import Path


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "view", help="render a clip's two persons to MP4 or GIF",
        description="Render one interaction clip of a ReGenNet-layout HDF5 file: the actor in blue, "
                    "the reactor in red (as in the paper), through forward kinematics on the "
                    "project's rest skeleton (subject sizes from manifest.json when the file is ours).")
    p.add_argument("file", help="HDF5 file in the ReGenNet layout, or a .npy/.npz [T, 56, 6]")
    which = p.add_mutually_exclusive_group()
    which.add_argument("--key", help="clip key, e.g. S001C001P003R001A058")
    which.add_argument("--index", type=int, default=0, help="clip index in key order (default: 0)")
    p.add_argument("--out", default=None, help="output .mp4 or .gif (default: KEY.mp4)")
    p.add_argument("--view", default="side", choices=["side", "front", "behind", "top"],
                   help="camera: across the pair (side), facing the actor, over its shoulder, or above")
    p.add_argument("--azimuth", type=float, default=None, help="override the camera azimuth [deg]")
    p.add_argument("--elevation", type=float, default=None, help="override the camera elevation [deg]")
    p.add_argument("--size", default="640x480", help="frame size WxH (default: 640x480)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from marrs.data.clips import ClipSkeletons, load_motion
    from marrs.data.regennet import Clip
    from marrs.errors import DataError
    from sim.clip_video import render_clips

    w, h = frame_size(args.size)
    key, actor, reactor = load_motion(args.file, args.key, args.index)
    if reactor is None:
        raise DataError(f"{args.file}: one person only; `reactor view` draws an actor and a reactor")
    clip = Clip(key, actor, reactor)
    out = Path(args.out or f"{key}.mp4")
    render_clips([(clip, *ClipSkeletons(args.file)(key))], out, args.view, args.azimuth, args.elevation, w, h)
    print(f"wrote {out} ({clip.frames} frames, {key})")
    return 0


def frame_size(text: str, option: str = "--size") -> tuple[int, int]:
    """'640x480' -> (640, 480); a bad value exits naming the option and the expected form."""
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise SystemExit(f"reactor: {option} {text!r} must look like 640x480") from None
    if w < 16 or h < 16:
        raise SystemExit(f"reactor: {option} {text!r} is too small; use at least 16x16")
    return w, h
