"""Subjects, and the stage two people interact on: placement, stepping, reaching, looking.

A `Person` wraps a rig and its controls with the verbs interactions are written in;
every verb takes times in seconds and world points in metres (y up).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from marrs.kinematics import forward_kinematics
from marrs.rotations import rot_y
from marrs.skeleton import JOINT_INDEX, Skeleton
from marrs.synth.curves import pulse, ramp, sway, times
from marrs.synth.hands import blend
from marrs.synth.rig import SIDES, Rig

J = JOINT_INDEX


@dataclass(frozen=True)
class Subject:
    """A performer: body size and proportions, tempo and movement style."""

    id: int
    height: float  # [m]
    legs: float
    arms: float
    shoulders: float
    tempo: float  # > 1 moves faster
    sway: float  # idle sway amplitude [rad]
    posture: float  # forward lean of the spine [rad]
    energy: float  # amplitude of expressive motion, ~1

    def skeleton(self) -> Skeleton:
        return Skeleton.default(self.height, {"legs": self.legs, "arms": self.arms,
                                              "shoulders": self.shoulders})

    @staticmethod
    def sample(sid: int, rng: np.random.Generator) -> Subject:
        return Subject(
            id=sid, height=float(rng.uniform(1.52, 1.92)), legs=float(rng.uniform(0.94, 1.06)),
            arms=float(rng.uniform(0.94, 1.06)), shoulders=float(rng.uniform(0.9, 1.1)),
            tempo=float(rng.uniform(0.8, 1.25)), sway=float(rng.uniform(0.01, 0.04)),
            posture=float(rng.uniform(-0.03, 0.08)), energy=float(rng.uniform(0.8, 1.2)))


def palm_point(positions: np.ndarray, side: str) -> np.ndarray:
    """Centre of the palm from FK positions (..., 55, 3): 60% of the way wrist -> middle1."""
    w, m = positions[..., J[f"{side}_wrist"], :], positions[..., J[f"{side}_middle1"], :]
    return w + 0.6 * (m - w)


class Person:
    def __init__(self, subject: Subject, frames: int, position, yaw: float,
                 rng: np.random.Generator, t: np.ndarray | None = None):
        """`t` [s] replaces the frame times 0, 1/fps, ... (len(t) frames): a session plays
        a script forward and back by handing it warped times."""
        self.subject = subject
        self.skeleton = subject.skeleton()
        self.rig = Rig(self.skeleton)
        self.t = times(frames) if t is None else np.asarray(t, dtype=np.float64)
        frames = len(self.t)
        self.origin = np.array([position[0], 0.0, position[1]], dtype=np.float64)
        self.yaw0 = float(yaw)
        self.c = self.rig.neutral(frames, np.asarray(position, dtype=np.float64), yaw)
        self.scale = self.skeleton.scale
        self.palm_target: dict[str, np.ndarray] = {}
        self._idle(rng)

    # -- geometry -----------------------------------------------------------------
    @property
    def forward(self) -> np.ndarray:
        return rot_y(self.yaw0) @ np.array([0.0, 0.0, 1.0])

    def world(self, body_xyz) -> np.ndarray:
        """A point given in this person's initial body frame (origin on the ground)."""
        return self.origin + rot_y(self.yaw0) @ np.asarray(body_xyz, dtype=np.float64)

    def body(self, world_xyz) -> np.ndarray:
        return rot_y(self.yaw0).T @ (np.asarray(world_xyz) - self.origin)

    def s(self, seconds: float) -> float:
        """A duration scaled by the subject's tempo [s]."""
        return seconds / self.subject.tempo

    # -- verbs ----------------------------------------------------------------------
    def _idle(self, rng: np.random.Generator) -> None:
        sub, c, t = self.subject, self.c, self.t
        c.spine += sway(t, rng, sub.sway, 3) * np.array([1.0, 1.0, 0.6])
        c.spine[:, 0] += sub.posture
        c.neck += sway(t, rng, sub.sway * 1.5, 3)
        self.sway_xz = sway(t, rng, 0.01 * self.scale, 2)  # the pelvis's idle drift [m]
        c.pelvis[:, [0, 2]] += self.sway_xz
        for side in SIDES:
            c.wrist_local[side] += sway(t, rng, 0.02 * self.scale, 3)

    def reach(self, side: str, target: np.ndarray, weight: np.ndarray,
              palm: np.ndarray | None = None, pole=None) -> None:
        """Bring the palm centre to `target` ((3,) or (T, 3)) with blend weight (T,);
        `palm` is the wanted palm normal, `pole` the elbow direction (chest frame)."""
        n = len(self.t)
        self.palm_target[side] = np.broadcast_to(np.asarray(target, dtype=np.float64), (n, 3)).copy()
        self.c.reach[side] = np.asarray(weight, dtype=np.float64)
        if palm is not None:
            self.c.palm_world[side] = np.broadcast_to(np.asarray(palm, dtype=np.float64), (n, 3)).copy()
        if pole is not None:
            self.c.elbow_pole[side] = np.broadcast_to(np.asarray(pole, dtype=np.float64), (n, 3)).copy()

    def arm_local(self, side: str, offset_body, weight: np.ndarray) -> None:
        """Move the wrist relative to its hanging place, in the chest frame (x left)."""
        self.c.wrist_local[side] = self.c.wrist_local[side] + weight[:, None] * np.asarray(offset_body)

    def hand(self, side: str, keys: list[tuple[float, str]], transition: float = 0.25) -> None:
        self.c.hand[side] = blend(self.t, keys, transition)

    def look(self, target: np.ndarray, weight: np.ndarray) -> None:
        self.c.look_at = np.broadcast_to(np.asarray(target, dtype=np.float64), (len(self.t), 3)).copy()
        self.c.look = np.maximum(self.c.look, weight)

    def step(self, start: float, delta_body, duration: float = 0.5, turn: float = 0.0,
             lead: str = "right", lift: float = 0.08) -> None:
        """Shift the whole body by `delta_body` (x, z) in its initial frame, one foot then
        the other, each lifted in an arc; the pelvis moves with the weight shift."""
        delta = rot_y(self.yaw0) @ np.array([delta_body[0], 0.0, delta_body[1]], dtype=np.float64)
        t, c = self.t, self.c
        w = ramp(t, start, duration)
        c.pelvis += w[:, None] * delta
        c.yaw = c.yaw + turn * w
        order = (lead, "left" if lead == "right" else "right")
        for k, side in enumerate(order):
            t0 = start + k * duration * 0.45
            wf = ramp(t, t0, duration * 0.55)
            c.ankle[side] = c.ankle[side] + wf[:, None] * delta
            c.ankle[side][:, 1] += lift * self.scale * np.sin(np.pi * np.clip(
                (t - t0) / (duration * 0.55), 0.0, 1.0)) ** 2
            c.foot_yaw[side] = c.foot_yaw[side] + turn * wf
        if abs(turn) > 0:
            # Feet rotate about the pelvis with the turn.
            for side in SIDES:
                rel = c.ankle[side] - c.pelvis
                ang = turn * ramp(t, start, duration)
                ca, sa = np.cos(ang), np.sin(ang)
                x, z = rel[:, 0] * ca + rel[:, 2] * sa, -rel[:, 0] * sa + rel[:, 2] * ca
                c.ankle[side][:, 0] = c.pelvis[:, 0] + x
                c.ankle[side][:, 2] = c.pelvis[:, 2] + z

    def crouch(self, depth: np.ndarray) -> None:
        """Lower the pelvis by depth (T,) [m] with feet planted (the knees bend)."""
        self.c.pelvis[:, 1] -= depth

    def bend(self, forward: np.ndarray, lean: np.ndarray | float = 0.0,
             twist: np.ndarray | float = 0.0, hips: float = 0.5) -> None:
        """Bend the upper body; `hips` is the share taken by the pelvis."""
        self.c.pelvis_pitch = self.c.pelvis_pitch + hips * forward
        self.c.spine[:, 0] += (1 - hips) * forward
        self.c.spine[:, 1] += lean
        self.c.spine[:, 2] += twist
        # Hips pitching forward move the pelvis back over the feet.
        self.c.pelvis[:, [0, 2]] -= (0.12 * self.scale * np.sin(hips * forward))[:, None] * self.forward[[0, 2]]

    # -- solve ----------------------------------------------------------------------
    def pose(self) -> np.ndarray:
        """The pose (T, 56, 3); palm targets met by offsetting the wrist targets once."""
        for side, target in self.palm_target.items():
            self.c.wrist_world[side] = target.copy()
        pose = self.rig.pose(self.c)
        if self.palm_target:
            pos = forward_kinematics(pose, self.skeleton).positions
            for side, target in self.palm_target.items():
                # The palm sits at a near-constant offset from the wrist for a given hand
                # orientation: aim the wrist that far short of the palm target.
                self.c.wrist_world[side] = target - (palm_point(pos, side) - pos[:, J[f"{side}_wrist"]])
            pose = self.rig.pose(self.c)
        return pose

    def positions(self, pose: np.ndarray) -> np.ndarray:
        return forward_kinematics(pose, self.skeleton).positions


