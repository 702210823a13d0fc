"""Balance-aware whole-body IK: planted feet and the centre of mass over the support.

`Balancer` sits inside `IKSolver` (retarget/ik.py) when `IKConfig.legs` is "follow" or
"stand". Per frame it rewrites the targets of the feet and the pelvis and gives the solver
its extra tasks and one extra limit:

- Feet (`body_map.json` "feet": geoms or bodies; grouped by body, one foot per body) are
  *planted*: a high-cost frame task holds each stance foot's body flat on the floor (roll
  and pitch of its standing pose, only its heading free) where it landed, and the body
  map's own frames on that foot (ankle, toe sites) get the same pose as target, so
  nothing pulls it off. A planted foot does not slide in the IK.
- The centre of mass: `ComPolygonLimit`, a hard linear constraint of the QP, keeps the
  CoM's ground projection inside the support polygon (the convex hull of the planted
  soles) shrunk by `margin`; where it is outside (the first frame), each QP moves it back
  by `com_gain` of the distance.
- Its motion (`follow`): the CoM limit also bounds the zero-moment point of the
  cart-table model (the CoM's acceleration the feet can take) and the capture point (its
  velocity towards an edge, so it can still stop there), and in double support keeps
  both within `share` of the line between the soles' centres, so neither foot goes
  unloaded; see `ComPolygonLimit`. What cannot be met is relaxed in steps (IKSolver).
  The rows are linear in the step: a frame that lands outside them (`excess`) gets one
  corrective QP (IKSolver.solve), or its capture point walks out frame by frame.
- `follow`: a foot lifts only when the person's does (its targets rise `lift` above the
  other foot's, with hysteresis), and only once the CoM is inside the *other* foot's
  shrunk sole: until then a CoM task draws the CoM over the stance foot and the foot
  stays down. While it swings it follows the person's foot (never under the floor) and
  the CoM limit is the stance sole alone; it lands flat where it touches the floor. The
  pelvis and the legs' targets are moved by the drift between the robot's planted feet
  and the person's (so the body keeps its pose over its own feet); hands and head keep
  their world targets (what the reaction is about: the actor's hand, the hug).
- `stand`: the feet stay where the first frame put them, legs at the robot's standing
  pose (`q_calibration`), the root above them, held; only the upper body follows, within
  the CoM limit.

A robot whose body map names no feet gets "no foot frames in <map>; pinned mode only".
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import mink
import mujoco
import numpy as np

from retarget.errors import RetargetError
from retarget.robots import Robot

LEGS = ("follow", "stand")


@dataclass(frozen=True)
class BalanceConfig:
    # CoM safety margin inside the two feet's support polygon, a fraction of the smallest
    # sole half-width (1.0: the humanoid's CoM 4.5 cm inside its soles' edges; at 0.4 the
    # upper body's reactions led it within 2 cm of a heel and it tipped over,
    # docs/retarget.md), and inside one sole (single support: a foot lifting)
    margin: float = 1.0
    single_margin: float = 0.4
    # The zero-moment point's margin and the capture point's, the same fractions
    # (ComPolygonLimit: the CoM's acceleration and velocity towards an edge bounded by
    # what the feet can take and what can still be stopped)
    zmp_margin: float = 0.5
    dcm_margin: float = 1.0
    dynamic: bool = True  # the ZMP and capture-point limits (False: the CoM's position only)
    # In double support the CoM (ZMP, capture point) stays this fraction of the way in from
    # each sole's centre along the line between them: both feet keep a load
    share: float = 0.35
    zmp_share: float = 0.3
    dcm_share: float = 0.35
    share_rate: float = 0.3  # how fast they tighten where they begin [fraction per second]
    com_gain: float = 0.5  # fraction of a CoM violation corrected per QP
    foot_cost: float = 1000.0  # planted-foot frame task, position [per m^2]
    foot_rot_cost: float = 300.0  # and orientation [per rad^2]
    shift_cost: float = 20.0  # CoM task drawing the CoM over the stance foot before a lift
    shift_speed: float = 0.15  # how fast it draws it [robot heights per second]
    pelvis_speed: float = 0.3  # the pelvis target leads the pelvis by at most this [h/s]
    centre_cost: float = 0.0  # CoM task towards the support's centre, always on
    leg_posture: float = 1.0  # posture cost of the leg joints towards the standing pose
    lift: float = 0.03  # the person's foot is lifted this high above the other [robot heights]
    land: float = 0.0015  # a swinging foot this near the floor lands [robot heights]
    root_cost: float = 200.0  # stand: the held root's task
    # The pelvis stands this far below its straight-legged height when the person stands
    # as in their first frame [robot heights]: position servos hold a near-straight leg
    # with little torque, a crouch sags and falls (docs/retarget.md).
    knee_room: float = 0.002


class Foot(NamedTuple):
    body: str
    body_id: int
    sole: np.ndarray  # (k, 3) sole points in the foot body's frame [m]
    rest_rot: np.ndarray  # (3, 3) the body's world rotation standing (heading 0)
    height: float  # the body origin's height above the floor when flat [m]
    half_width: float  # half the sole's smaller extent [m]
    frames: tuple[int, ...]  # body-map frames rigidly on this foot
    offsets: np.ndarray  # (len(frames), 3) their origins in the foot frame
    rel_rot: np.ndarray  # (len(frames), 3, 3) their rotation in the foot frame
    nearest: int  # the frame nearest the foot's origin (where the person's foot puts it)
    rest_z: np.ndarray  # (len(frames),) the frames' heights standing flat [m]


def no_feet_error(robot: Robot) -> RetargetError:
    return RetargetError(f"no foot frames in {robot.map_path}; pinned mode only")


ROBOT_LEGS = "robot"  # resolve_legs: the body map's default


def resolve_legs(robot: Robot, legs: str | None) -> str | None:
    """None (unbalanced IK), "follow" or "stand" for `legs` (ROBOT_LEGS: the body map's
    `legs`, None for a robot whose map names no feet); follow/stand on a robot without
    feet is the error "no foot frames in <map>; pinned mode only"."""
    if legs is None:
        return None
    if legs == ROBOT_LEGS:
        return robot.body_map.legs if robot.body_map.feet else None
    if legs not in LEGS:
        raise RetargetError(f"unknown legs mode {legs!r}; modes are: {', '.join(LEGS)}")
    if not robot.body_map.feet:
        raise no_feet_error(robot)
    return legs


def _standing(robot: Robot) -> mujoco.MjData:
    """Kinematics at the standing pose (the calibration), root upright at heading 0."""
    m = robot.model
    d = mujoco.MjData(m)
    d.qpos[:] = robot.q_calibration
    d.qpos[3:7] = (1, 0, 0, 0)
    mujoco.mj_kinematics(m, d)
    return d


def find_feet(robot: Robot) -> tuple[Foot, ...]:
    """The robot's feet from its body map's foot geoms, in body-map order."""
    m = robot.model
    bmap = robot.body_map
    bodies: list[int] = []
    for g in bmap.feet:
        b = int(m.geom_bodyid[m.geom(g).id])
        if b not in bodies:
            bodies.append(b)
    if not bodies:
        raise no_feet_error(robot)
    d = _standing(robot)
    feet = []
    corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
    for b in bodies:
        pts = []
        for g in bmap.feet:
            gid = m.geom(g).id
            if m.geom_bodyid[gid] != b:
                continue
            c, h = m.geom_aabb[gid, :3], m.geom_aabb[gid, 3:]
            local = c + corners * h
            pts.append(d.geom_xpos[gid] + local @ d.geom_xmat[gid].reshape(3, 3).T)
        pts = np.concatenate(pts)
        low = pts[:, 2] < pts[:, 2].min() + 0.003
        xb, rb = d.xpos[b], d.xmat[b].reshape(3, 3)
        sole = (pts[low] - xb) @ rb  # into the foot frame
        ext = pts[low, :2].max(0) - pts[low, :2].min(0)
        frames, offsets, rel = [], [], []
        for i, f in enumerate(bmap.frames):
            fid = (m.body(f.frame).id if f.type == "body" else m.site(f.frame).id)
            fb = fid if f.type == "body" else int(m.site_bodyid[fid])
            if fb != b:
                continue
            xf = d.xpos[fid] if f.type == "body" else d.site_xpos[fid]
            rf = (d.xmat[fid] if f.type == "body" else d.site_xmat[fid]).reshape(3, 3)
            frames.append(i)
            offsets.append((xf - xb) @ rb)
            rel.append(rb.T @ rf)
        if not frames:
            raise RetargetError(f"{robot.map_path}: foot body {m.body(b).name!r} has no "
                                "body-map frame on it to follow the person's foot")
        offsets, height = np.array(offsets), float(xb[2] - pts[:, 2].min())
        feet.append(Foot(m.body(b).name, b, sole, rb.copy(), height, float(ext.min() / 2),
                         tuple(frames), offsets, np.array(rel),
                         int(np.argmin(np.linalg.norm(offsets, axis=1))),
                         height + (offsets @ rb.T)[:, 2]))
    return tuple(feet)


def leg_joints(robot: Robot, feet: tuple[Foot, ...]) -> list[str]:
    """The hinge joints between the root and the feet (robot joint names)."""
    m = robot.model
    root = m.body(robot.body_map.root).id
    names = set()
    for f in feet:
        b = f.body_id
        while b not in (root, 0):
            for j in range(m.body_jntadr[b], m.body_jntadr[b] + m.body_jntnum[b]):
                names.add(m.joint(j).name)
            b = int(m.body_parentid[b])
    return [j for j in robot.joint_names if j in names]


def _rz(yaw: float) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _yaw(r: np.ndarray) -> float:
    return math.atan2(r[1, 0], r[0, 0])


def _same(a: tuple, b: tuple) -> bool:
    """The same objects, one by one (what a cache was made of against what is now)."""
    return len(a) == len(b) and all(x is y for x, y in zip(a, b, strict=True))


def _cross(a: np.ndarray, b: np.ndarray) -> float:
    return float(a[0] * b[1] - a[1] * b[0])


def hull(points: np.ndarray) -> np.ndarray:
    """Convex hull (k, 2) of 2-D points, counter-clockwise (monotone chain)."""
    p = np.unique(np.round(np.asarray(points, dtype=float), 9), axis=0)
    if len(p) < 3:
        return p
    p = p[np.lexsort((p[:, 1], p[:, 0]))]

    def half(pts):
        out: list[np.ndarray] = []
        for q in pts:
            while len(out) >= 2 and _cross(out[-1] - out[-2], q - out[-2]) <= 0:
                out.pop()
            out.append(q)
        return out

    lower, upper = half(p), half(p[::-1])
    return np.array(lower[:-1] + upper[:-1])


def halfplanes(poly: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Outward unit normals N (k, 2) and offsets b (k,): inside is N x <= b."""
    e = np.roll(poly, -1, axis=0) - poly
    n = np.stack([e[:, 1], -e[:, 0]], axis=1)
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    return n, np.einsum("kj,kj->k", n, poly)


