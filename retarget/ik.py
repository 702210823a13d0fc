"""Per-frame differential IK with mink: frame tasks on the mapped robot frames, a posture
task, configuration and velocity limits, optional self-collision avoidance.

Warm-started: the configuration persists between frames, so each frame needs only a few
QP iterations. The velocity limit is split over the iterations of a frame, so it bounds
the joint speed per motion frame.
"""

from __future__ import annotations

import contextlib
import time
from dataclasses import dataclass

import mink
import mujoco
import numpy as np

from retarget.balance import BalanceConfig, Balancer
from retarget.collision import CompactCollisionLimit
from retarget.errors import RetargetError
from retarget.robots import Robot


@dataclass(frozen=True)
class IKConfig:
    iterations: int = 1  # QP solves per motion frame (warm-started, one is enough: docs)
    first_iterations: int = 30  # on the first frame after a reset, without velocity limit
    solver: str = "daqp"
    damping: float = 1e-3  # Levenberg-Marquardt damping on every dof
    lm_damping: float = 0.5  # per frame task, keeps unreachable targets well-posed
    # Self-collision avoidance on the body map's geom pairs; None: the robot's default
    # (body_map.json "collision_avoidance", "collision_distance").
    collision_avoidance: bool | None = None
    min_collision_distance: float | None = None  # [m]
    collision_detection_distance: float = 0.05  # [m] pairs closer than this are constrained
    collision_gain: float = 0.85  # fraction of a pair's gap it may close per QP step
    # Balance (retarget/balance.py): None = free legs, the root wherever the pelvis goes
    # (pinned simulation); "follow" = balanced whole body; "stand" = fixed stance.
    legs: str | None = None
    balance: BalanceConfig = BalanceConfig()


DYNAMIC_SLACK = (0.01, 0.03)  # [robot heights] see IKSolver._solve_once
HELD_VELOCITY = 1e-6  # [rad/s] velocity limit of a joint the solver must not move
HELD_COST = 1e3  # damping of a held joint's motion per frame (frame tasks weigh 0.1 .. 4)
FIRST_STEP = 0.1  # [rad] per QP on the first frame, with collision avoidance
# A frame whose step leaves the CoM limit's rows more than this [m] behind gets one
# corrective QP, which may move the joints up to CORRECTION of a frame's velocity limit.
COM_TOLERANCE = 0.002
CORRECTION = 0.25


class _Configuration(mink.Configuration):
    def check_limits(self, tol: float = 1e-6, safety_break: bool = True) -> None:
        """Nothing: mink's solve_ik calls this on every QP to log joints out of range (a
        Python loop, ~5 % of an OP3 frame), and IKSolver.solve clips each frame's pose
        to the ranges itself."""