def oscillate(t: np.ndarray, start: float, duration: float, freq: float, amplitude: float) -> np.ndarray:
    """A sine of `freq` [Hz] faded in and out over [start, start + duration] [s]."""
    env = pulse(t, start, min(0.2, duration / 4), max(duration - 0.4, 0.0), min(0.2, duration / 4))
    return amplitude * env * np.sin(2 * np.pi * freq * (t - start))


class Stage:
    """Two people facing each other at `distance` [m]; the reactor stands off the actor's
    forward axis by `angle` [rad] and turns toward the actor up to `facing` [rad]."""

    MAX_FRAMES = 150

    def __init__(self, rng: np.random.Generator, actor: Subject, reactor: Subject,
                 distance: float, angle: float, facing: float, delay: float):
        self.rng = rng
        yaw_a = float(rng.uniform(-0.35, 0.35))
        self.A = Person(actor, self.MAX_FRAMES, (0.0, 0.0), yaw_a, rng)
        d = np.array([np.sin(yaw_a + angle), np.cos(yaw_a + angle)]) * distance
        self.R = Person(reactor, self.MAX_FRAMES, (d[0], d[1]), yaw_a + angle + np.pi + facing, rng)
        self._cast(delay)
        self.distance = float(distance)

    @classmethod
    def of(cls, rng: np.random.Generator, A: Person, R: Person, delay: float) -> Stage:
        """A stage for two people already placed (a session's): same times, any spot."""
        st = cls.__new__(cls)
        st.rng, st.A, st.R = rng, A, R
        st._cast(delay)
        return st

    def _cast(self, delay: float) -> None:
        self.t = self.A.t
        self.delay = float(delay)  # the reactor's reaction time [s]
        self.distance = float(np.linalg.norm(self.R.origin - self.A.origin))
        self._actor: tuple[np.ndarray, np.ndarray] | None = None

    def actor(self) -> tuple[np.ndarray, np.ndarray]:
        """The actor's pose and FK positions, fixed once asked for: script the actor first."""
        if self._actor is None:
            pose = self.A.pose()
            self._actor = (pose, self.A.positions(pose))
        return self._actor

    def between(self, frac: float = 0.5, height: float = 1.0, lateral: float = 0.0) -> np.ndarray:
        """A world point on the line between the two pelvises (frac 0 = actor), at
        `height` [m] above the ground, shifted `lateral` [m] to the actor's left."""
        a, r = self.A.origin, self.R.origin
        p = a + frac * (r - a)
        left = np.cross(np.array([0.0, 1.0, 0.0]), (r - a) / np.linalg.norm(r - a))
        return p + left * lateral + np.array([0.0, height, 0.0])
