"""Simulation metrics, accumulated tick by tick: joint tracking error, foot sliding,
self-collisions, limit hits, and (free base) falls."""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from sim.physics import Physics
from sim.scene import Scene

LIMIT_FORCE = 0.01  # [N m] a joint pressing its range end this hard counts as a limit hit
FALL_HEIGHT = 0.5  # a fall: the root below this fraction of its starting height
FALL_TILT = np.cos(np.radians(60))  # or the root's up axis tilted more than 60 deg


@dataclass(frozen=True)
class SimMetrics:
    ticks: int
    duration: float  # [s]
    tracking_rms: float  # RMS (actual - commanded) joint angle [rad]
    tracking_max: float  # worst |actual - commanded| [rad]
    foot_slide: float  # horizontal travel of feet while on the floor [m]
    foot_slide_speed: float  # the same per second of contact [m/s]
    self_collision_ticks: int  # control ticks with any robot-robot contact
    self_collision_pairs: tuple[str, ...]  # "geomA|geomB" seen
    limit_hit_ticks: int  # ticks with any joint pushing on its range end (> LIMIT_FORCE)
    limit_hit_joints: tuple[str, ...]
    fell: bool
    fall_time: float | None  # [s]

    def as_dict(self) -> dict:
        return dict(self.__dict__)


class MetricsRecorder:
    def __init__(self, scene: Scene, physics: Physics, free: bool):
        self.scene, self.physics, self.free = scene, physics, free
        m = scene.model
        self._robot = np.zeros(m.ngeom, dtype=bool)
        self._robot[scene.robot_geoms] = True
        self._feet = [m.geom(g).id for g in scene.robot.body_map.feet]
        self._joint_of = {int(j): n for j, n in zip(scene.robot.joint_ids,
                                                    scene.robot.joint_names, strict=True)}
        self._sq = 0.0
        self._max = 0.0
        self._n = 0
        self._slide = 0.0
        self._contact_time = 0.0
        self._prev_feet: dict[int, np.ndarray] = {}
        self._collide = 0
        self._pairs: set[str] = set()
        self._limit = 0
        self._limit_joints: set[str] = set()
        self._z0 = physics.root_pose()[0][2]
        self.fall_time: float | None = None

    def update(self, q_cmd: np.ndarray, dt: float) -> None:
        p = self.physics
        err = p.joint_positions() - q_cmd
        self._sq += float(np.mean(err**2))
        self._max = max(self._max, float(np.abs(err).max()))
        self._n += 1
        d = p.data
        lim = (d.efc_type == mujoco.mjtConstraint.mjCNSTR_LIMIT_JOINT) & (
            np.abs(d.efc_force) > LIMIT_FORCE)
        if lim.any():
            self._limit += 1
            self._limit_joints.update(self._joint_of.get(int(j), str(j)) for j in d.efc_id[lim])
        floor = self.scene.floor_geom
        on_floor, collided = set(), False
        for g1, g2 in p.contacts():
            if floor in (g1, g2):
                on_floor.add(g2 if g1 == floor else g1)
            elif self._robot[g1] and self._robot[g2]:
                collided = True
                m = self.scene.model
                self._pairs.add("|".join(sorted((mujoco.mj_id2name(m, 5, g1) or str(g1),
                                                 mujoco.mj_id2name(m, 5, g2) or str(g2)))))
        self._collide += collided
        for f in self._feet:
            pos = p.geom_position(f)
            if f in on_floor:
                self._contact_time += dt
                if f in self._prev_feet:
                    self._slide += float(np.linalg.norm((pos - self._prev_feet[f])[:2]))
                self._prev_feet[f] = pos
            else:
                self._prev_feet.pop(f, None)
        if self.free and self.fall_time is None:
            z = p.root_pose()[0][2]
            if z < FALL_HEIGHT * self._z0 or p.root_up()[2] < FALL_TILT:
                self.fall_time = p.time

    def result(self) -> SimMetrics:
        n = max(self._n, 1)
        return SimMetrics(
            ticks=self._n, duration=self.physics.time,
            tracking_rms=float(np.sqrt(self._sq / n)), tracking_max=self._max,
            foot_slide=self._slide,
            foot_slide_speed=self._slide / self._contact_time if self._contact_time else 0.0,
            self_collision_ticks=self._collide, self_collision_pairs=tuple(sorted(self._pairs)),
            limit_hit_ticks=self._limit, limit_hit_joints=tuple(sorted(self._limit_joints)),
            fell=self.fall_time is not None, fall_time=self.fall_time,
        )
