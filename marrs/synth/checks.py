"""Does the interaction really happen? One check per class, on poses alone.

Each check reads a clip's actor and reactor poses (and their skeletons, default if
unknown) and returns a `CheckResult`: whether the reaction does what the class demands
(hands meet in a handshake, the head leaves the punch path, a valid finger-guessing
shape, ...) and the figure it was judged on. The synthetic data is built to pass them;
evaluation uses them to score generated reactions.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import numpy as np

from marrs.kinematics import forward_kinematics
from marrs.skeleton import JOINT_INDEX as J
from marrs.skeleton import Skeleton

FPS = 30.0


class CheckResult(NamedTuple):
    passed: bool
    figure: float  # the measured quantity, units in `what`
    what: str


class Bodies(NamedTuple):
    a: np.ndarray  # actor joint positions (T, 55, 3)
    r: np.ndarray  # reactor joint positions (T, 55, 3)
    a_rot: np.ndarray  # (T, 55, 3, 3)
    r_rot: np.ndarray
    r_pose: np.ndarray  # (T, 56, 3)


def _palm(p: np.ndarray, side: str) -> np.ndarray:
    w, m = p[:, J[f"{side}_wrist"]], p[:, J[f"{side}_middle1"]]
    return w + 0.6 * (m - w)


def _longest_run(mask: np.ndarray) -> int:
    best = run = 0
    for v in mask:
        run = run + 1 if v else 0
        best = max(best, run)
    return best


def finger_curls(pose: np.ndarray, side: str) -> np.ndarray:
    """Curl per finger (index, middle, ring, pinky) [rad]: the sum of its joint angles, (T, 4)."""
    out = []
    for f in ("index", "middle", "ring", "pinky"):
        out.append(sum(np.linalg.norm(pose[:, J[f"{side}_{f}{k}"]], axis=-1) for k in (1, 2, 3)))
    return np.stack(out, -1)


def hand_shape(pose: np.ndarray, side: str) -> np.ndarray:
    """Per frame 'rock', 'paper', 'scissors' or '' from the finger curls, (T,)."""
    c = finger_curls(pose, side)
    bent, straight = c > 2.6, c < 0.8
    rock = bent.all(-1)
    paper = straight.all(-1)
    scissors = straight[:, 0] & straight[:, 1] & bent[:, 2] & bent[:, 3]
    out = np.full(len(c), "", dtype=object)
    out[rock], out[paper], out[scissors] = "rock", "paper", "scissors"
    return out


def _line_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    d = (b - a) / max(np.linalg.norm(b - a), 1e-9)
    v = p - a
    return np.linalg.norm(v - (v @ d)[:, None] * d, axis=-1)


def handshake(b: Bodies) -> CheckResult:
    d = np.linalg.norm(_palm(b.a, "right") - _palm(b.r, "right"), axis=-1)
    run = _longest_run(d < 0.08)
    return CheckResult(run >= 10, float(d.min()), "closest right palms [m]; needs >= 10 frames within 0.08")


def high_five(b: Bodies) -> CheckResult:
    best = min(np.linalg.norm(_palm(b.a, s) - _palm(b.r, q), axis=-1).min()
               for s in ("left", "right") for q in ("left", "right"))
    return CheckResult(best < 0.10, float(best), "closest palms [m]; needs < 0.10")


def hug(b: Bodies) -> CheckResult:
    chest = b.a[:, J["spine3"]]
    reach = np.maximum(np.linalg.norm(b.r[:, J["left_wrist"]] - chest, axis=-1),
                       np.linalg.norm(b.r[:, J["right_wrist"]] - chest, axis=-1))
    close = np.linalg.norm(b.a[:, 0, [0, 2]] - b.r[:, 0, [0, 2]], axis=-1)
    ok = (reach < 0.32) & (close < 0.55)
    return CheckResult(_longest_run(ok) >= 10, float(reach.min()),
                       "both reactor wrists around the actor's chest [m]; needs >= 10 frames within 0.32")


def punch(b: Bodies) -> CheckResult:
    fist = _palm(b.a, "right")
    sh = b.a[:, J["right_shoulder"]]
    head = b.r[:, J["head"]]
    # The moment of impact: the fist nearest to where the reactor's head started.
    k = int(np.argmin(np.linalg.norm(fist - head[0], axis=-1)))
    path0 = _line_distance(head[:1], sh[k], fist[k])[0]
    path_k = _line_distance(head[k:k + 1], sh[k], fist[k])[0]
    dodge = path_k - path0
    guard = min(np.linalg.norm(b.r[k, J[f"{s}_wrist"]] - head[k]) for s in ("left", "right"))
    ok = dodge > 0.10 or guard < 0.25
    return CheckResult(bool(ok), float(dodge), "head's move off the punch line at impact [m]; "
                       "needs > 0.10, or a guarding wrist within 0.25 of the head")


def _retreat(b: Bodies) -> float:
    """How far the reactor's pelvis moves away from the actor along their line [m]."""
    away = b.r[0, 0, [0, 2]] - b.a[0, 0, [0, 2]]
    away /= max(np.linalg.norm(away), 1e-9)
    return float(((b.r[:, 0, [0, 2]] - b.r[0, 0, [0, 2]]) @ away).max())


def push(b: Bodies) -> CheckResult:
    back = _retreat(b)
    chest = b.r[:, J["spine3"]]
    touch = min(np.linalg.norm(_palm(b.a, s) - chest, axis=-1).min() for s in ("left", "right"))
    return CheckResult(back > 0.12 and touch < 0.25, back,
                       "reactor's retreat [m]; needs > 0.12 with the actor's palm on its chest")


