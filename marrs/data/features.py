"""The feature conversion the models use, and its exact inverse.

Per person and frame: the body unit = 25 joint rotations (22 body + jaw + eyes) in 6D,
then the root translation relative to the actor's frame-0 root (153 values); the hands
unit = the 30 finger rotations in 6D (180 values). Both persons share one anchor (the
actor's first root position), so their relative placement survives the conversion.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from marrs.rotations import axis_angle_to_6d, sixd_to_axis_angle
from marrs.skeleton import BODY_JOINTS, HAND_JOINTS, N_ROWS, TRANSL_ROW

BODY_DIM = len(BODY_JOINTS) * 6 + 3  # 153
HANDS_DIM = len(HAND_JOINTS) * 6  # 180
UNIT_DIMS = {"body": BODY_DIM, "hands": HANDS_DIM}


class UnitFeatures(NamedTuple):
    body: np.ndarray  # (..., T, 153)
    hands: np.ndarray  # (..., T, 180)


def anchor_of(actor: np.ndarray) -> np.ndarray:
    """The actor's frame-0 root translation (..., 3): the origin of the features."""
    return actor[..., 0, TRANSL_ROW, :]


def to_features(pose: np.ndarray, anchor: np.ndarray) -> UnitFeatures:
    """Pose `(..., T, 56, 3)` -> per-unit features, translation relative to `anchor (..., 3)`."""
    pose = np.asarray(pose, dtype=np.float64)
    if pose.shape[-2:] != (N_ROWS, 3):
        raise ValueError(f"pose must have shape (..., T, {N_ROWS}, 3), got {pose.shape}")
    lead = pose.shape[:-2]
    rot6 = axis_angle_to_6d(pose[..., :TRANSL_ROW, :])  # (..., T, 55, 6)
    transl = pose[..., TRANSL_ROW, :] - np.asarray(anchor)[..., None, :]
    body = np.concatenate([rot6[..., BODY_JOINTS, :].reshape(lead + (-1,)), transl], -1)
    hands = rot6[..., HAND_JOINTS, :].reshape(lead + (-1,))
    return UnitFeatures(body.astype(np.float32), hands.astype(np.float32))


def from_features(body: np.ndarray, hands: np.ndarray, anchor: np.ndarray) -> np.ndarray:
    """Inverse of to_features: per-unit features -> pose `(..., T, 56, 3)` float32.

    6D values need not be orthonormal (model output): Gram-Schmidt projects them.
    """
    body = np.asarray(body, dtype=np.float64)
    hands = np.asarray(hands, dtype=np.float64)
    if body.shape[-1] != BODY_DIM or hands.shape[-1] != HANDS_DIM:
        raise ValueError(f"features must end in ({BODY_DIM},) and ({HANDS_DIM},), "
                         f"got {body.shape} and {hands.shape}")
    lead = body.shape[:-1]
    pose = np.zeros(lead + (N_ROWS, 3))
    # both units' rotations in one conversion (a stream converts 4 frames at a time: the
    # numpy calls, not the arithmetic, are the cost)
    rot6 = np.concatenate([body[..., :-3].reshape(lead + (-1, 6)), hands.reshape(lead + (-1, 6))], -2)
    pose[..., BODY_JOINTS + HAND_JOINTS, :] = sixd_to_axis_angle(rot6)
    pose[..., TRANSL_ROW, :] = body[..., -3:] + np.asarray(anchor)[..., None, :]
    return pose.astype(np.float32)


def clip_features(actor: np.ndarray, reactor: np.ndarray) -> tuple[UnitFeatures, UnitFeatures, np.ndarray]:
    """Both persons of a clip in features, anchored at the actor's frame-0 root."""
    anchor = anchor_of(actor)
    return to_features(actor, anchor), to_features(reactor, anchor), anchor
