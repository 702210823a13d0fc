"""Photographs through the real MediaPipe path and the fit, for checks and the docs:

    .venv-capture/bin/python -m controller.capture.photos IMAGE... [--skimage NAME...]
    .venv-capture/bin/python -m controller.capture.photos --skimage camera --video-out person.mp4

prints one JSON object per image: whether a person was found (none: no pose, and the
status the capture would show), the fitted subject's height, and per arm the angle
between each fitted bone (upper arm, forearm) and the same bone between its landmarks,
and whether those landmarks were seen (a bone whose landmarks are hidden rests instead).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from controller.capture.holistic import Landmarker
from controller.capture.pipeline import Capture
from marrs.kinematics import forward_kinematics
from marrs.mocap.fit import FitConfig, LandmarkFit
from marrs.mocap.landmarks import BODY, CAMERA_TO_WORLD
from marrs.skeleton import JOINT_INDEX


def _angle(a: np.ndarray, b: np.ndarray) -> float:
    c = float(a @ b / (np.linalg.norm(a) * np.linalg.norm(b)))
    return float(np.degrees(np.arccos(np.clip(c, -1.0, 1.0))))


def check_image(rgb: np.ndarray, landmarker: Landmarker) -> dict:
    statuses: list[str] = []
    fit = LandmarkFit(FitConfig(filter=None))
    capture = Capture(landmarker, fit, status=statuses.append)
    capture.step(0.0, rgb)
    out: dict = {"person": bool(capture.poses), "status": statuses[-1] if statuses else None,
                 "frames": len(capture.poses)}
    if not capture.poses:
        return out
    lm = landmarker(rgb)
    pose = capture.poses[-1][2]
    world = lm.body @ CAMERA_TO_WORLD.T
    pos = forward_kinematics(pose, fit.skeleton).positions
    out["height_m"] = round(fit.height, 3)
    out["hands_found"] = [h is not None for h in lm.hands]
    for s in ("left", "right"):
        sh, el, wr = (JOINT_INDEX[f"{s}_{j}"] for j in ("shoulder", "elbow", "wrist"))
        ls, le, lw = (BODY[f"{s}_{j}"] for j in ("shoulder", "elbow", "wrist"))
        seen = [bool(lm.visibility[i] >= fit.config.visible) for i in (ls, le, lw)]
        out[f"{s}_arm"] = {
            "upper_arm_deg": round(_angle(pos[el] - pos[sh], world[le] - world[ls]), 2),
            "forearm_deg": round(_angle(pos[wr] - pos[el], world[lw] - world[le]), 2),
            "upper_arm_seen": seen[0] and seen[1], "forearm_seen": all(seen),
            "visibility": [round(float(lm.visibility[i]), 3) for i in (ls, le, lw)]}
    return out


def write_video(rgb: np.ndarray, out: str | Path, seconds: float = 3.0, fps: float = 30.0) -> Path:
    """A video of a photograph at its own size, drifting by up to 4 px so no two
    neighbouring frames are alike (MPEG-4 part 2 through OpenCV). MediaPipe's detector
    misses a person the photo shows when it is shrunk into a letterboxed frame."""
    import cv2

    h, w = rgb.shape[:2]
    writer = cv2.VideoWriter(str(out), cv2.VideoWriter_fourcc(*"mp4v"), fps, (w, h))
    if not writer.isOpened():
        raise OSError(f"{out}: OpenCV cannot write MPEG-4 here")
    try:
        for i in range(int(seconds * fps)):
            shift = abs(i % 8 - 4)
            frame = np.roll(rgb, shift, axis=1)
            writer.write(cv2.cvtColor(np.ascontiguousarray(frame), cv2.COLOR_RGB2BGR))
    finally:
        writer.release()
    return Path(out)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("images", nargs="*", help="image files")
    p.add_argument("--skimage", nargs="*", default=[], help="images bundled with scikit-image, e.g. astronaut")
    p.add_argument("--video-out", help="write a video of the (first) image here instead of checking")
    p.add_argument("--seconds", type=float, default=3.0, help="length of --video-out (default: 3)")
    args = p.parse_args(argv)
    paths = [Path(x) for x in args.images]
    if args.skimage:
        import skimage

        paths += [Path(skimage.__file__).parent / "data" / f"{n}.png" for n in args.skimage]
    import imageio.v3 as iio

    for path in paths:
        img = iio.imread(path)
        if img.ndim == 2:
            img = np.repeat(img[..., None], 3, axis=2)
        img = np.ascontiguousarray(img[..., :3]).astype(np.uint8)
        if args.video_out:
            print(json.dumps({"video": str(write_video(img, args.video_out, args.seconds)),
                              "image": path.name}))
            return 0
        landmarker = Landmarker(static=True)
        try:
            print(json.dumps({"image": path.name, **check_image(img, landmarker)}))
        finally:
            landmarker.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