def kick(b: Bodies) -> CheckResult:
    back = _retreat(b)
    return CheckResult(back > 0.12, back, "reactor's retreat [m]; needs > 0.12")


def _gaze(rot: np.ndarray) -> np.ndarray:
    f = rot[:, J["head"]] @ np.array([0.0, 0.0, 1.0])
    return np.arctan2(f[:, 0], f[:, 2])


def point(b: Bodies) -> CheckResult:
    arm = _palm(b.a, "right") - b.a[:, J["right_shoulder"]]
    k = int(np.argmax(arm[:, 1] + np.linalg.norm(arm[:, [0, 2]], axis=-1)))
    tip = b.a[k, J["right_index3"]]
    ray = tip - b.a[k, J["right_index1"]]
    # Where the pointing ray passes nearest the reactor's far side: a spot 2.5 m along it.
    spot = tip + ray / max(np.linalg.norm(ray), 1e-9) * 2.5
    to_spot = spot - b.r[:, J["head"]]
    want = np.arctan2(to_spot[:, 0], to_spot[:, 2])
    gaze = _gaze(b.r_rot)
    err = np.abs((gaze - want + np.pi) % (2 * np.pi) - np.pi)
    turned = np.abs((gaze - gaze[0] + np.pi) % (2 * np.pi) - np.pi)
    ok = (err < np.radians(35)) & (turned > np.radians(20))
    return CheckResult(_longest_run(ok) >= 10, float(np.degrees(err.min())),
                       "reactor's gaze error to the pointed spot [deg]; needs >= 10 frames within 35")


def give(b: Bodies) -> CheckResult:
    best = min(np.linalg.norm(_palm(b.a, "right") - _palm(b.r, s), axis=-1).min() for s in ("left", "right"))
    return CheckResult(best < 0.12, float(best), "closest palms at the hand-over [m]; needs < 0.12")


def cheers(b: Bodies) -> CheckResult:
    d = np.linalg.norm(_palm(b.a, "right") - _palm(b.r, "right"), axis=-1).min()
    return CheckResult(d < 0.15, float(d), "closest cups (right palms) [m]; needs < 0.15")


def _runs(labels: np.ndarray) -> list[tuple[str, int]]:
    """(label, length) of each run of equal labels, in order."""
    out: list[tuple[str, int]] = []
    for v in labels:
        if out and out[-1][0] == v:
            out[-1] = (v, out[-1][1] + 1)
        else:
            out.append((v, 1))
    return out


def shown_shape(pose: np.ndarray, side: str = "right", min_frames: int = 8) -> str:
    """The shape a hand finally shows: the last rock/paper/scissors held >= min_frames
    (the fist pumped while counting comes before it), or ''."""
    held = [(s, n) for s, n in _runs(hand_shape(pose, side)) if s and n >= min_frames]
    return held[-1][0] if held else ""


def finger_guessing(b: Bodies) -> CheckResult:
    shape = shown_shape(b.r_pose)
    runs = [n for s, n in _runs(hand_shape(b.r_pose, "right")) if s == shape]
    return CheckResult(bool(shape), float(runs[-1] if runs else 0),
                       f"frames the reactor's right hand holds its final shape ({shape or 'none'}); needs >= 8")


def wave(b: Bodies) -> CheckResult:
    best = 0
    for s in ("left", "right"):
        up = b.r[:, J[f"{s}_wrist"], 1] > b.r[:, J[f"{s}_shoulder"], 1] + 0.05
        lat = np.diff(b.r[:, J[f"{s}_wrist"], [0, 2]], axis=0)
        lat = lat @ (b.r[0, J["left_shoulder"], [0, 2]] - b.r[0, J["right_shoulder"], [0, 2]])
        flips = int(np.sum(np.diff(np.sign(lat[up[1:]])) != 0))
        if _longest_run(up) >= 15:
            best = max(best, flips)
    return CheckResult(best >= 2, float(best), "direction changes of a raised hand; needs >= 2")


def bow(b: Bodies) -> CheckResult:
    spine = b.r[:, J["neck"]] - b.r[:, 0]
    tilt = np.degrees(np.arccos(np.clip(spine[:, 1] / np.linalg.norm(spine, axis=-1), -1, 1)))
    gain = float(tilt.max() - tilt[0])
    return CheckResult(gain > 12.0, gain, "reactor's forward tilt of the spine [deg]; needs > 12")


CHECKS: dict[str, Callable[[Bodies], CheckResult]] = {
    "punch": punch, "kick": kick, "push": push, "point": point, "hug": hug, "give": give,
    "handshake": handshake, "high_five": high_five, "cheers": cheers,
    "finger_guessing": finger_guessing, "wave": wave, "bow": bow,
}


def check(action: str, actor: np.ndarray, reactor: np.ndarray,
          actor_skeleton: Skeleton | None = None, reactor_skeleton: Skeleton | None = None) -> CheckResult:
    """Run the class's check on poses (T, 56, 3)."""
    if action not in CHECKS:
        raise KeyError(f"no check for action {action!r}; checks exist for: {', '.join(CHECKS)}")
    fa = forward_kinematics(actor, actor_skeleton)
    fr = forward_kinematics(reactor, reactor_skeleton)
    return CHECKS[action](Bodies(fa.positions, fr.positions, fa.rotations, fr.rotations, np.asarray(reactor)))
