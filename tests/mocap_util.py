"""What the mocap tests share: a project clip with every joint turned, rotation errors."""

import numpy as np

from marrs.data.regennet import list_keys, read_clip
from marrs.rotations import axis_angle_to_matrix, geodesic_angle

DEMO = "controller/data/demo_actor.h5"


def turned_clip(frames: int, seed: int, spread: float) -> np.ndarray:
    """The demo actor's first frames (T, 56, 3) with every joint (fingers, jaw and eyes
    too) given a random extra turn of about `spread` [rad] and a little per-frame wobble."""
    pose = read_clip(DEMO, list_keys(DEMO)[0]).actor[:frames].astype(np.float64)
    rng = np.random.default_rng(seed)
    pose[:, :55] += rng.normal(0.0, spread, (1, 55, 3)) + rng.normal(0.0, 0.05, (len(pose), 55, 3))
    return pose


def angle_error(a, b) -> np.ndarray:
    """Per frame and joint, the angle [rad] between the rotations of two pose arrays (the
    shorter's frames)."""
    n = min(len(a), len(b))
    return geodesic_angle(axis_angle_to_matrix(np.asarray(a[:n, :55], float)),
                          axis_angle_to_matrix(np.asarray(b[:n, :55], float)))