def margin(point: np.ndarray, poly: np.ndarray) -> float:
    """Signed distance [m] of a 2-D point inside a convex polygon (negative: outside)."""
    if len(poly) < 3:
        return -float(np.min(np.linalg.norm(poly - point, axis=1))) if len(poly) else -np.inf
    n, b = halfplanes(poly)
    return float(np.min(b - n @ point))


class ComPolygonLimit(mink.Limit):
    """The CoM's ground projection inside a convex polygon, N (c + Jc dq)_xy <= b, and,
    once two frames of history are known (`push`), its motion too: the zero-moment point
    of the cart-table model, p = c - (z / g) c'', inside the polygon shrunk by its own
    margin (`b_zmp`: the feet can take the moment that accelerates the CoM), and the
    divergent component of motion (capture point) xi = c + c' / omega, omega = sqrt(g /
    z), inside `b_dcm` (the CoM can still be stopped over the feet). Accelerations and
    velocities are finite differences over the motion frames (`frame_dt`), so each
    is a linear inequality in dq, like the position limit."""

    def __init__(self, model: mujoco.MjModel, body: int, gain: float):
        self.model, self.body, self.gain = model, body, gain
        self.N: np.ndarray | None = None
        self.b: np.ndarray | None = None
        self.b_zmp: np.ndarray | None = None
        self.b_dcm: np.ndarray | None = None
        self.dynamic = True  # the ZMP and capture-point rows (off: this QP goes without)
        self.extra = 0  # the last rows of N, b... are the double-support share's
        self.use_extra = True  # (off: this QP goes without them)
        self.slack = 0.0  # [m] the ZMP's and capture point's polygons grown by this, this QP
        self.frame_dt = 1 / 30
        self.history: list[np.ndarray] = []  # the CoM (xy) of the last two frames, newest last
        self._jac = np.zeros((3, model.nv))
        self._g = -float(model.opt.gravity[2])

    def set_polygon(self, n: np.ndarray | None, b: np.ndarray | None,
                    b_zmp: np.ndarray | None = None, b_dcm: np.ndarray | None = None,
                    extra: int = 0) -> None:
        self.N, self.b, self.b_zmp, self.b_dcm, self.extra = n, b, b_zmp, b_dcm, extra

    def push(self, com_xy: np.ndarray) -> None:
        """The CoM of the frame just solved."""
        self.history = [*self.history[-1:], np.array(com_xy[:2], dtype=float)]

    def relaxations(self, slacks: tuple[float, ...]):
        """The limit loosened step by step, for a QP that cannot meet it (IKSolver): yields
        "share" (without the double-support share's rows), "slack" (the ZMP's and capture
        point's polygons grown by each of `slacks` [m]), "position" (the position rows
        alone), each after the one before; put back as it was when closed."""
        saved = (self.use_extra, self.slack, self.dynamic)
        try:
            if self.extra:
                self.use_extra = False
                yield "share"
            if self.dynamic and self.b_zmp is not None and len(self.history) == 2:
                for s in slacks:
                    self.slack = s
                    yield "slack"
                self.slack, self.dynamic = 0.0, False
                yield "position"
        finally:
            self.use_extra, self.slack, self.dynamic = saved

    def _moving(self) -> bool:
        """The ZMP's and capture point's rows are in force (else the position rows)."""
        return self.dynamic and len(self.history) == 2 and self.b_zmp is not None

    def _rows(self, data: mujoco.MjData) -> tuple[np.ndarray, tuple[float, ...], np.ndarray]:
        """The rows in force as N, the scale of each block on N c_new, and h: the limit is
        (scale_i N) (c_new - c) <= h_i for each block i, c the CoM now."""
        com = data.subtree_com[self.body]
        n = len(self.b) - (0 if self.use_extra else self.extra)
        N, b = self.N[:n], self.b[:n]
        if not self._moving():
            return N, (1.0,), self.gain * (b - N @ com[:2])
        b_zmp, b_dcm = self.b_zmp[:n], self.b_dcm[:n]
        if self.slack:
            b_zmp, b_dcm = b_zmp + self.slack, b_dcm + self.slack
        # The capture point inside its polygon keeps the CoM over the feet (the CoM
        # converges on it), so the position rows give way to the ZMP's and the capture
        # point's: a position limit met by a sudden stop would throw the ZMP off the feet.
        wdt = math.sqrt(self._g / max(float(com[2]), 1e-3)) * self.frame_dt
        k = 1 / wdt ** 2  # p = c_new - k (c_new - 2 c1 + c2)
        a = 1 / wdt  # xi = (1 + a) c_new - a c1
        # Of c (the CoM now), c1 and c2 (the last two frames'): the ZMP's and the capture
        # point's parts that stand, as if c_new = c, and the capture point now
        c2, c1 = self.history
        weights = np.array([[1 - k, 2 * k, -k], [1 + a, -a, 0.0], [0.0, 1 + a, -a]])
        zmp, dcm, xi = (N @ (weights @ np.array([com[:2], c1, c2])).T).T
        # Outside its polygon (a new stance, the first frames) it is brought back as fast
        # as a ZMP on the edge of its own polygon can, at half of that; never further out
        bound = np.maximum(b_dcm, np.minimum(xi, xi + 0.5 * wdt * (xi - b_zmp)))
        h = np.concatenate([b_zmp - zmp, bound - dcm])
        return N, (1 - k, 1 + a), h

    def excess(self, configuration) -> float:
        """How far [m] the configuration as it stands puts the ZMP or the capture point
        outside its polygon (0: inside, or no such rows: the position rows alone bring a
        CoM outside back over several QPs by design)."""
        if self.N is None or not self._moving():
            return 0.0
        return max(0.0, -float(self._rows(configuration.data)[2].min()))

    def compute_qp_inequalities(self, configuration, dt):
        if self.N is None:
            return mink.Constraint()
        data = configuration.data
        mujoco.mj_jacSubtreeCom(self.model, data, self._jac, self.body)
        N, scales, h = self._rows(data)
        NJ = N @ self._jac[:2]
        return mink.Constraint(G=np.concatenate([s * NJ for s in scales]), h=h)


