"""A procedural rig: high-level controls over time -> SMPL-X poses `(T, 56, 3)`.

Vectorised over frames. Arms and legs are solved with analytic two-bone IK toward
wrist and ankle targets (elbows and knees bend toward a pole), so hands reach where a
behaviour asks and feet stay planted; the spine, neck and fingers are driven directly.
World frame: y up, ground at y = 0; body frame: x left, y up, z forward.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from marrs.rotations import axis_angle_to_matrix, matrix_to_axis_angle, rot_x, rot_y, rot_z
from marrs.skeleton import JOINT_INDEX, N_JOINTS, N_ROWS, PARENTS, TRANSL_ROW, Skeleton
from marrs.synth.curves import smoothstep
from marrs.synth.hands import finger_rotations

J = JOINT_INDEX
SIDES = ("left", "right")
SIGN = {"left": 1.0, "right": -1.0}


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-9)


def _frame(u: np.ndarray, n: np.ndarray, b: np.ndarray, a: np.ndarray) -> np.ndarray:
    """Rotation mapping rest bone direction b -> u and rest bend axis a -> n, (T, 3, 3)."""
    world = np.stack([u, n, np.cross(u, n)], -1)
    rest = np.stack([b, a, np.cross(b, a)], -1)
    return world @ rest.T


def _axis_rotation(axis: np.ndarray, angle: np.ndarray) -> np.ndarray:
    return axis_angle_to_matrix(angle[:, None] * axis[None, :])


@dataclass
class Controls:
    """Everything the rig reads, one row per frame (T = frames).

    Arms: the wrist target blends (weight `reach`) from `wrist_local`, a point relative to
    the shoulder in the chest frame, to `wrist_world`; the palm normal likewise. The head
    blends from `neck` angles to looking at `look_at` with weight `look`.
    """

    frames: int
    pelvis: np.ndarray = None  # (T, 3) world pelvis position [m]
    yaw: np.ndarray = None  # (T,) heading about world y [rad]; 0 faces +z
    pelvis_pitch: np.ndarray = None  # (T,) forward tilt of the pelvis [rad]
    spine: np.ndarray = None  # (T, 3) bend forward, lean left, twist left [rad], total
    neck: np.ndarray = None  # (T, 3) pitch down, roll left, yaw left [rad]
    look_at: np.ndarray = None  # (T, 3) world point
    look: np.ndarray = None  # (T,) weight of look_at over neck
    wrist_local: dict = field(default_factory=dict)  # side -> (T, 3) chest frame
    wrist_world: dict = field(default_factory=dict)  # side -> (T, 3)
    reach: dict = field(default_factory=dict)  # side -> (T,)
    palm_local: dict = field(default_factory=dict)  # side -> (T, 3) chest frame
    palm_world: dict = field(default_factory=dict)  # side -> (T, 3)
    elbow_pole: dict = field(default_factory=dict)  # side -> (T, 3) chest frame
    wrist_flex: dict = field(default_factory=dict)  # side -> (T,) [rad], + toward the palm
    ankle: dict = field(default_factory=dict)  # side -> (T, 3) world ankle position
    foot_yaw: dict = field(default_factory=dict)  # side -> (T,) [rad]
    hand: dict = field(default_factory=dict)  # side -> (T, 7) hand shape vectors
    shrug: dict = field(default_factory=dict)  # side -> (T,) collar raise [rad]


class Rig:
    def __init__(self, skeleton: Skeleton):
        self.skeleton = skeleton
        off = skeleton.offsets
        self.off = off
        self.scale = skeleton.scale
        self.arm = {s: (np.linalg.norm(off[J[f"{s}_elbow"]]), np.linalg.norm(off[J[f"{s}_wrist"]]))
                    for s in SIDES}
        self.leg = {s: (np.linalg.norm(off[J[f"{s}_knee"]]), np.linalg.norm(off[J[f"{s}_ankle"]]))
                    for s in SIDES}
        rest = skeleton.rest_positions()
        self.rest = rest
        # Ankle height above the sole when standing, and the standing pelvis height [m].
        self.ankle_height = float(rest[J["left_ankle"], 1] - skeleton.sole_height_below_pelvis())
        self.pelvis_height = skeleton.pelvis_standing_height()
        self.hip_width = float(rest[J["left_hip"], 0])

    # -- controls -----------------------------------------------------------------
    def neutral(self, frames: int, position: np.ndarray, yaw: float) -> Controls:
        """A person standing relaxed at `position` (x, z) facing `yaw`, arms hanging."""
        c = Controls(frames)
        c.yaw = np.full(frames, float(yaw))
        c.pelvis = np.zeros((frames, 3))
        c.pelvis[:, 0], c.pelvis[:, 2] = position[0], position[1]
        c.pelvis[:, 1] = self.pelvis_height - 0.015 * self.scale
        c.pelvis_pitch = np.zeros(frames)
        c.spine = np.zeros((frames, 3))
        c.neck = np.zeros((frames, 3))
        c.look_at = np.zeros((frames, 3))
        c.look = np.zeros(frames)
        l1, l2 = self.arm["left"]
        for s in SIDES:
            sg = SIGN[s]
            c.wrist_local[s] = np.tile([sg * 0.05 * self.scale, -(l1 + l2) * 0.95, 0.06 * self.scale],
                                       (frames, 1))
            c.wrist_world[s] = np.zeros((frames, 3))
            c.reach[s] = np.zeros(frames)
            c.palm_local[s] = np.tile([-sg, 0.0, 0.15], (frames, 1))  # palms face the thighs
            c.palm_world[s] = np.zeros((frames, 3))
            c.elbow_pole[s] = np.tile([sg * 0.45, -1.0, -0.7], (frames, 1))  # down, back, out
            c.wrist_flex[s] = np.zeros(frames)
            foot_body = np.array([sg * (self.hip_width + 0.01 * self.scale), 0.0, 0.0])
            ankle = np.array([position[0], self.ankle_height, position[1]]) + rot_y(yaw) @ foot_body
            c.ankle[s] = np.tile(ankle, (frames, 1))
            c.foot_yaw[s] = np.full(frames, float(yaw) + sg * 0.12)
            c.hand[s] = np.tile([0.25, 0.30, 0.35, 0.40, 0.20, 0.05, 0.2], (frames, 1))
            c.shrug[s] = np.zeros(frames)
        return c

    # -- solve --------------------------------------------------------------------
    def pose(self, c: Controls) -> np.ndarray:
        """The SMPL-X pose `(T, 56, 3)` float32 of the controls."""
        t = c.frames
        off = self.off
        local = np.tile(np.eye(3), (t, N_JOINTS, 1, 1))
        glob = np.zeros((t, N_JOINTS, 3, 3))
        pos = np.zeros((t, N_JOINTS, 3))

        def place(j: int) -> None:
            p = PARENTS[j]
            glob[:, j] = glob[:, p] @ local[:, j]
            pos[:, j] = pos[:, p] + glob[:, p] @ off[j]

        local[:, 0] = rot_y(c.yaw) @ rot_x(c.pelvis_pitch)
        glob[:, 0] = local[:, 0]
        pos[:, 0] = c.pelvis
        spine = rot_x(c.spine[:, 0] / 3) @ rot_z(-c.spine[:, 1] / 3) @ rot_y(c.spine[:, 2] / 3)
        for name in ("spine1", "spine2", "spine3"):
            local[:, J[name]] = spine
            place(J[name])

        # Head: blend direct neck angles with a look-at solved in the chest frame.
        place(J["neck"])
        neck_pos = pos[:, J["neck"]]
        d = np.einsum("tji,tj->ti", glob[:, J["spine3"]], c.look_at - neck_pos)
        look_yaw = np.clip(np.arctan2(d[:, 0], np.maximum(d[:, 2], 1e-3)), -1.2, 1.2)
        look_pitch = np.clip(-np.arctan2(d[:, 1] - 0.1 * self.scale, np.hypot(d[:, 0], d[:, 2])), -0.6, 0.7)
        w = c.look
        pitch = (1 - w) * c.neck[:, 0] + w * look_pitch
        yawh = (1 - w) * c.neck[:, 2] + w * look_yaw
        head = rot_y(yawh / 2) @ rot_x(pitch / 2) @ rot_z(-c.neck[:, 1] / 2)
        local[:, J["neck"]] = head
        glob[:, J["neck"]] = glob[:, J["spine3"]] @ head
        local[:, J["head"]] = head
        place(J["head"])
        for name in ("jaw", "left_eye", "right_eye"):
            place(J[name])

        for s in SIDES:
            self._arm(c, s, local, glob, pos, place)
            self._leg(c, s, local, glob, pos)

        pose = np.zeros((t, N_ROWS, 3))
        pose[:, :N_JOINTS] = matrix_to_axis_angle(local)
        for s in SIDES:
            for row, aa in finger_rotations(c.hand[s], s).items():
                pose[:, row] = aa
        pose[:, TRANSL_ROW] = c.pelvis
        return pose.astype(np.float32)

    def _arm(self, c: Controls, s: str, local, glob, pos, place) -> None:
        sg = SIGN[s]
        off = self.off
        col, sho, elb, wri = (J[f"{s}_{n}"] for n in ("collar", "shoulder", "elbow", "wrist"))
        local[:, col] = rot_z(sg * c.shrug[s])
        place(col)
        chest = glob[:, J["spine3"]]
        shoulder = pos[:, col] + glob[:, col] @ off[sho]
        w = c.reach[s][:, None]
        target = shoulder + _arc_blend(np.einsum("tij,tj->ti", chest, c.wrist_local[s]),
                                       c.wrist_world[s] - shoulder, w, chest[:, :, 2])
        pole = np.einsum("tij,tj->ti", chest, c.elbow_pole[s])
        l1, l2 = self.arm[s]
        b1, b2 = _unit(off[elb]), _unit(off[wri])
        outward = sg * chest[:, :, 0] - 0.5 * chest[:, :, 1]
        g1, g2 = _two_bone(shoulder, target, l1, l2, pole, b1, b2, np.array([0.0, 0.0, 1.0]), outward)
        # Palm: twist the forearm about its axis so the palm normal points as asked.
        palm = (1 - w) * np.einsum("tij,tj->ti", chest, c.palm_local[s]) + w * c.palm_world[s]
        axis = g2 @ b2
        p0 = g2 @ np.array([0.0, -1.0, 0.0])
        dp = _unit(palm - np.sum(palm * axis, -1, keepdims=True) * axis)
        phi = np.arctan2(np.sum(axis * np.cross(p0, dp), -1), np.sum(p0 * dp, -1))
        g2 = g2 @ _axis_rotation(b2, phi / 2)
        local[:, sho] = np.swapaxes(glob[:, col], 1, 2) @ g1
        local[:, elb] = np.swapaxes(g1, 1, 2) @ g2
        local[:, wri] = _axis_rotation(b2, phi / 2) @ rot_z(-sg * c.wrist_flex[s])
        glob[:, sho], pos[:, sho] = g1, shoulder
        place(elb)
        place(wri)

    def _leg(self, c: Controls, s: str, local, glob, pos) -> None:
        off = self.off
        hip, knee, ank, foot = (J[f"{s}_{n}"] for n in ("hip", "knee", "ankle", "foot"))
        hip_pos = pos[:, 0] + glob[:, 0] @ off[hip]
        forward = np.stack([np.sin(c.yaw), np.zeros_like(c.yaw), np.cos(c.yaw)], -1)
        l1, l2 = self.leg[s]
        b1, b2 = _unit(off[knee]), _unit(off[ank])
        up = np.broadcast_to([0.0, 1.0, 0.0], forward.shape)
        g1, g2 = _two_bone(hip_pos, c.ankle[s], l1, l2, forward, b1, b2, np.array([0.0, 0.0, -1.0]), up)
        local[:, hip] = np.swapaxes(glob[:, 0], 1, 2) @ g1
        local[:, knee] = np.swapaxes(g1, 1, 2) @ g2
        local[:, ank] = np.swapaxes(g2, 1, 2) @ rot_y(c.foot_yaw[s])
        local[:, foot] = np.eye(3)
        glob[:, hip], pos[:, hip] = g1, hip_pos


def _arc_blend(v0: np.ndarray, v1: np.ndarray, w: np.ndarray, front: np.ndarray) -> np.ndarray:
    """Blend two vectors from the shoulder by direction and length, the direction bowed
    toward `front` mid-way, so a reach sweeps in front of the body instead of cutting
    through the shoulder or flipping behind it; (T, 3)."""
    d0 = np.linalg.norm(v0, axis=-1, keepdims=True)
    d1 = np.linalg.norm(v1, axis=-1, keepdims=True)
    u0, u1 = v0 / np.maximum(d0, 1e-9), v1 / np.maximum(d1, 1e-9)
    direction = _unit((1 - w) * u0 + w * u1 + 2.0 * w * (1 - w) * front)
    return direction * ((1 - w) * d0 + w * d1)


def _two_bone(root, target, l1, l2, pole, b1, b2, flex, pole2):
    """World frames of two bones from `root` reaching `target`, bending toward `pole`.

    `b1`, `b2` are the bones' rest directions, `flex` the rest direction the second bone
    folds toward; `pole2` takes over where the limb points along `pole`. Targets out of reach are approached along the line to them.
    """
    v = target - root
    d = np.linalg.norm(v, axis=-1)
    u = v / np.maximum(d, 1e-9)[:, None]
    d = np.clip(d, 0.15 * (l1 + l2), 0.9995 * (l1 + l2))
    a = (l1 * l1 - l2 * l2 + d * d) / (2 * d)
    h = np.sqrt(np.maximum(l1 * l1 - a * a, 0.0))
    p = pole - np.sum(pole * u, -1, keepdims=True) * u
    # Where the limb points along its pole the bend plane is ill-defined: lean on the
    # second pole there so the elbow or knee never flips between frames.
    p2 = _unit(pole2 - np.sum(pole2 * u, -1, keepdims=True) * u)
    strength = np.linalg.norm(p, axis=-1, keepdims=True) / np.maximum(
        np.linalg.norm(pole, axis=-1, keepdims=True), 1e-9)
    keep = smoothstep(strength / 0.3)
    p = _unit(_unit(p) * keep + (1 - keep) * p2)
    elbow = root + a[:, None] * u + h[:, None] * p
    end = root + d[:, None] * u
    n = _unit(np.cross(p, u))
    u1 = _unit(elbow - root)
    u2 = _unit(end - elbow)
    a1 = _unit(np.cross(b1, flex))
    a2 = _unit(np.cross(b2, flex))
    return _frame(u1, n, b1, a1), _frame(u2, n, b2, a2)
