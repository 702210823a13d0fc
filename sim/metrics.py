"""Simulation metrics, accumulated tick by tick: joint tracking error, foot sliding,
self-collisions, limit hits, and (free base) falls and stumbles, their time and cause,
and the centre of mass's margin in the support polygon of the feet on the floor.

A fall is the root down or tipped over; a stumble is a foot on the floor tilted past
STUMBLE_TILT (the robot rocks over its edge), which a robot may come back from: the two
are reported apart, and a stumble counts whether or not a fall follows.

Foot slide, two ways: `foot_slide` is the path length of every foot geom while it touches
the floor (it counts a foot's rocking too); `stance_slide` is, per foot, the horizontal
distance its body moved from where each stance began (the foot touching the floor
without a break of more than STANCE_GAP), summed over the stances: a planted foot that
does not slip scores 0 however it rocks."""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from retarget.balance import find_feet, hull, margin
from retarget.errors import RetargetError
from sim.physics import Physics
from sim.scene import Scene

LIMIT_FORCE = 0.01  # [N m] a joint pressing its range end this hard counts as a limit hit
FALL_HEIGHT = 0.5  # a fall: the root below this fraction of its starting height
FALL_TILT = np.cos(np.radians(60))  # or the root's up axis tilted more than 60 deg
STANCE_GAP = 0.1  # [s] a foot off the floor this long ends its stance
# A stumble: a foot on the floor tilted more than this from flat (on its edge, toe or
# heel: the balanced IK keeps a foot on the floor flat), whether or not the robot falls
STUMBLE_TILT = 20.0  # [deg]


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
    fall_reason: str | None = None  # why it counts as a fall
    stance_slide: float = 0.0  # [m] summed over stances: each one's drift from its start
    com_margin_min: float | None = None  # [m] CoM to the support polygon's edge (< 0: out)
    com_margin_p5: float | None = None  # [m]
    stumble_time: float | None = None  # [s] the first tick a foot on the floor tilted past
    stumble_reason: str | None = None  # STUMBLE_TILT: which foot, how far
    foot_tilt_max: float = 0.0  # [deg] the most a foot on the floor tilted from flat

    @property
    def stumbled(self) -> bool:
        return self.stumble_time is not None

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
        self.fall_reason: str | None = None
        try:
            self._foot = find_feet(scene.robot)
        except RetargetError:
            self._foot = ()
        self._foot_body = [m.body(f.body).id for f in self._foot]  # in the scene's model
        self._foot_geoms = [
            [m.geom(g).id for g in scene.robot.body_map.feet
             if m.geom_bodyid[m.geom(g).id] == b] for b in self._foot_body]
        self._stance: list[tuple[np.ndarray, float, float] | None] = [None] * len(self._foot)
        # each foot's sole normal in its body's frame (its standing rotation's z row)
        self._foot_up = [f.rest_rot[2] for f in self._foot]
        self._tilts = [0.0] * len(self._foot)  # [deg] the most each foot tilted on the floor
        self.stumble_time: float | None = None
        self._stumbled: int | None = None  # the foot that stumbled first
        self._stance_slide = 0.0
        self._margins: list[float] = []
        self._root_body = m.body(scene.robot.body_map.root).id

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
        self._feet_update(on_floor, p)
        if self.free and self.fall_time is None:
            z = p.root_pose()[0][2]
            up = p.root_up()[2]
            if z < FALL_HEIGHT * self._z0:
                self.fall_time = p.time
                self.fall_reason = (f"root at {z / self._z0:.2f} of its starting height "
                                    f"(a fall: under {FALL_HEIGHT})")
            elif up < FALL_TILT:
                self.fall_time = p.time
                self.fall_reason = (f"root tilted {np.degrees(np.arccos(np.clip(up, -1, 1))):.0f}"
                                    f" deg (a fall: over 60)")

    def _feet_update(self, on_floor: set, p: Physics) -> None:
        """Stance slide and the CoM's support margin, per foot body."""
        d = p.data
        sole = []
        for i, f in enumerate(self._foot):
            b = self._foot_body[i]
            x = d.xpos[b, :2]
            down = any(g in on_floor for g in self._foot_geoms[i])
            st = self._stance[i]
            if down:
                if st is None:
                    self._stance[i] = (x.copy(), 0.0, p.time)
                else:
                    self._stance[i] = (st[0], max(st[1], float(np.linalg.norm(x - st[0]))),
                                       p.time)
                if self.free:
                    r = d.xmat[b].reshape(3, 3)
                    sole.append((d.xpos[b] + f.sole @ r.T)[:, :2])
                    self._tilt(i, r, p.time)
            elif st is not None and p.time - st[2] > STANCE_GAP:
                self._stance_slide += st[1]
                self._stance[i] = None
        if sole and self.free:  # (the CoM's margin means something with a free root)
            self._margins.append(margin(d.subtree_com[self._root_body, :2],
                                        hull(np.concatenate(sole))))

    def _tilt(self, i: int, r: np.ndarray, now: float) -> None:
        """Foot i on the floor, body rotation r: its tilt from flat, and a stumble."""
        tilt = float(np.degrees(np.arccos(np.clip(r[2] @ self._foot_up[i], -1.0, 1.0))))
        self._tilts[i] = max(self._tilts[i], tilt)
        if tilt > STUMBLE_TILT and self.stumble_time is None:
            self.stumble_time, self._stumbled = now, i

    @property
    def stumble_reason(self) -> str | None:
        i = self._stumbled
        return None if i is None else (
            f"foot {self._foot[i].body} on the floor tipped onto its edge, up to "
            f"{self._tilts[i]:.0f} deg (a stumble: over {STUMBLE_TILT:.0f})")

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
            fall_reason=self.fall_reason,
            stance_slide=self._stance_slide + sum(st[1] for st in self._stance if st),
            com_margin_min=float(np.min(self._margins)) if self._margins else None,
            com_margin_p5=float(np.percentile(self._margins, 5)) if self._margins else None,
            stumble_time=self.stumble_time, stumble_reason=self.stumble_reason,
            foot_tilt_max=max(self._tilts, default=0.0),
        )
