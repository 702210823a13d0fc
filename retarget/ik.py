"""Per-frame differential IK with mink: frame tasks on the mapped robot frames, a posture
task, configuration and velocity limits, optional self-collision avoidance.

Warm-started: the configuration persists between frames, so each frame needs only a few
QP iterations. The velocity limit is split over the iterations of a frame, so it bounds
the joint speed per motion frame.
"""

from __future__ import annotations

from dataclasses import dataclass

import mink
import mujoco
import numpy as np

from retarget.errors import RetargetError
from retarget.robots import Robot


@dataclass(frozen=True)
class IKConfig:
    iterations: int = 1  # QP solves per motion frame (warm-started, one is enough: docs)
    first_iterations: int = 30  # on the first frame after a reset, without velocity limit
    solver: str = "daqp"
    damping: float = 1e-3  # Levenberg-Marquardt damping on every dof
    lm_damping: float = 0.5  # per frame task, keeps unreachable targets well-posed
    collision_avoidance: bool = False
    min_collision_distance: float = 0.005  # [m]


class IKSolver:
    """Holds the mink problem for one robot; `solve` moves the configuration in place."""

    def __init__(self, robot: Robot, config: IKConfig | None = None):
        self.robot = robot
        self.config = config or IKConfig()
        if self.config.iterations < 1:
            raise RetargetError(f"IK iterations must be >= 1, got {self.config.iterations}")
        model = robot.model
        bmap = robot.body_map
        self.configuration = mink.Configuration(model)
        self.frame_tasks = [
            mink.FrameTask(f.frame, f.type, position_cost=f.position_weight,
                           orientation_cost=f.rotation_weight, lm_damping=self.config.lm_damping)
            for f in bmap.frames
        ]
        self.posture = mink.PostureTask(model, cost=bmap.posture_cost)
        self.posture.set_target(model.qpos0)
        self.tasks = [*self.frame_tasks, self.posture]
        self.limits: list[mink.Limit] = [
            mink.ConfigurationLimit(model),
            mink.VelocityLimit(model, {j: bmap.velocity_limit for j in robot.joint_names}),
        ]
        if self.config.collision_avoidance and bmap.collision_pairs:
            pairs = [(list(a), list(b)) for a, b in bmap.collision_pairs]
            self.limits.append(mink.CollisionAvoidanceLimit(
                model, geom_pairs=pairs,
                minimum_distance_from_collisions=self.config.min_collision_distance,
                collision_detection_distance=0.02))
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

    @property
    def q(self) -> np.ndarray:
        return self.configuration.q.copy()

    def set_targets(self, positions: np.ndarray, rotations: np.ndarray | None) -> None:
        """Targets (F, 3) [m] and (F, 3, 3) in MuJoCo's world, in body-map frame order.

        Without rotations a frame keeps its current orientation as target.
        """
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
        """
        cfg = self.configuration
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
        n = self.config.first_iterations if first else self.config.iterations
        limits = self.limits[:1] + self.limits[2:] if first else self.limits
        dt = frame_dt / n
        for _ in range(n):
            v = mink.solve_ik(cfg, self.tasks, dt, solver=self.config.solver,
                              damping=self.config.damping, limits=limits)
            cfg.integrate_inplace(v, dt)
        # The QP keeps joints inside their ranges up to integration round-off; make it exact.
        q = cfg.data.qpos
        idx = self.robot.qpos_index
        q[idx] = np.clip(q[idx], self._lo, self._hi)
        cfg.update()
        return cfg.q.copy()

    def frame_errors(self) -> np.ndarray:
        """Position error of each frame task [m], (F,)."""
        return np.array([np.linalg.norm(t.compute_error(self.configuration)[:3])
                         for t in self.frame_tasks])