class IKSolver:
    """Holds the mink problem for one robot; `solve` moves the configuration in place."""

    def __init__(self, robot: Robot, config: IKConfig | None = None):
        self.robot = robot
        self.solve_seconds: float | None = None  # [s] the last solve()
        self.config = config or IKConfig()
        if self.config.iterations < 1:
            raise RetargetError(f"IK iterations must be >= 1, got {self.config.iterations}")
        model = robot.model
        bmap = robot.body_map
        self.configuration = _Configuration(model)
        self.frame_tasks = [
            mink.FrameTask(f.frame, f.type, position_cost=f.position_weight,
                           orientation_cost=f.rotation_weight, lm_damping=self.config.lm_damping)
            for f in bmap.frames
        ]
        self.balancer = (Balancer(robot, self.config.legs, self.config.balance)
                         if self.config.legs is not None else None)
        cost = np.full(model.nv, bmap.posture_cost)
        if self.balancer is not None:
            # Legs near the standing pose: a position servo holds a straight leg with
            # little torque, a crouch sags under the robot's weight (docs/retarget.md).
            legs = [robot.dof_index[robot.joint_index(j)] for j in self.balancer.leg_joints]
            cost[legs] = max(self.config.balance.leg_posture, bmap.posture_cost)
        self.posture = mink.PostureTask(model, cost=cost)
        rest = model.qpos0.copy()
        if self.balancer is not None:
            rest[self.balancer.leg_qpos] = robot.q_calibration[self.balancer.leg_qpos]
        self.posture.set_target(rest)
        skip = self.balancer.skip_frames() if self.balancer else set()
        self.tasks = [*(t for i, t in enumerate(self.frame_tasks) if i not in skip),
                      self.posture]
        self._base_tasks = list(self.tasks)
        # With collision avoidance the fingers are held where the hand mapping puts them
        # (`hold`), so the solver sees the hand's real shape and cannot dodge a contact by
        # opening a finger that is then overwritten; it has to move the arm.
        avoid = self.config.collision_avoidance
        avoid = bmap.collision_avoidance if avoid is None else avoid
        avoid = bool(avoid and bmap.collision_pairs)
        min_dist = self.config.min_collision_distance
        self.min_collision_distance = bmap.collision_distance if min_dist is None else min_dist
        held = {f.joint for f in bmap.fingers} if avoid else set()
        # Per frame the held joints' motion is damped hard in the objective (HELD_COST)
        # rather than bounded by the velocity limit: fourteen near-zero bounds in the
        # active set made every G1 QP about a quarter slower (docs/retarget.md).
        vmax = {j: bmap.velocity_limit for j in robot.joint_names}
        self.limits: list[mink.Limit] = [
            mink.ConfigurationLimit(model),
            mink.VelocityLimit(model, vmax),
        ]
        if held:
            cost = np.zeros(model.nv)
            cost[[model.jnt_dofadr[model.joint(j).id] for j in held]] = HELD_COST
            self.tasks.append(mink.DampingTask(model, cost))
            self._base_tasks = list(self.tasks)  # the balancer's per-frame task list too
        self.holds_fingers = bool(held)
        # The first frame goes without the frame rate's velocity limit, but held joints
        # stay held and, with collision avoidance, no joint moves more than
        # FIRST_STEP per QP: the collision limit is a linearisation and only a small
        # step keeps a limb swinging down from the T-pose out of the body.
        first_v = {j: HELD_VELOCITY for j in held}
        if avoid:
            first_v |= {j: FIRST_STEP * self.config.first_iterations * 30.0
                        for j in robot.joint_names if j not in held}
        self._first_limits = self.limits[:1] + (
            [mink.VelocityLimit(model, first_v)] if first_v else [])
        self._held: tuple[np.ndarray, np.ndarray] | None = None
        self.collision_limit: mink.CollisionAvoidanceLimit | None = None
        self.collision_fallbacks = 0  # QPs where the collision limit had to be relaxed
        if avoid:
            pairs = [(list(a), list(b)) for a, b in bmap.collision_pairs]
            self.collision_limit = CompactCollisionLimit(
                model, geom_pairs=pairs,
                gain=self.config.collision_gain,
                minimum_distance_from_collisions=self.min_collision_distance,
                collision_detection_distance=self.config.collision_detection_distance)
            self.limits.append(self.collision_limit)
            self._first_limits.append(self.collision_limit)
        self.balance_fallbacks = 0  # QPs where the CoM limit had to be relaxed
        self.dynamic_fallbacks = 0  # QPs that met it only loosened (see _solve_once)
        self.corrections = 0  # frames given a corrective QP for the CoM limit (see solve)
        if self.balancer is not None:
            self.limits.append(self.balancer.com_limit)
            self._first_limits.append(self.balancer.com_limit)
            if self.balancer.legs == "stand":
                # The stance's legs do not move after the first frame (which solves it).
                self.limits.append(mink.VelocityLimit(
                    model, {j: HELD_VELOCITY for j in self.balancer.leg_joints}))
        self._lo = robot.joint_limits[:, 0]
        self._hi = robot.joint_limits[:, 1]
        # The frame that follows the human pelvis on the root body: its target places the
        # free joint directly on the first frame of a stream.
        self._root_task = next((i for i, f in enumerate(bmap.frames)
                                if f.human == "pelvis" and f.type == "body"
                                and f.frame == bmap.root), None)
        self.reset()

    def reset(self, q: np.ndarray | None = None) -> None:
        """Start again from `q` (nq,) or the model's qpos0."""
        q = self.robot.model.qpos0 if q is None else np.asarray(q, dtype=float)
        self.configuration.update(q.copy())
        self._pending: tuple[np.ndarray, np.ndarray | None] | None = None
        if self.balancer is not None:
            self.balancer.reset()

    def hold(self, qpos_index: np.ndarray, values: np.ndarray) -> None:
        """Put these joints (qpos indices) at `values` before the next solve."""
        self._held = (np.asarray(qpos_index), np.asarray(values, dtype=float))

    @property
    def q(self) -> np.ndarray:
        return self.configuration.q.copy()

    def set_targets(self, positions: np.ndarray, rotations: np.ndarray | None) -> None:
        """Targets (F, 3) [m] and (F, 3, 3) in MuJoCo's world, in body-map frame order.

        Without rotations a frame keeps its current orientation as target. With a
        balancer the feet's and pelvis' targets are rewritten in `solve` first.
        """
        if self.balancer is not None:
            self._pending = (np.array(positions, dtype=float),
                             None if rotations is None else np.array(rotations, dtype=float))
            return
        self._assign_targets(positions, rotations)

    def _assign_targets(self, positions: np.ndarray, rotations: np.ndarray | None) -> None:
        t = np.empty((len(self.frame_tasks), 7))  # fresh each frame: the tasks keep views
        t[:, 4:] = positions
        for i, task in enumerate(self.frame_tasks):
            if rotations is not None:
                mujoco.mju_mat2Quat(t[i, :4], rotations[i].reshape(9))
            else:
                f = self.robot.body_map.frames[i]
                t[i, :4] = self.configuration.get_transform_frame_to_world(
                    f.frame, f.type).wxyz_xyz[:4]
            # Assigned, not set_target(): that would copy the SE3 once more per task.
            task.transform_target_to_world = mink.SE3(wxyz_xyz=t[i])

    def solve(self, frame_dt: float, first: bool = False) -> np.ndarray:
        """Iterate towards the targets for one motion frame of `frame_dt` [s]; returns q.

        `first`: converge from wherever the configuration is (the first frame of a
        stream), with more iterations and without the velocity limit, so the result does
        not depend on how far the first pose is from the robot's zero pose.
        `solve_seconds` is then how long this call took [s] (the retarget bench reads it).
        """
        t0 = time.perf_counter()
        cfg = self.configuration
        if self._held is not None:
            q0 = cfg.data.qpos.copy()
            q0[self._held[0]] = self._held[1]
            cfg.update(q0)
            self._held = None
        if self._pending is not None:
            pos, rot = self._pending
            self._pending = None
            extra = self.balancer.update(pos, rot, cfg, first, frame_dt)
            held = {id(self.frame_tasks[i]) for i in self.balancer.held_frames}
            self.tasks = [t for t in self._base_tasks if id(t) not in held] + extra
            self._assign_targets(pos, rot)
        if first and self._root_task is not None:
            # Start the root at its target: a subject facing away from the robot's zero
            # heading (a reactor facing the actor) otherwise makes the solver turn the
            # whole body half a turn through the joints, and it settles in a contortion.
            t = self.frame_tasks[self._root_task].transform_target_to_world
            if t is not None:
                q0 = cfg.data.qpos.copy()
                q0[0:3] = t.translation()
                q0[3:7] = t.rotation().wxyz
                cfg.update(q0)
        if first and self.balancer is not None and self.balancer.legs == "stand":
            self.balancer.place_stance(cfg)
        # Converge on the first frame from the zero pose without the frame-rate velocity
        # limit (see _first_limits: with collision avoidance, in steps of FIRST_STEP).
        n, limits = ((self.config.first_iterations, self._first_limits) if first
                     else (self.config.iterations, self.limits))
        dt = frame_dt / n
        q, idx = cfg.data.qpos, self.robot.qpos_index
        fallbacks = self.dynamic_fallbacks + self.balance_fallbacks
        for k in range(n):
            mujoco.mj_integratePos(cfg.model, q, self._solve_once(limits, dt), dt)
            if k == n - 1:
                # The QP keeps joints inside their ranges up to integration round-off;
                # make it exact before the one forward kinematics of the new pose.
                q[idx] = np.clip(q[idx], self._lo, self._hi)
            cfg.update()
        if (self.balancer is not None and not first
                and self.dynamic_fallbacks + self.balance_fallbacks == fallbacks
                and self.balancer.com_limit.excess(cfg) > COM_TOLERANCE):
            # The CoM limit is linear in the step, and a fast arm's step curves away from
            # it: the CoM lands millimetres off, its capture point (c + c' / omega) nine
            # times that, and frame by frame it walks out to a sole's edge. One QP more,
            # from where the step landed, puts it back (docs/retarget.md).
            self.corrections += 1
            step = CORRECTION * frame_dt
            mujoco.mj_integratePos(cfg.model, q, self._solve_once(limits, step), step)
            q[idx] = np.clip(q[idx], self._lo, self._hi)
            cfg.update()
        if self.balancer is not None:
            self.balancer.after_solve(cfg)
        self.solve_seconds = time.perf_counter() - t0
        return cfg.q.copy()

    def _solve_once(self, limits, dt: float) -> np.ndarray:
        """One QP. When the collision limit cannot be met together with the joint and
        velocity limits, this QP goes without it (counted in `collision_fallbacks`)."""
        kw = dict(solver=self.config.solver, damping=self.config.damping)
        try:
            return mink.solve_ik(self.configuration, self.tasks, dt, limits=limits, **kw)
        except mink.NoSolutionFound:
            if self.collision_limit is None or self.collision_limit not in limits:
                if self.balancer is None:
                    raise
        if self.collision_limit is not None and self.collision_limit in limits:
            self.collision_fallbacks += 1
            limits = [lim for lim in limits if lim is not self.collision_limit]
            try:
                return mink.solve_ik(self.configuration, self.tasks, dt, limits=limits, **kw)
            except mink.NoSolutionFound:
                if self.balancer is None:
                    raise
        # The CoM limit cannot be met with the joint and velocity limits this step: first
        # loosened step by step (ComPolygonLimit.relaxations: where the joints cannot stop
        # the CoM in time, a joint's range end, the least excess, not none of the limit),
        # then without it (its correction is spread over the next steps).
        com = self.balancer.com_limit
        rest = [lim for lim in limits if lim is not com]
        if com in limits:
            with contextlib.closing(com.relaxations(tuple(
                    s * self.robot.height for s in DYNAMIC_SLACK))) as steps:
                for step in steps:
                    if step == "share":
                        self.balancer.share_failed()
                    try:
                        v = mink.solve_ik(self.configuration, self.tasks, dt, limits=limits, **kw)
                    except mink.NoSolutionFound:
                        continue
                    self.dynamic_fallbacks += 1
                    return v
        self.balance_fallbacks += 1
        return mink.solve_ik(self.configuration, self.tasks, dt, limits=rest, **kw)

    def frame_errors(self) -> np.ndarray:
        """Position error of each frame task [m], (F,)."""
        return np.array([np.linalg.norm(t.compute_error(self.configuration)[:3])
                         for t in self.frame_tasks])
