"""A clip's two persons on video (actor blue, reactor red, as in the paper) and a contact
sheet of a file's classes: forward kinematics on each subject's skeleton (the default
rest skeleton where the file does not know its subjects), drawn by sim.people."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw
from tqdm import tqdm

from marrs.data.clips import ClipSkeletons
from marrs.data.labels import key_style, label_name, parse_label
from marrs.data.regennet import Clip, list_keys, read_clip
from marrs.kinematics import forward_kinematics
from marrs.skeleton import Skeleton
from marrs.synth.session import idle_spans
from retarget.frames import positions_to_mujoco
from sim.people import ACTOR_RGBA, REACTOR_RGBA, render_people, view_angles
from sim.render import tile, write_video
from sim.scene import place_actor


def _pair(clip: Clip, actor_skeleton: Skeleton | None, reactor_skeleton: Skeleton | None):
    """Joint positions (T, 55, 3) of both persons in MuJoCo's z-up world (placed a chunk of
    frames at a time: a long clip's kinematics would otherwise take GBs)."""
    return place_actor(clip.actor, 1.0, actor_skeleton), place_actor(clip.reactor, 1.0, reactor_skeleton)


def render_clips(clips: list[tuple[Clip, Skeleton | None, Skeleton | None]], out: Path, view: str = "side",
                 azimuth: float | None = None, elevation: float | None = None, width: int = 640,
                 height: int = 480, sheet: Path | None = None) -> Path:
    """Clips [(clip, actor skeleton or None, reactor skeleton or None), ...] one after
    another into one video; `sheet` also saves a PNG with the middle frame of each."""
    middles = []

    def frames():
        for clip, sa, sr in clips:
            pa, pr = _pair(clip, sa, sr)
            az, el = view_angles(pa, pr, view)
            for t, f in enumerate(render_people([(pa, ACTOR_RGBA), (pr, REACTOR_RGBA)], width, height,
                                                azimuth=az if azimuth is None else azimuth,
                                                elevation=el if elevation is None else elevation)):
                if t == int(clip.frames * 0.55):
                    middles.append(f)
                yield f

    total = sum(c.frames for c, _, _ in clips)
    write_video(out, tqdm(frames(), total=total, desc=f"render {out.name}", unit="frame", mininterval=2.0))
    if sheet is not None and middles:
        Image.fromarray(tile(middles, 4)).save(sheet)
    return out


def contact_sheet(path: Path, at: float = 0.55, width: int = 400, height: int = 300, cols: int = 4):
    """One frame (at fraction `at` of the clip) of the first clip of each label in `path`,
    tiled into an image (H, W, 3) with the class name over each frame."""
    skeletons = ClipSkeletons(path)
    first: dict[int, str] = {}
    for key in list_keys(path):
        first.setdefault(parse_label(key), key)
    cells = []
    for label, key in sorted(first.items()):
        clip = read_clip(path, key)
        t = min(int(clip.frames * at), clip.frames - 1)
        pa, pr = _pair(clip, *skeletons(key))
        az, el = view_angles(pa, pr, "side")
        img = next(render_people([(pa[t:t + 1], ACTOR_RGBA), (pr[t:t + 1], REACTOR_RGBA)], width, height,
                                 azimuth=az, elevation=el))
        name = skeletons.action(key) or label_name(label, key_style(key))
        pil = Image.fromarray(img)
        ImageDraw.Draw(pil).text((8, 6), f"{name} ({key[-4:]})", fill=(255, 255, 255))
        cells.append(np.asarray(pil))
    return tile(cells, cols)


REAL_RGBA = (0.55, 0.55, 0.55, 0.45)


def session_sheet(rec, generated: np.ndarray, width: int = 400, height: int = 300, cols: int = 4) -> np.ndarray:
    """One frame per interaction and aborted start of a session (a marrs.synth.sessions
    Recording; the real reactor's furthest move from where the segment began), plus the
    middle of the longest idle span: actor blue, the generated reactor red, the real
    reactor grey; (H, W, 3)."""

    skr = rec.reactor_subject.skeleton()
    pa = forward_kinematics(rec.actor, rec.actor_subject.skeleton()).positions
    pr = forward_kinematics(rec.reactor, skr).positions
    pg = forward_kinematics(generated, skr).positions
    moments = []
    for n in rec.segments:
        if n["kind"] in ("interaction", "aborted"):
            moments.append((furthest_move(pr, n["start"], n["end"]), f"{n['action']}{' (aborted)' if n['kind'] == 'aborted' else ''}"))
    spans = idle_spans(rec.segments)
    if spans:
        s, e = max(spans, key=lambda x: x[1] - x[0])
        moments.append(((s + e) // 2, "idle"))
    return tile([generated_cell(pa, pr, pg, t, f"{name}  t={t / 30:.1f} s", width, height)
                 for t, name in moments], cols)


def furthest_move(pr: np.ndarray, start: int = 0, end: int | None = None) -> int:
    """The frame of [start, end) where the joint positions `pr` (T, J, 3) are furthest
    from their pose at `start`."""
    far = np.linalg.norm(pr[start:end, :22] - pr[start, :22], axis=-1).max(1)
    return start + int(np.argmax(far))


def generated_cell(pa: np.ndarray, pr: np.ndarray, pg: np.ndarray, t: int, label: str,
                   width: int = 400, height: int = 300) -> np.ndarray:
    """Frame t of the actor (blue), the real reactor (grey) and the generated one (red),
    joint positions (T, J, 3) each, seen from the side, `label` over it; (H, W, 3)."""
    people = [(positions_to_mujoco(p[t:t + 1]), rgba) for p, rgba in
              ((pa, ACTOR_RGBA), (pr, REAL_RGBA), (pg, REACTOR_RGBA))]
    az, el = view_angles(people[0][0], people[1][0], "side")
    img = Image.fromarray(next(render_people(people, width, height, azimuth=az, elevation=el)))
    ImageDraw.Draw(img).text((8, 6), label, fill=(255, 255, 255))
    return np.asarray(img)
