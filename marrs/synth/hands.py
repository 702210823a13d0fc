"""Finger articulation: named hand shapes and their finger-joint rotations.

A shape is a curl per finger in [0, 1] (0 = straight, 1 = a full fist), a spread and a
thumb opposition. Curl bends the three joints of a finger about the flexion axis, which
in the rest (T) pose is z (the palm faces -y; the left hand's fingers point +x).
"""

from __future__ import annotations

import numpy as np

from marrs.rotations import axis_angle_to_matrix, matrix_to_axis_angle
from marrs.skeleton import JOINT_INDEX
from marrs.synth.curves import track

FOUR = ("index", "middle", "ring", "pinky")
# Full-curl angles of the three joints of a finger [rad].
CURL_ANGLES = np.array([1.45, 1.65, 1.05])
THUMB_ANGLES = np.array([0.55, 0.70, 0.90])
# Spread direction of each finger (abduction in the palm plane, + away from the middle).
SPREAD_SIGN = {"index": 1.0, "middle": 0.0, "ring": -1.0, "pinky": -1.8}

# shape: (index, middle, ring, pinky, thumb curl, spread, thumb opposition)
SHAPES: dict[str, tuple[float, ...]] = {
    "relaxed": (0.25, 0.30, 0.35, 0.40, 0.20, 0.05, 0.2),
    "open": (0.00, 0.00, 0.00, 0.00, 0.00, 0.22, 0.0),  # open palm, fingers spread
    "flat": (0.02, 0.02, 0.02, 0.02, 0.05, 0.00, 0.1),  # paper / wave / high-five
    "fist": (1.00, 1.00, 1.00, 1.00, 0.85, 0.00, 0.8),
    "point": (0.00, 1.00, 1.00, 1.00, 0.80, 0.00, 0.8),
    "v": (0.00, 0.00, 1.00, 1.00, 0.85, 0.28, 0.9),  # scissors / V sign
    "grip": (0.55, 0.60, 0.62, 0.65, 0.45, 0.00, 0.6),  # handshake, holding a cup
    "cup": (0.45, 0.50, 0.55, 0.60, 0.35, 0.02, 0.7),
}
RPS = {"rock": "fist", "paper": "flat", "scissors": "v"}


def shape_vector(name: str) -> np.ndarray:
    try:
        return np.asarray(SHAPES[name], dtype=np.float64)
    except KeyError:
        raise KeyError(f"unknown hand shape {name!r}; shapes are: {', '.join(SHAPES)}") from None


def finger_rotations(shape: np.ndarray, side: str) -> dict[int, np.ndarray]:
    """Local axis-angle per finger joint for shape vectors `(T, 7)`; {row: (T, 3)}."""
    s = 1.0 if side == "left" else -1.0
    t = len(shape)
    aa = np.zeros((t, 5, 3, 3))  # (T, finger, segment, xyz); thumb last
    aa[:, :4, :, 2] = -s * shape[:, :4, None] * CURL_ANGLES
    aa[:, 4, :, 0] = shape[:, 4:5] * THUMB_ANGLES  # folds the thumb toward the palm (-y)
    aa[:, 4, 0, 1] = s * shape[:, 6] * 0.6  # swings it across toward the fingers
    # First segments of the four fingers: spread (about y) then curl (about z), composed
    # so neither distorts the other.
    spread = np.zeros((t, 4, 3))
    spread[..., 1] = -s * np.array([SPREAD_SIGN[f] for f in FOUR]) * shape[:, 5:6] * 0.5
    aa[:, :4, 0] = matrix_to_axis_angle(axis_angle_to_matrix(spread) @ axis_angle_to_matrix(aa[:, :4, 0]))
    out: dict[int, np.ndarray] = {}
    for k, finger in enumerate(FOUR + ("thumb",)):
        for seg in range(3):
            out[JOINT_INDEX[f"{side}_{finger}{seg + 1}"]] = aa[:, k, seg]
    return out


def blend(t: np.ndarray, keys: list[tuple[float, str]], transition: float = 0.25) -> np.ndarray:
    """Shape vectors (T, 7) moving through named shapes at the given times [s]."""

    pts: list[tuple[float, np.ndarray]] = []
    for i, (time, name) in enumerate(keys):
        v = shape_vector(name)
        if i > 0:
            pts.append((time - transition, pts[-1][1]))
        pts.append((time, v))
    pts = [(max(tm, -1.0), v) for tm, v in pts]
    # Keep keys ordered when transitions overlap.
    fixed: list[tuple[float, np.ndarray]] = []
    for tm, v in pts:
        if fixed and tm <= fixed[-1][0]:
            tm = fixed[-1][0] + 1e-3
        fixed.append((tm, v))
    return track(t, fixed)
