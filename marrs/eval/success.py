"""Interaction success: the share of reactions that pass the per-class checks the
synthetic data is built to satisfy (marrs.synth.checks), judged on the same poses and
subject skeletons, with forward kinematics batched over all windows at once."""

from __future__ import annotations

import numpy as np

from marrs.eval.kinematics import Bodies
from marrs.synth.actions import BY_LABEL
from marrs.synth.checks import CHECKS
from marrs.synth.checks import Bodies as CheckBodies


def has_checks(labels: list[int]) -> bool:
    """Whether every label is a synthetic class with a check (real NTU data: not all)."""
    return all(int(c) in BY_LABEL and BY_LABEL[int(c)].name in CHECKS for c in labels)


def passed(actor: Bodies, reactor: Bodies, reactor_pose: np.ndarray, labels: np.ndarray) -> np.ndarray:
    """(B,) bool: did window i's reaction pass its class's check."""
    out = np.zeros(len(labels), dtype=bool)
    for i, c in enumerate(labels):
        b = CheckBodies(actor.positions[i], reactor.positions[i], actor.rotations[i],
                        reactor.rotations[i], reactor_pose[i])
        out[i] = CHECKS[BY_LABEL[int(c)].name](b).passed
    return out


def rates(ok: np.ndarray, labels: np.ndarray) -> dict[int, float]:
    return {int(c): float(ok[labels == c].mean()) for c in np.unique(labels)}
