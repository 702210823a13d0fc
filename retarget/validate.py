"""Reject bad human input before it reaches the solver, naming the frame and the joint."""

from __future__ import annotations

import numpy as np

from marrs.skeleton import JOINT_NAMES, MAX_ROTATION, N_JOINTS, N_ROWS, PARENTS, Skeleton
from marrs.skeleton import MAX_ROOT_DISTANCE as MAX_DISTANCE  # the limits every command checks
from retarget.errors import RetargetError

MIN_PELVIS_HEIGHT = -1.0  # [m] below the ground (y up)
BONE_TOLERANCE = 0.25  # relative bone-length mismatch allowed for joint positions


class BadPose(RetargetError, ValueError):
    """A human pose that cannot be retargeted; names the motion frame and the joint."""


def _row_name(i: int) -> str:
    return JOINT_NAMES[i] if i < N_JOINTS else "translation"


def check_pose(pose: np.ndarray, frame: int) -> np.ndarray:
    """A (56, 3) ReGenNet pose row set; returns it as float64."""
    pose = np.asarray(pose, dtype=float)
    if pose.shape != (N_ROWS, 3):
        raise BadPose(f"frame {frame}: pose must have shape ({N_ROWS}, 3), got {pose.shape}")
    bad = ~np.isfinite(pose).all(axis=1)
    if bad.any():
        i = int(np.argmax(bad))
        raise BadPose(f"frame {frame}: {_row_name(i)} is not finite: {pose[i].tolist()}")
    angles = np.linalg.norm(pose[:N_JOINTS], axis=1)
    if (angles > MAX_ROTATION).any():
        i = int(np.argmax(angles))
        raise BadPose(f"frame {frame}: joint {JOINT_NAMES[i]!r} rotates by {angles[i]:.3g} rad, "
                      f"more than a full turn; axis-angle norms must be <= 2 pi")
    t = pose[N_JOINTS]
    if np.linalg.norm(t) > MAX_DISTANCE:
        raise BadPose(f"frame {frame}: pelvis at {t.tolist()} m is more than {MAX_DISTANCE} m "
                      "from the origin")
    if t[1] < MIN_PELVIS_HEIGHT:
        raise BadPose(f"frame {frame}: pelvis height {t[1]:.3g} m is below the ground "
                      f"by more than {-MIN_PELVIS_HEIGHT} m")
    return pose


def check_positions(positions: np.ndarray, frame: int, skeleton: Skeleton,
                    joints: tuple[int, ...]) -> np.ndarray:
    """(55, 3) human joint positions [m]; bones of `joints` must match `skeleton`."""
    positions = np.asarray(positions, dtype=float)
    if positions.shape != (N_JOINTS, 3):
        raise BadPose(f"frame {frame}: joint positions must have shape ({N_JOINTS}, 3), "
                      f"got {positions.shape}")
    bad = ~np.isfinite(positions[list(joints)]).all(axis=1)
    if bad.any():
        j = joints[int(np.argmax(bad))]
        raise BadPose(f"frame {frame}: joint {JOINT_NAMES[j]!r} position is not finite")
    rest = np.linalg.norm(skeleton.offsets, axis=1)
    for j in joints:
        if j == 0 or rest[j] < 0.02:
            continue
        length = np.linalg.norm(positions[j] - positions[PARENTS[j]])
        if abs(length - rest[j]) > BONE_TOLERANCE * rest[j]:
            raise BadPose(
                f"frame {frame}: bone {JOINT_NAMES[PARENTS[j]]!r} -> {JOINT_NAMES[j]!r} is "
                f"{length:.3f} m long, the skeleton's is {rest[j]:.3f} m (+-{BONE_TOLERANCE:.0%})")
    return positions
