"""APE and AVE (paper Table 6): position and velocity errors of joints against the
ground-truth reactor, through forward kinematics, for the hands and the root [m].

- APE: mean L2 distance of joint positions [m].
- AVE: mean L2 distance of joint velocities (frame differences x fps) [m/s].
- AVE-var (also reported, in JSON): Language2Pose's "average variance error", the L2
  norm of the difference of per-axis position variances over time [m^2], which some
  works mean by AVE.
Hands = the 30 finger joints, root = the pelvis, both in world coordinates.
"""

from __future__ import annotations

import numpy as np

from marrs.skeleton import HAND_JOINTS

GROUPS = {"hands": list(HAND_JOINTS), "root": [0]}


def joint_errors(generated: np.ndarray, truth: np.ndarray, fps: float = 30.0) -> dict[str, float]:
    """Errors of joint positions (B, T, 55, 3) [m] per group; keys ape_/ave_/avevar_<group>."""
    if generated.shape != truth.shape:
        raise ValueError(f"generated {generated.shape} and ground truth {truth.shape} differ in shape")
    out = {}
    for g, idx in GROUPS.items():
        a, b = generated[:, :, idx], truth[:, :, idx]
        out[f"ape_{g}"] = float(np.linalg.norm(a - b, axis=-1).mean())
        va, vb = np.diff(a, axis=1) * fps, np.diff(b, axis=1) * fps
        out[f"ave_{g}"] = float(np.linalg.norm(va - vb, axis=-1).mean())
        out[f"avevar_{g}"] = float(np.linalg.norm(a.var(axis=1) - b.var(axis=1), axis=-1).mean())
    return out
