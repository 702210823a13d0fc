"""AMASS body-model files (.npz): SMPL-X (`poses` (T, 165)), SMPL-H (156) or SMPL (72)
axis-angle with `trans` (T, 3) and the capture rate; a z-up world.

Read: z-up -> the project's y-up world (x stays, y = z, z = -y), the first rotation row
(the global orientation) and the root rotated with it; resampled to 30 fps. `trans` is the
body model's translation: the pelvis joint sits at trans + J0(betas), and J0 needs the body
model files, which are not redistributable, so the root row is `trans` plus
`pelvis_offset` (z-up, default none) and, with `ground`, lifted so the feet of the first
frame stand on the floor of the project's skeleton.
"""

from __future__ import annotations

import zipfile
from pathlib import Path

import numpy as np

from marrs.errors import MocapError
from marrs.mocap.clip import FPS, MocapClip, ground_shift, resample
from marrs.rotations import axis_angle_to_matrix, matrix_to_axis_angle
from marrs.skeleton import N_JOINTS, N_ROWS, TRANSL_ROW, Skeleton

Z_UP_TO_Y_UP = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])
# Widths of `poses` -> (body model, the rows it fills). SMPL-H: 22 body joints then the
# 30 finger joints (no jaw, eyes); SMPL: 24 joints, the last two are whole hands (dropped).
LAYOUTS = {165: ("SMPL-X", tuple(range(55))),
           156: ("SMPL-H", tuple(range(22)) + tuple(range(25, 55))),
           72: ("SMPL", tuple(range(22)))}
RATE_KEYS = ("mocap_frame_rate", "mocap_framerate")


def is_amass(path: str | Path) -> bool:
    """Whether an .npz holds AMASS arrays (`poses` and `trans`)."""
    try:
        with np.load(path) as z:
            return "poses" in z.files and "trans" in z.files
    except (OSError, ValueError, zipfile.BadZipFile):
        return False


def read_amass(path: str | Path, fps: float = FPS, ground: bool = True,
               pelvis_offset: np.ndarray | None = None, skeleton: Skeleton | None = None
               ) -> MocapClip:
    path = Path(path)
    try:
        z = np.load(path, allow_pickle=False)
    except (OSError, ValueError, zipfile.BadZipFile) as e:
        raise MocapError(f"{path}: not a readable .npz ({e})") from None
    with z:
        for key in ("poses", "trans"):
            if key not in z.files:
                raise MocapError(f"{path}: no {key!r} array; an AMASS file has poses, trans and "
                                 f"{RATE_KEYS[0]} (found: {', '.join(z.files)})")
        poses = np.asarray(z["poses"], dtype=np.float64)
        trans = np.asarray(z["trans"], dtype=np.float64)
        rate_key = next((k for k in RATE_KEYS if k in z.files), None)
        if rate_key is None:
            raise MocapError(f"{path}: no {RATE_KEYS[0]!r} (or {RATE_KEYS[1]!r}): the capture rate "
                             "is needed to play it at 30 fps")
        rate = float(np.asarray(z[rate_key]))
        gender = str(z["gender"]) if "gender" in z.files else None
    if poses.ndim != 2 or poses.shape[1] not in LAYOUTS:
        raise MocapError(f"{path}: 'poses' has shape {poses.shape}; expected (T, 165) SMPL-X, "
                         "(T, 156) SMPL-H or (T, 72) SMPL")
    if trans.shape != (len(poses), 3):
        raise MocapError(f"{path}: 'trans' has shape {trans.shape}; expected ({len(poses)}, 3)")
    if len(poses) < 1:
        raise MocapError(f"{path}: no frames")
    for key, a in (("poses", poses), ("trans", trans)):
        if not np.isfinite(a).all():
            f, c = (int(v) for v in np.argwhere(~np.isfinite(a))[0])
            raise MocapError(f"{path}: {key!r} frame {f} column {c} is {a[f, c]}")
    if not np.isfinite(rate) or not 1.0 <= rate <= 10_000.0:
        raise MocapError(f"{path}: {rate_key} = {rate}; expected 1..10000 frames per second")
    model, rows = LAYOUTS[poses.shape[1]]
    pose = np.zeros((len(poses), N_ROWS, 3))
    pose[:, list(rows)] = poses.reshape(len(poses), -1, 3)[:, :len(rows)]
    pose[:, 0] = matrix_to_axis_angle(Z_UP_TO_Y_UP @ axis_angle_to_matrix(pose[:, 0]))
    offset = np.zeros(3) if pelvis_offset is None else np.asarray(pelvis_offset, float)
    pose[:, TRANSL_ROW] = (trans + offset) @ Z_UP_TO_Y_UP.T
    if abs(rate - fps) > 1e-6 * fps:
        pose = resample(pose, np.arange(len(pose)) / rate, fps)
    shift = ground_shift(pose, skeleton) if ground else 0.0
    pose[:, TRANSL_ROW, 1] += shift
    info = {"format": "amass", "body_model": model, "file_fps": rate, "file_frames": len(poses),
            "frames": len(pose), "gender": gender, "ground_shift_m": round(shift, 4)}
    return MocapClip(pose.astype(np.float32), fps, str(path), info)


def write_amass(path: str | Path, pose: np.ndarray, fps: float = FPS, file_fps: float | None = None,
                gender: str = "neutral") -> Path:
    """Poses (T, 56, 3) at `fps` as an AMASS SMPL-X .npz (z-up) at `file_fps`."""
    pose = np.asarray(pose, dtype=np.float64)
    if pose.ndim != 3 or pose.shape[1:] != (N_ROWS, 3):
        raise MocapError(f"poses of shape {pose.shape}; expected (T, {N_ROWS}, 3)")
    if file_fps and abs(file_fps - fps) > 1e-9:
        pose = resample(pose, np.arange(len(pose)) / fps, file_fps)
        fps = file_fps
    rot = pose[:, :N_JOINTS].copy()
    rot[:, 0] = matrix_to_axis_angle(Z_UP_TO_Y_UP.T @ axis_angle_to_matrix(rot[:, 0]))
    path = Path(path)
    with path.open("wb") as f:
        np.savez(f, poses=rot.reshape(len(rot), -1), trans=pose[:, TRANSL_ROW] @ Z_UP_TO_Y_UP,
                 betas=np.zeros(16), gender=np.array(gender), mocap_frame_rate=np.array(float(fps)),
                 surface_model_type=np.array("smplx"))
    return path