class Balancer:
    """Stance state and the balance tasks of one IKSolver (see the module doc)."""

    def __init__(self, robot: Robot, legs: str, config: BalanceConfig | None = None):
        if legs not in LEGS:
            raise RetargetError(f"unknown legs mode {legs!r}; modes are: {', '.join(LEGS)}")
        self.robot, self.legs = robot, legs
        self.config = c = config or BalanceConfig()
        self.feet = find_feet(robot)
        # _human_foot's per foot: its nearest frame, the x axis of the foot's standing
        # rotation seen from that frame, the frame's offset in the standing foot, its frames
        self._foot_consts = [(f.frames[f.nearest], f.rel_rot[f.nearest].T @ f.rest_rot[0],
                              f.rest_rot @ f.offsets[f.nearest], np.array(f.frames))
                             for f in self.feet]
        if len(self.feet) < 2 and legs == "follow":
            raise RetargetError(f"{robot.map_path}: follow needs two feet, the map names "
                                f"{len(self.feet)}")
        m = robot.model
        self.root_body = m.body(robot.body_map.root).id
        self.margin = c.margin * min(f.half_width for f in self.feet)
        self.single_margin = c.single_margin * min(f.half_width for f in self.feet)
        # follow only: with the legs held (stand) the upper body alone cannot brake the
        # CoM where a joint's range ends, and the limit set it rocking (docs/retarget.md)
        self.dynamic = c.dynamic and legs == "follow"
        self.zmp_margin = c.zmp_margin * min(f.half_width for f in self.feet)
        self.dcm_margin = c.dcm_margin * min(f.half_width for f in self.feet)
        self.leg_joints = leg_joints(robot, self.feet)
        self.leg_qpos = np.array([robot.qpos_index[robot.joint_index(j)]
                                  for j in self.leg_joints], dtype=int)
        self.plant_tasks = [mink.FrameTask(f.body, "body", position_cost=c.foot_cost,
                                           orientation_cost=c.foot_rot_cost, lm_damping=0.0)
                            for f in self.feet]
        self.com_task = mink.ComTask(cost=np.array([c.shift_cost, c.shift_cost, 0.0]))
        self.com_task.set_target(np.zeros(3))  # its xy written in place per frame
        self.com_limit = ComPolygonLimit(m, self.root_body, c.com_gain)
        frames = robot.body_map.frames
        self._pelvis = next((i for i, f in enumerate(frames) if f.frame == robot.body_map.root),
                            None)
        leg_set = set(self.leg_joints)
        self._leg_frames = self._frames_below(leg_set)
        # the legs' frames not on a foot (knees, shins): moved with the stance's offset
        self._shin_frames = np.array(sorted(self._leg_frames - {
            fr for f in self.feet for fr in f.frames}), dtype=int)
        self.root_task = mink.FrameTask(robot.body_map.root, "body", position_cost=c.root_cost,
                                        orientation_cost=c.root_cost, lm_damping=0.0)
        self.upright_task = mink.FrameTask(robot.body_map.root, "body",
                                           position_cost=[0.0, 0.0, 0.1 * c.root_cost],
                                           orientation_cost=c.root_cost, lm_damping=0.0)
        d = _standing(robot)
        self.stand_z = float(d.xpos[self.root_body, 2] - min(
            d.xpos[f.body_id, 2] - f.height for f in self.feet)) - c.knee_room * robot.height
        self.reset()

    def _frames_below(self, leg_set: set[str]) -> set[int]:
        """Body-map frames moved by a leg joint."""
        m = self.robot.model
        out = set()
        for i, f in enumerate(self.robot.body_map.frames):
            b = m.body(f.frame).id if f.type == "body" else int(m.site_bodyid[m.site(f.frame).id])
            while b not in (self.root_body, 0):
                if any(m.joint(j).name in leg_set for j in
                       range(m.body_jntadr[b], m.body_jntadr[b] + m.body_jntnum[b])):
                    out.add(i)
                    break
                b = int(m.body_parentid[b])
        return out

    def reset(self) -> None:
        n = len(self.feet)
        self.plant: list[tuple[np.ndarray, float] | None] = [None] * n  # (xy, yaw) or swing
        self.lifted = [False] * n  # the person's foot
        self.shift: int | None = None  # the foot the CoM is drawn over
        self.offset = np.zeros(2)
        self.z_offset = 0.0  # the person's first pelvis height -> the robot's stand_z
        self._com_target: np.ndarray | None = None  # the shift's moving CoM target (xy)
        self.stance_q: np.ndarray | None = None  # stand: the held configuration
        self.lifts = 0  # feet lifted since the reset
        self._hulls: dict = {}
        self._derived: dict = {}  # _of: each support polygon's half-planes, centre...
        self._held: list = [None] * n  # _hold_foot's last target per foot
        self._shared_rows = None  # _shared's last inputs and rows
        # Body-map frames on a foot the plant task holds this frame (follow): the IK goes
        # without their own tasks, whose targets are the same pose at a thousandth the cost
        self.held_frames: set[int] = set()
        self.com_margin: float | None = None  # the last solution's CoM margin [m]
        self.com_limit.history = []
        self._share: float | None = None  # the double-support share in force now

    # --- geometry -------------------------------------------------------------------
    def foot_pose(self, i: int, xy: np.ndarray, yaw: float) -> tuple[np.ndarray, np.ndarray]:
        f = self.feet[i]
        return np.array([xy[0], xy[1], f.height]), _rz(yaw) @ f.rest_rot

    def sole_world(self, i: int, xy: np.ndarray, yaw: float) -> np.ndarray:
        p, r = self.foot_pose(i, xy, yaw)
        return (p + self.feet[i].sole @ r.T)[:, :2]

    def support(self, feet: list[int] | None = None) -> np.ndarray:
        """The support polygon (k, 2) of the planted feet (or of `feet`)."""
        idx = tuple(i for i in range(len(self.feet)) if self.plant[i] is not None) \
            if feet is None else tuple(feet)
        if not idx:
            return np.zeros((0, 2))
        # A stance changes a few times a clip: hull it once. Each plant is a new tuple
        # when a foot lands, so the cache holds the tuples it was made of.
        plants = tuple(self.plant[i] for i in idx)
        hit = self._hulls.get(idx)
        if hit is None or not _same(hit[0], plants):
            hit = self._hulls[idx] = (plants, hull(np.concatenate(
                [self.sole_world(i, *self.plant[i]) for i in idx])))
        return hit[1]

    def _of(self, poly: np.ndarray, what: str, make):
        """make(), once per support polygon (each `support` polygon is an array of its
        own, kept with the stance: its identity is the key, held with it in the entry)."""
        key = (id(poly), what)
        hit = self._derived.get(key)
        if hit is None or hit[0] is not poly:
            if len(self._derived) > 64:
                self._derived.clear()
            hit = self._derived[key] = (poly, make())
        return hit[1]

    def _shrunk(self, poly: np.ndarray, single: bool) -> tuple[np.ndarray, ...]:
        """`poly` shrunk by the margin (`single`: one foot's sole), as half-planes N x <= b;
        and b for the ZMP's and the capture point's margins."""
        return self._of(poly, f"shrunk{single}", lambda: self._shrink(poly, single))

    def _halfplanes(self, poly: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return self._of(poly, "edges", lambda: halfplanes(poly))

    def _centre(self, poly: np.ndarray) -> np.ndarray:
        return self._of(poly, "centre", lambda: poly.mean(axis=0))

    def _shrink(self, poly: np.ndarray, single: bool) -> tuple[np.ndarray, ...]:
        n, b = self._halfplanes(poly)
        centre = poly.mean(axis=0)
        room = 0.8 * float(np.min(b - n @ centre))
        com = self.single_margin if single else self.margin
        zmp, dcm = (self.zmp_margin, self.dcm_margin) if not single else (
            self.zmp_margin * self.single_margin / self.margin,
            self.dcm_margin * self.single_margin / self.margin)
        return n, b - min(com, room), b - min(zmp, room), b - min(dcm, room)

    # --- per frame ------------------------------------------------------------------
    def _human_foot(self, i: int, pos: np.ndarray, rot: np.ndarray | None,
                    cfg: mink.Configuration) -> tuple[np.ndarray, float, float]:
        """Where the person's foot i puts the robot's foot body: xy, heading, and how high
        its frames are above their standing height [m] (the lowest of them)."""
        f = self.feet[i]
        fr, x_axis, offset, _ = self._foot_consts[i]
        # The foot's heading: its rotation (the frame's, taken back to the foot's) against
        # the standing one, about z: the first column of r_foot rest_rot^T, in xy
        if rot is not None:
            x = rot[fr, :2] @ x_axis
        else:
            x = cfg.data.xmat[f.body_id].reshape(3, 3)[:2] @ f.rest_rot[0]
        yaw = math.atan2(x[1], x[0])
        # The foot body's origin: the frame's, less its offset turned to that heading
        cy, sy = math.cos(yaw), math.sin(yaw)
        origin = pos[fr, :2] - (cy * offset[0] - sy * offset[1], sy * offset[0] + cy * offset[1])
        return origin, yaw, self._up(i, pos)

    def _up(self, i: int, pos: np.ndarray) -> float:
        """How high the person's foot i is above the floor [m]: its frames' targets `pos`
        against their standing heights, the lowest of them."""
        return float((pos[self._foot_consts[i][3], 2] - self.feet[i].rest_z).min())

    def lower_foot(self, pos: np.ndarray) -> float:
        """How high the person's lower foot is above the floor [m] (the Retargeter's
        grounding)."""
        return min(self._up(i, pos) for i in range(len(self.feet)))

    def update(self, pos: np.ndarray, rot: np.ndarray | None, cfg: mink.Configuration,
               first: bool, dt: float = 1 / 30) -> list:
        """Rewrite `pos`/`rot` (in place) for the feet and pelvis; returns the extra tasks."""
        c, h = self.config, self.robot.height
        if first:
            self.reset()
        self.com_limit.frame_dt = dt
        if self.legs == "stand":
            return self._stand(pos, rot, first)
        human = [self._human_foot(i, pos, rot, cfg) for i in range(len(self.feet))]
        if first:
            for i, (xy, yaw, _) in enumerate(human):
                self.plant[i] = (xy.copy(), yaw)
            if self._pelvis is not None:
                self.z_offset = self.stand_z - pos[self._pelvis, 2]
        ups = [u for _, _, u in human]
        for i in range(len(self.feet)):
            other = min(ups[j] for j in range(len(ups)) if j != i)
            rel = ups[i] - other
            self.lifted[i] = rel > (0.5 if self.lifted[i] else 1.0) * c.lift * h
        com = cfg.data.subtree_com[self.root_body, :2]
        self.shift = None
        for i in range(len(self.feet)):
            others = [j for j in range(len(self.feet)) if j != i]
            if self.plant[i] is not None and self.lifted[i] and not first:
                if all(self.plant[j] is not None for j in others):
                    n, b = self._shrunk(self.support(others), len(others) == 1)[:2]
                    if np.all(n @ com <= b):
                        self.plant[i] = None
                        self.lifts += 1
                    else:
                        self.shift = others[0]
            elif self.plant[i] is None:
                z = cfg.data.xpos[self.feet[i].body_id, 2] - self.feet[i].height
                if not self.lifted[i] and z < c.land * h:
                    r = cfg.data.xmat[self.feet[i].body_id].reshape(3, 3)
                    xy = cfg.data.xpos[self.feet[i].body_id, :2].copy()
                    self.plant[i] = (xy, _yaw(r @ self.feet[i].rest_rot.T))
        planted = [i for i in range(len(self.feet)) if self.plant[i] is not None]
        if planted:
            # The drift between the robot's planted feet and the person's, followed at
            # shift_speed: a foot landing elsewhere than the person's does not make the
            # pelvis target jump.
            new = sum(self.plant[i][0] - human[i][0] for i in planted) / len(planted)
            if first:
                self.offset = new
            else:
                d = new - self.offset
                step = c.shift_speed * h * dt
                self.offset = self.offset + d * min(1.0, step / max(math.hypot(*d), 1e-9))
        tasks = []
        self.held_frames = set()
        for i, f in enumerate(self.feet):
            if self.plant[i] is not None or not self.lifted[i]:
                self.held_frames.update(f.frames)  # their targets are its plant task's
            if self.plant[i] is not None:
                tasks.append(self._hold_foot(i, *self.plant[i], pos, rot))
            elif not self.lifted[i]:
                # Coming down (the person's foot is down): straight down where it is,
                # flat, so the landing moves neither the CoM nor the stance.
                # At most pelvis_speed a frame: a foot slammed down pulls the stance.
                r = cfg.data.xmat[f.body_id].reshape(3, 3)
                z = max(f.height, cfg.data.xpos[f.body_id, 2] - c.pelvis_speed * h * dt)
                tasks.append(self._hold_foot(i, cfg.data.xpos[f.body_id, :2].copy(),
                                             _yaw(r @ f.rest_rot.T), pos, rot, z))
            else:
                fr = self._foot_consts[i][3]
                pos[fr, :2] += self.offset
                pos[fr, 2] = np.maximum(pos[fr, 2], f.rest_z)  # never under the floor
        pos[self._shin_frames, :2] += self.offset
        pos[self._shin_frames, 2] += self.z_offset
        if self._pelvis is not None:
            pos[self._pelvis, :2] += self.offset
            pos[self._pelvis, 2] = min(pos[self._pelvis, 2] + self.z_offset, self.stand_z)
            if not first:
                # At most pelvis_speed ahead of the pelvis: where the CoM limit has held
                # it back (one foot up), it must not jump to its target once both are
                # down again.
                now = cfg.data.xpos[self.root_body]
                d = pos[self._pelvis] - now
                step = c.pelvis_speed * h * dt
                pos[self._pelvis] = now + d * min(1.0, step / max(math.hypot(*d), 1e-9))
        self._set_support()
        if self.shift is not None:
            # Over the stance foot, at shift_speed: a CoM thrown across in one frame
            # would pull the stance foot with it (and topple a real robot).
            if self._com_target is None:
                self._com_target = com.copy()
            goal = self._centre(self.support([self.shift])) - self._com_target
            step = c.shift_speed * h * dt
            self._com_target += goal * min(1.0, step / max(float(np.linalg.norm(goal)), 1e-9))
            self.com_task.target_com[:2] = self._com_target
            self.com_task.cost[:2] = c.shift_cost
        else:
            self._com_target = None
            self.com_task.cost[:2] = c.centre_cost
            if c.centre_cost == 0:  # a task of zero cost adds nothing to the QP
                return tasks
        tasks.append(self.com_task)
        return tasks

    def _hold_foot(self, i: int, xy: np.ndarray, yaw: float, pos, rot,
                   z: float | None = None) -> mink.FrameTask:
        """Foot i flat on the floor at (xy, yaw) (its body at height z: default on the
        floor): its task's target and its frames'."""
        f = self.feet[i]
        key = (float(xy[0]), float(xy[1]), float(yaw), z)
        held = self._held[i]
        if held is None or held[0] != key:  # a planted foot holds one target a stance
            p, r = self.foot_pose(i, xy, yaw)
            if z is not None:
                p[2] = z
            self.plant_tasks[i].set_target(mink.SE3.from_rotation_and_translation(
                mink.SO3.from_matrix(r), p))
            held = self._held[i] = (key, p + f.offsets @ r.T, r @ f.rel_rot)
        frames = self._foot_consts[i][3]
        pos[frames] = held[1]
        if rot is not None:
            rot[frames] = held[2]
        return self.plant_tasks[i]

    def _stand(self, pos, rot, first: bool) -> list:
        """Held legs and root: only the upper body's targets count. The first frame
        solves the stance (see place_stance) with the legs free."""
        if not first:
            return [self.root_task]
        pr = rot[self._pelvis] if rot is not None and self._pelvis is not None else None
        self._stance_at = (pos[self._pelvis, :2].copy() if self._pelvis is not None
                           else None, _yaw(pr) if pr is not None else 0.0)
        self.stance_q = None
        c = self.config
        self.com_task.cost[:2] = c.shift_cost
        return [self.upright_task, *self.plant_tasks, self.com_task]

    def place_stance(self, cfg: mink.Configuration) -> None:
        """Stand, first frame: the robot's standing pose (`q_calibration`'s legs) at the
        person's first pelvis position and heading, feet flat on the floor and planted
        there; the first frame's solve then bends the legs to bring the CoM over the
        support's centre, and that configuration is held from the next frame on."""
        r = self.robot
        q = cfg.data.qpos.copy()
        q[self.leg_qpos] = r.q_calibration[self.leg_qpos]
        xy, yaw = self._stance_at
        mujoco.mju_mat2Quat(q[3:7], _rz(yaw).reshape(9))
        if xy is not None:
            q[0:2] = xy
        q[2] = self.stand_z + self.config.knee_room * r.height
        cfg.update(q)
        for i, f in enumerate(self.feet):
            rb = cfg.data.xmat[f.body_id].reshape(3, 3)
            self.plant[i] = (cfg.data.xpos[f.body_id, :2].copy(), _yaw(rb @ f.rest_rot.T))
            p, rot = self.foot_pose(i, *self.plant[i])
            self.plant_tasks[i].set_target(mink.SE3.from_rotation_and_translation(
                mink.SO3.from_matrix(rot), p))
            self._held[i] = None
        up = cfg.get_transform_frame_to_world(r.body_map.root, "body")
        self.upright_task.set_target(mink.SE3.from_rotation_and_translation(
            up.rotation(), np.array([*up.translation()[:2], self.stand_z])))
        self._set_support()

    def _set_support(self) -> None:
        """The CoM limit on the planted feet's polygon, and the centring task's target."""
        support = self.support()
        if len(support) >= 3:
            planted = sum(p is not None for p in self.plant)
            n, b, b_zmp, b_dcm = self._shrunk(support, planted == 1)
            both = [i for i, p in enumerate(self.plant) if p is not None]
            rows = len(b)
            if self.dynamic and len(both) == 2 and self.shift is None:
                n, b, b_zmp, b_dcm = self._shared(both, support, n, b, b_zmp, b_dcm)
            else:
                self._share = None
            if not self.dynamic:
                b_zmp = b_dcm = None
            self.com_limit.set_polygon(n, b, b_zmp, b_dcm, extra=len(b) - rows)
        else:
            self.com_limit.set_polygon(None, None)
        self.com_task.target_com[:2] = self._centre(support) if len(support) else 0.0

    def _shared(self, feet: list[int], support: np.ndarray, n, b, b_zmp,
                b_dcm) -> tuple[np.ndarray, ...]:
        """Two half-planes more: across the line between the two soles' centres, the CoM
        (the ZMP, the capture point) stays `share` (`zmp_share`, `dcm_share`) of the way
        in from each, so neither foot is left with (nearly) no load: a foot with none
        lifts at the slightest sway, and the robot rolls over the other's edge."""
        c = self.config

        def line():  # the line between the soles' centres, once per stance (`support`)
            p0, p1 = (self.sole_world(i, *self.plant[i]).mean(axis=0) for i in feet)
            length = float(np.linalg.norm(p1 - p0))
            return p0, p1, (p1 - p0) / max(length, 1e-12), length
        p0, p1, u, length = self._of(support, "line", line)
        if length < 1e-6 or c.share <= 0:
            return n, b, b_zmp, b_dcm
        # Where they come back (both feet planted again, the CoM drawn over one of them
        # before) they start where the CoM is and tighten at share_rate: all at once, the
        # CoM would be thrown across (the G1's hugs fell so).
        t = (u @ (self.com_limit.history[-1] if self.com_limit.history else p0) - u @ p0) / length
        if self._share is None:
            self._share = float(np.clip(min(t, 1 - t) - 0.02, 0.0, c.share))
        else:
            self._share = min(c.share, self._share + c.share_rate * self.com_limit.frame_dt)
        last = self._shared_rows
        made_of = (n, b, b_zmp, b_dcm)  # the stance's own (_shrunk): its line too
        if last is not None and last[1] == self._share and _same(last[0], made_of):
            return last[2]  # the stance's rows, the share at its full value: as before
        rows = np.array([-u, u])

        def lim(share):
            return np.array([-(u @ p0) - share * length, u @ p1 - share * length])
        f = self._share / c.share
        out = (np.concatenate([n, rows]), np.concatenate([b, lim(self._share)]),
               np.concatenate([b_zmp, lim(f * c.zmp_share)]),
               np.concatenate([b_dcm, lim(f * c.dcm_share)]))
        self._shared_rows = (made_of, self._share, out)
        return out

    def share_failed(self) -> None:
        """The share's rows could not be met this frame (see _shared): they begin again
        from where the CoM is next frame."""
        self._share = None

    def after_solve(self, cfg: mink.Configuration) -> None:
        """Stand: put the legs and root back exactly on the stance; the CoM margin."""
        if self.legs == "stand" and self.stance_q is None:
            self.stance_q = cfg.data.qpos.copy()
            self.root_task.set_target(cfg.get_transform_frame_to_world(
                self.robot.body_map.root, "body"))
        elif self.legs == "stand":
            q = cfg.data.qpos
            q[:7] = self.stance_q[:7]
            q[self.leg_qpos] = self.stance_q[self.leg_qpos]
            cfg.update()
        support = self.support()
        com = cfg.data.subtree_com[self.root_body, :2]
        if len(support) >= 3:  # margin(com, support), its edges kept with the stance
            n, b = self._halfplanes(support)
            self.com_margin = float((b - n @ com).min())
        else:
            self.com_margin = None
        self.com_limit.push(com)

    def skip_frames(self) -> set[int]:
        """Body-map frames the IK need not track (stand: the legs' and the pelvis')."""
        if self.legs != "stand":
            return set()
        return self._leg_frames | ({self._pelvis} if self._pelvis is not None else set())
