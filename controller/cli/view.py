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
    p.add_argument("file", help="HDF5 file in the ReGenNet layout")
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
    from marrs.data.regennet import list_keys, read_clip
    from marrs.errors import DataError

    keys = list_keys(args.file)
    if args.key is None:
        if not 0 <= args.index < len(keys):
            raise DataError(f"{args.file}: --index {args.index} out of range; the file has {len(keys)} clips")
        key = keys[args.index]
    else:
        key = args.key
    clip = read_clip(args.file, key)
    out = Path(args.out or f"{key}.mp4")
    w, h = frame_size(args.size)
    render_clip(clip, Path(args.file).parent, out, args.view, args.azimuth, args.elevation, w, h)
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


def render_clip(clip, data_dir: Path, out: Path, view: str = "side", azimuth=None, elevation=None,
                width: int = 640, height: int = 480) -> Path:
    """Render one clip; subject skeletons come from manifest.json in `data_dir` if present."""
    from marrs.synth.dataset import load_manifest, subject_skeletons

    manifest = load_manifest(data_dir)
    skels = (subject_skeletons(manifest, clip.key) if manifest and clip.key in manifest["clips"]
             else (None, None))
    return render_clip_with([(clip, *skels)], out, view, azimuth, elevation, width, height)


def render_clip_with(clips, out: Path, view: str = "side", azimuth=None, elevation=None,
                     width: int = 640, height: int = 480, sheet: Path | None = None) -> Path:
    """Render clips [(clip, actor skeleton or None, reactor skeleton or None), ...] one
    after another into one video; `sheet` also saves a PNG with the middle frame of each."""

    from marrs.kinematics import forward_kinematics
    from retarget.frames import positions_to_mujoco
    from sim.people import ACTOR_RGBA, REACTOR_RGBA, render_people, view_angles
    from sim.render import write_video

    middles = []

    def frames():
        for clip, sa, sr in clips:
            pa = positions_to_mujoco(forward_kinematics(clip.actor, sa).positions)
            pr = positions_to_mujoco(forward_kinematics(clip.reactor, sr).positions)
            az, el = view_angles(pa, pr, view)
            for t, f in enumerate(render_people([(pa, ACTOR_RGBA), (pr, REACTOR_RGBA)], width, height,
                                                azimuth=az if azimuth is None else azimuth,
                                                elevation=el if elevation is None else elevation)):
                if t == int(clip.frames * 0.55):
                    middles.append(f)
                yield f

    from tqdm import tqdm

    total = sum(c.frames for c, _, _ in clips)
    write_video(out, tqdm(frames(), total=total, desc=f"render {out.name}", unit="frame", mininterval=2.0))
    if sheet is not None and middles:
        import imageio.v2 as imageio

        imageio.imwrite(sheet, tile(middles))
    return out


def contact_sheet(path: Path, at: float = 0.55, width: int = 400, height: int = 300, cols: int = 4):
    """One frame (at fraction `at` of the clip) of the first clip of each label in `path`,
    tiled into an image (H, W, 3) with the class name over each frame."""
    import numpy as np
    from PIL import Image, ImageDraw

    from marrs.data.labels import key_style, label_name, parse_label
    from marrs.data.regennet import list_keys, read_clip
    from marrs.kinematics import forward_kinematics
    from marrs.synth.dataset import load_manifest, subject_skeletons
    from retarget.frames import positions_to_mujoco
    from sim.people import ACTOR_RGBA, REACTOR_RGBA, render_people, view_angles

    manifest = load_manifest(path.parent)
    first: dict[int, str] = {}
    for key in list_keys(path):
        first.setdefault(parse_label(key), key)
    cells = []
    for label, key in sorted(first.items()):
        clip = read_clip(path, key)
        sa, sr = subject_skeletons(manifest, key) if manifest and key in manifest["clips"] else (None, None)
        t = min(int(clip.frames * at), clip.frames - 1)
        pa = positions_to_mujoco(forward_kinematics(clip.actor, sa).positions)
        pr = positions_to_mujoco(forward_kinematics(clip.reactor, sr).positions)
        az, el = view_angles(pa, pr, "side")
        img = next(render_people([(pa[t:t + 1], ACTOR_RGBA), (pr[t:t + 1], REACTOR_RGBA)], width, height,
                                 azimuth=az, elevation=el))
        name = manifest["clips"][key]["action"] if manifest and key in manifest["clips"] \
            else label_name(label, key_style(key))
        pil = Image.fromarray(img)
        ImageDraw.Draw(pil).text((8, 6), f"{name} ({key[-4:]})", fill=(255, 255, 255))
        cells.append(np.asarray(pil))
    return tile(cells, cols)


def tile(cells: list, cols: int = 4):
    """Images (H, W, 3) of one size in a grid `cols` wide, blanks filling the last row."""
    import numpy as np

    cols = min(cols, len(cells))
    rows = -(-len(cells) // cols)
    cells = list(cells) + [np.zeros_like(cells[0])] * (rows * cols - len(cells))
    return np.concatenate([np.concatenate(cells[r * cols:(r + 1) * cols], 1) for r in range(rows)], 0)


REAL_RGBA = (0.55, 0.55, 0.55, 0.45)


def session_sheet(rec, generated, width: int = 400, height: int = 300, cols: int = 4):
    """One frame per interaction and aborted start of a session (the real reactor's
    furthest move from where the segment began), plus the middle of the longest idle span:
    actor blue, the generated reactor red, the real reactor grey; (H, W, 3)."""
    import numpy as np
    from PIL import Image, ImageDraw

    from marrs.kinematics import forward_kinematics
    from marrs.synth.session import idle_spans
    from retarget.frames import positions_to_mujoco
    from sim.people import ACTOR_RGBA, REACTOR_RGBA, render_people, view_angles

    skr = rec.reactor_subject.skeleton()
    pa = forward_kinematics(rec.actor, rec.actor_subject.skeleton()).positions
    pr = forward_kinematics(rec.reactor, skr).positions
    pg = forward_kinematics(generated, skr).positions
    moments = []
    for n in rec.segments:
        if n["kind"] in ("interaction", "aborted"):
            s, e = n["start"], n["end"]
            far = np.linalg.norm(pr[s:e, :22] - pr[s, :22], axis=-1).max(1)
            moments.append((s + int(np.argmax(far)), f"{n['action']}{' (aborted)' if n['kind'] == 'aborted' else ''}"))
    spans = idle_spans(rec.segments)
    if spans:
        s, e = max(spans, key=lambda x: x[1] - x[0])
        moments.append(((s + e) // 2, "idle"))
    cells = []
    for t, name in moments:
        people = [(positions_to_mujoco(p[t:t + 1]), rgba) for p, rgba in
                  ((pa, ACTOR_RGBA), (pr, REAL_RGBA), (pg, REACTOR_RGBA))]
        az, el = view_angles(people[0][0], people[1][0], "side")
        img = Image.fromarray(next(render_people(people, width, height, azimuth=az, elevation=el)))
        ImageDraw.Draw(img).text((8, 6), f"{name}  t={t / 30:.1f} s", fill=(255, 255, 255))
        cells.append(np.asarray(img))
    return tile(cells, cols)
