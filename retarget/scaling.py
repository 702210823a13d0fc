"""Non-uniform scaling of the human to the robot's size and proportions.

The human skeleton is rescaled segment by segment, per axis of the segment's parent
frame, so that the scaled human's T-pose lands on the robot's calibration T-pose (its
zero pose, or the body map's `calibration` angles where the zero pose has the arms down)
at every mapped frame; each frame's orientation there is what the human joint's rest
orientation maps to: a small robot's short upper arm and long forearm, its narrow
shoulders and its head close above the hips are all honoured. What a per-axis scale
cannot absorb (an offset across a segment) is kept as a residual in the human joint's
frame. The pelvis' world position is scaled by the ratio of standing pelvis heights, so
a standing human maps to a standing robot and steps shrink with the legs.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import mujoco
import numpy as np

from marrs.rotations import axis_angle_to_matrix
from marrs.skeleton import JOINT_INDEX, N_JOINTS, PARENTS, TRANSL_ROW, Skeleton
from retarget.frames import positions_to_human, positions_to_mujoco, rotations_to_mujoco
from retarget.robots import Robot

MAX_SCALE = 3.0
# (upper arm joint, its child, the sign of a turn about the forward axis z that moves the
# arm out): left arm along +x, right along -x in the human canonical frame.
ARMS = ((JOINT_INDEX["left_shoulder"], JOINT_INDEX["left_elbow"], 1.0),
        (JOINT_INDEX["right_shoulder"], JOINT_INDEX["right_elbow"], -1.0))
MIN_SEGMENT = 0.005  # [m] below this a segment's axis is left at the overall ratio


@dataclass(frozen=True, eq=False)
class ScaledHuman:
    """The human scaled to a robot. `joints` are the human joints the robot needs."""

    skeleton: Skeleton  # scaled offsets, human canonical axes
    root_scale: float  # pelvis world position factor
    joints: tuple[int, ...]  # topologically ordered subset of 0..54 (ancestors closed)
    frame_joints: np.ndarray  # (F,) human joint of each body-map frame
    rotation_joints: np.ndarray  # (F,) human joint whose orientation each frame follows
    offsets: np.ndarray  # (F, 3) body-map position offsets [m], robot frame axes
    # (F, 3, 3) each frame's world orientation in the robot's calibration T-pose: what a
    # human joint's rest orientation (identity) maps to; None where all are identity.
    rotation_offsets: np.ndarray | None
    residuals: np.ndarray  # (F, 3) [m] in the human joint's frame (human axes)
    segment_ratio: np.ndarray  # (55,) length ratio of each scaled segment
    # [rad] a hanging upper arm is turned this far out from the body (about the chest's
    # forward axis), fading to 0 as the arm comes up to the horizontal: the body map's
    # `arm_abduction`, for robots whose hips stand out past their hanging hands.
    arm_abduction: float = 0.0

    def targets(self, pose: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Poses (..., 56, 3) -> frame targets in MuJoCo's world.

        Returns positions (..., F, 3) [m] and rotations (..., F, 3, 3).
        """
        pos, rot = self.fk(pose)
        fj = self.frame_joints
        p = pos[..., fj, :] + np.einsum("...fij,fj->...fi", rot[..., fj, :, :], self.residuals)
        r = rotations_to_mujoco(rot[..., self.rotation_joints, :, :])
        if self.rotation_offsets is not None:
            r = r @ self.rotation_offsets
        p = positions_to_mujoco(p)
        if self.offsets.any():
            p = p + np.einsum("...fij,fj->...fi", r, self.offsets)
        return p, r

    def fk(self, pose: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Scaled forward kinematics over the needed joints, human world.

        Returns positions (..., 55, 3) and rotations (..., 55, 3, 3); rows of joints the
        robot does not need are left at zero.
        """
        pose = np.asarray(pose, dtype=float)
        lead = pose.shape[:-2]
        idx = list(self.joints)
        local = np.zeros(lead + (N_JOINTS, 3, 3))
        local[..., idx, :, :] = axis_angle_to_matrix(pose[..., idx, :])
        if self.arm_abduction:
            self._abduct(local)
        rot = np.zeros(lead + (N_JOINTS, 3, 3))
        pos = np.zeros(lead + (N_JOINTS, 3))
        rot[..., 0, :, :] = local[..., 0, :, :]
        pos[..., 0, :] = pose[..., TRANSL_ROW, :] * self.root_scale
        # One batched product per tree depth instead of one per joint (the per-frame cost
        # is numpy call overhead, not arithmetic).
        for j, p, off in self._levels:
            rot[..., j, :, :] = rot[..., p, :, :] @ local[..., j, :, :]
            pos[..., j, :] = pos[..., p, :] + np.einsum("...jab,jb->...ja", rot[..., p, :, :], off)
        return pos, rot

    def _abduct(self, local: np.ndarray) -> None:
        """Turn each hanging upper arm out by up to `arm_abduction` (in place)."""
        for shoulder, elbow, sign in ARMS:
            if shoulder not in self.joints:
                continue
            r = local[..., shoulder, :, :]
            bone = self.skeleton.offsets[elbow]
            d = r @ (bone / np.linalg.norm(bone))  # the upper arm in the collar's frame
            a = sign * self.arm_abduction * np.clip(-d[..., 1], 0.0, 1.0)
            c, s = np.cos(a), np.sin(a)
            turn = np.zeros(a.shape + (3, 3))
            turn[..., 0, 0], turn[..., 0, 1], turn[..., 1, 0], turn[..., 1, 1] = c, -s, s, c
            turn[..., 2, 2] = 1.0
            local[..., shoulder, :, :] = turn @ r

    @cached_property
    def _levels(self) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
        """(joints, parents, offsets (k, 3)) of the needed joints, one entry per depth."""
        depth = {0: 0}
        for j in self.joints:
            if j:
                depth[j] = depth[PARENTS[j]] + 1
        out = []
        for d in range(1, max(depth.values()) + 1):
            js = np.array([j for j in self.joints if j and depth[j] == d], dtype=int)
            out.append((js, np.array([PARENTS[j] for j in js]), self.skeleton.offsets[js]))
        return out

    def targets_from_positions(self, positions: np.ndarray) -> np.ndarray:
        """Human joint positions (..., 55, 3) -> frame target positions, MuJoCo world.

        Without joint orientations each segment is scaled by its length ratio only and
        residuals are dropped; orientation targets are then unavailable.
        """
        positions = np.asarray(positions, dtype=float)
        out = np.zeros_like(positions)
        out[..., 0, :] = positions[..., 0, :] * self.root_scale
        for j in self.joints:
            if j == 0:
                continue
            p = PARENTS[j]
            out[..., j, :] = out[..., p, :] + self.segment_ratio[j] * (
                positions[..., j, :] - positions[..., p, :])
        return positions_to_mujoco(out[..., self.frame_joints, :])


def frame_poses_at_calibration(robot: Robot) -> tuple[np.ndarray, np.ndarray, mujoco.MjData]:
    """World positions (F, 3) and orientations (F, 3, 3) of the body-map frames with the
    robot in its calibration T-pose (`Robot.q_calibration`; qpos0 where the zero pose is
    one), and the MjData there."""
    m = robot.model
    d = mujoco.MjData(m)
    d.qpos[:] = robot.q_calibration
    mujoco.mj_kinematics(m, d)
    pos, rot = [], []
    for f in robot.body_map.frames:
        x = d.body(f.frame) if f.type == "body" else d.site(f.frame)
        pos.append(x.xpos.copy())
        rot.append(x.xmat.reshape(3, 3).copy())
    return np.array(pos), np.array(rot), d


def _sole_height(robot: Robot, d: mujoco.MjData) -> float:
    """Lowest point of the foot geoms in the calibration pose [m] (bounding boxes)."""
    m = robot.model
    low = []
    for g in robot.body_map.feet:
        gid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, g)
        # Half-extent along world z of the geom's bounding box.
        half = np.abs(d.geom_xmat[gid].reshape(3, 3)) @ m.geom_aabb[gid, 3:]
        low.append(d.geom_xpos[gid, 2] - half[2])
    return float(min(low)) if low else 0.0


def needed_joints(human_joints: set[int]) -> tuple[int, ...]:
    """Ancestor closure of `human_joints`, in topological (index) order."""
    need = set()
    for j in human_joints:
        while j >= 0 and j not in need:
            need.add(j)
            j = PARENTS[j]
    return tuple(sorted(need))


def scale_human(robot: Robot, skeleton: Skeleton | None = None,
                extra_joints: tuple[int, ...] = ()) -> ScaledHuman:
    """Calibrate per-segment, per-axis scales of `skeleton` to `robot` (see module doc)."""
    skeleton = skeleton or Skeleton.default()
    frames = robot.body_map.frames
    frame_joints = np.array([JOINT_INDEX[f.human] for f in frames])
    robot_pos, robot_rot, d = frame_poses_at_calibration(robot)
    root_f = next(i for i, f in enumerate(frames) if f.human == "pelvis")
    # Robot frame positions relative to the root frame, in human axes.
    w = positions_to_human(robot_pos - robot_pos[root_f])
    off = skeleton.offsets
    ratio = robot.height / skeleton.height
    scale = np.full((N_JOINTS, 3), ratio)
    assigned = np.zeros(N_JOINTS, dtype=bool)
    assigned[0] = True
    robot_at = {0: w[root_f]}  # human joint -> robot T-pose position of its frame
    for fi in np.argsort(frame_joints, kind="stable"):
        h = int(frame_joints[fi])
        if h in robot_at:
            continue
        path, a = [], h
        while a not in robot_at:
            path.append(a)
            a = PARENTS[a]
        target = w[fi] - robot_at[a]
        done = sum((scale[j] * off[j] for j in path if assigned[j]), np.zeros(3))
        free = [j for j in path if not assigned[j]]
        v = sum((off[j] for j in free), np.zeros(3))
        s = np.full(3, ratio)
        big = np.abs(v) > MIN_SEGMENT * skeleton.height / 1.7
        s[big] = np.clip((target - done)[big] / v[big], 0.0, MAX_SCALE)
        for j in free:
            scale[j] = s
            assigned[j] = True
        robot_at[h] = w[fi]
    scaled = Skeleton(offsets=off * scale)
    rest = scaled.rest_positions()
    residuals = w - rest[frame_joints]
    # Residual of every frame in its own human joint's T-pose frame (identity at rest),
    # measured from the robot root frame, which sits on the scaled pelvis.
    residuals = residuals - (w[root_f] - rest[0])
    robot_root_height = robot_pos[root_f, 2] - _sole_height(robot, d)
    root_scale = robot_root_height / skeleton.pelvis_standing_height()
    with np.errstate(invalid="ignore", divide="ignore"):
        seg = np.linalg.norm(scaled.offsets, axis=1) / np.linalg.norm(off, axis=1)
    seg = np.where(np.isfinite(seg), seg, ratio)
    rotation_joints = np.array([JOINT_INDEX[f.rotation_from] for f in frames])
    joints = needed_joints(set(frame_joints.tolist()) | set(rotation_joints.tolist())
                           | set(extra_joints))
    return ScaledHuman(skeleton=scaled, root_scale=float(root_scale), joints=joints,
                       frame_joints=frame_joints, rotation_joints=rotation_joints,
                       offsets=np.array([f.position_offset for f in frames]),
                       rotation_offsets=(None if np.allclose(robot_rot, np.eye(3), atol=1e-9)
                                         else robot_rot),
                       residuals=residuals, segment_ratio=seg,
                       arm_abduction=robot.body_map.arm_abduction)
