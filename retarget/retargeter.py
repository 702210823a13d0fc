"""The Retargeter: one human frame in, the robot's joint targets and root pose out.

Per frame: validate -> scale the human to the robot -> ground it -> IK (or the direct
fallback) warm started from the previous frame -> fingers -> filter -> clip to the joint
ranges. Grounding, while the IK balances the robot on its feet (follow, stand): the
scaled person's lower foot is put on the robot's floor, at the first frame exactly, then
followed at `ground_speed`; a person whose body is not the skeleton's (the model's
reactor, a clip without its subject's shape) would otherwise float above the floor or
stand in it, where a robot on its feet cannot follow their hands and head. The pinned
IK (no balance) takes the person's height as it comes: the root goes where the pelvis
does.

The object keeps the IK configuration and the filter between calls; `reset()` forgets
both. `step` is the streaming path (causal filter). `run(clip, offline=True)` is the clip
path: per-frame IK unfiltered, then the zero-phase trajectory smoother (`smoothing.py`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import NamedTuple

import mujoco
import numpy as np

from marrs.skeleton import N_JOINTS, N_ROWS, Skeleton
from retarget.direct import DirectMapper
from retarget.errors import RetargetError
from retarget.filtering import OneEuroConfig, OneEuroFilter
from retarget.frames import rotations_to_mujoco
from retarget.hands import HandMapper
from retarget.ik import IKConfig, IKSolver
from retarget.robots import Robot, load_robot
from retarget.scaling import scale_human
from retarget.smoothing import SmootherConfig, smooth_trajectory
from retarget.validate import check_pose, check_positions

METHODS = ("ik", "direct")
ROBOT_FILTER = "robot"  # RetargetConfig.filter: the robot's own tuned filter (body_map.json)
CHUNK = 1800  # frames per chunk of `Retargeter.stream` (a minute at 30 fps)
MARGIN = 90  # frames of overlap either side of an offline chunk's smoothing window


@dataclass(frozen=True)
class RetargetConfig:
    method: str = "ik"  # "ik" | "direct"
    fps: float = 30.0  # motion frame rate [Hz]
    ik: IKConfig = field(default_factory=IKConfig)
    # The output filter: ROBOT_FILTER (the body map's tuned one; its `balance_filter`, where
    # it names one, while the IK balances the robot, and its `stand_filter` in stand), a
    # config, or None (off).
    filter: OneEuroConfig | str | None = ROBOT_FILTER
    # The offline smoother of `run(clip, offline=True)`: ROBOT_FILTER (the body map's
    # tuned one), a config, or None (offline = per-frame IK, unfiltered).
    smoother: SmootherConfig | str | None = ROBOT_FILTER
    # While the IK balances (follow, stand): how fast the ground follows the person's lower
    # foot after the first frame [robot heights per second] (a jump barely moves it; a
    # slow drift of the person's height is taken up); None: not grounded (the scaled
    # person's height as it comes, as in the pinned IK).
    ground_speed: float | None = 0.05


class RobotFrame(NamedTuple):
    q: np.ndarray  # (n,) joint targets [rad], robot joint order
    root_pos: np.ndarray  # (3,) [m] MuJoCo world
    root_quat: np.ndarray  # (4,) w, x, y, z
    targets: np.ndarray  # (F, 3) scaled human targets of the body-map frames [m]


class Trajectory(NamedTuple):
    q: np.ndarray  # (T, n) [rad]
    root_pos: np.ndarray  # (T, 3) [m]
    root_quat: np.ndarray  # (T, 4)
    targets: np.ndarray  # (T, F, 3) [m]
    fps: float

    def qpos(self, robot: Robot) -> np.ndarray:
        """(T, nq) full MuJoCo configurations."""
        out = np.tile(robot.model.qpos0, (len(self.q), 1))
        out[:, 0:3] = self.root_pos
        out[:, 3:7] = self.root_quat
        out[:, robot.qpos_index] = self.q
        return out


class Retargeter:
    def __init__(self, robot: Robot | str, config: RetargetConfig | None = None,
                 skeleton: Skeleton | None = None):
        self.robot = load_robot(robot) if isinstance(robot, str) else robot
        self.config = config or RetargetConfig()
        if self.config.method not in METHODS:
            raise RetargetError(f"unknown retargeting method {self.config.method!r}; "
                                f"methods are: {', '.join(METHODS)}")
        self.skeleton = skeleton or Skeleton.default()
        self.hands = HandMapper(self.robot)
        self.direct = DirectMapper(self.robot) if self.config.method == "direct" else None
        extra = self.direct.human_joints if self.direct else ()
        self.scaled = scale_human(self.robot, self.skeleton, extra_joints=extra)
        self.ik = IKSolver(self.robot, self.config.ik) if self.config.method == "ik" else None
        self.dt = 1.0 / self.config.fps
        n = self.robot.n_joints
        fcfg = self._robot_default("filter", OneEuroConfig)
        balancer = self.ik.balancer if self.ik is not None else None
        if self.config.filter == ROBOT_FILTER and balancer is not None:  # the robot's own
            bm = self.robot.body_map  # while it balances, and in stand
            fcfg = (balancer.legs == "stand" and bm.stand_filter) or bm.balance_filter or fcfg
        self.filter_config: OneEuroConfig | None = fcfg  # the output filter in use (None: off)
        self._filter = OneEuroFilter(self.dt, fcfg) if fcfg is not None else None
        scfg = self._robot_default("smoother", SmootherConfig)
        if scfg is not None and self.config.method != "ik":
            # The direct mapping is not a fit to the targets: smooth it against itself.
            scfg = SmootherConfig(**{**scfg.__dict__, "track_targets": False})
        self._smoother = scfg
        self._root_f = next(i for i, f in enumerate(self.robot.body_map.frames)
                            if f.human == "pelvis")
        self._lo, self._hi = self.robot.joint_limits[:, 0], self.robot.joint_limits[:, 1]
        if self.config.ground_speed is not None and not self.config.ground_speed >= 0:
            raise RetargetError(f"ground_speed must be >= 0 robot heights per second or None; "
                                f"got {self.config.ground_speed!r}")
        self._n = n
        self.reset()

    def _robot_default(self, field: str, kind: type):
        """config.<field>: ROBOT_FILTER = the robot's body map's own, else a `kind` or None."""
        value = getattr(self.config, field)
        if value == ROBOT_FILTER:
            return getattr(self.robot.body_map, field)
        if value is not None and not isinstance(value, kind):
            raise RetargetError(f"{field} must be {ROBOT_FILTER!r}, a {kind.__name__} or None; "
                                f"got {value!r}")
        return value

    def set_skeleton(self, skeleton: Skeleton | None) -> None:
        """Retarget a different subject (their rest skeleton; None: the default one) and
        start again; the IK problem is kept."""
        self.skeleton = skeleton or Skeleton.default()
        extra = self.direct.human_joints if self.direct else ()
        self.scaled = scale_human(self.robot, self.skeleton, extra_joints=extra)
        self.reset()

    def reset(self) -> None:
        """Forget the warm start and the filter state; the next frame is frame 0."""
        self.frame = 0
        self._last_quat = None
        self.ground = 0.0  # [m] taken off the targets' height (see the module doc)
        if self.ik is not None:
            self.ik.reset()
        if self._filter is not None:
            self._filter.reset()

    def step(self, pose_or_positions: np.ndarray) -> RobotFrame:
        """One human frame: a pose (56, 3) (ReGenNet rows) or joint positions (55, 3) [m],
        both in the human y-up world."""
        x = np.asarray(pose_or_positions)
        frame = self.frame
        pose = None
        if x.shape == (N_ROWS, 3):
            pose = check_pose(x, frame)
            targets, rots = self.scaled.targets(pose)
        elif x.shape == (N_JOINTS, 3):
            pos = check_positions(x, frame, self.skeleton, self.scaled.joints)
            targets, rots = self.scaled.targets_from_positions(pos), None
        else:
            raise RetargetError(f"frame {frame}: expected a pose (56, 3) or joint positions "
                                f"(55, 3), got shape {x.shape}")
        targets = self._grounded(targets)
        fingers = self.hands(pose) if pose is not None and len(self.hands) else None
        if fingers is not None and self.ik is not None and self.ik.holds_fingers:
            self.ik.hold(self.hands.qpos_index, fingers)
        q_full = self._solve(pose, targets, rots)
        q = q_full[self.robot.qpos_index]
        root_pos, root_quat = q_full[0:3].copy(), q_full[3:7].copy()
        if fingers is not None:
            q[self.hands.robot_index] = fingers
        if self._last_quat is not None and np.dot(root_quat, self._last_quat) < 0:
            root_quat = -root_quat  # keep the quaternion on one hemisphere for filtering
        if self._filter is not None:
            y = self._filter(np.concatenate([q, root_pos, root_quat]))
            q, root_pos, root_quat = y[:self._n], y[self._n:self._n + 3], y[self._n + 3:]
            root_quat = root_quat / np.linalg.norm(root_quat)
        self._last_quat = root_quat
        self.frame += 1
        return RobotFrame(np.clip(q, self._lo, self._hi), root_pos, root_quat, targets)

    def _grounded(self, targets: np.ndarray) -> np.ndarray:
        """The targets with the person's lower foot on the floor (module doc)."""
        speed = self.config.ground_speed
        balancer = self.ik.balancer if self.ik is not None else None
        if speed is None or balancer is None:
            return targets
        low = balancer.lower_foot(targets)
        if self.frame == 0:
            self.ground = low
        else:
            step = speed * self.robot.height * self.dt
            self.ground += min(max(low - self.ground, -step), step)
        targets[:, 2] -= self.ground  # (a new array each frame: the scaled person's)
        return targets

    def _solve(self, pose, targets, rots) -> np.ndarray:
        if self.ik is not None:
            self.ik.set_targets(targets, rots)
            return self.ik.solve(self.dt, first=self.frame == 0)
        # Direct fallback: joint angles from rotations; the root follows the pelvis target.
        q_full = self.robot.model.qpos0.copy()
        if pose is None:
            raise RetargetError(f"frame {self.frame}: the direct method needs joint rotations "
                                "(a (56, 3) pose), not joint positions")
        _, rot_h = self.scaled.fk(pose)
        q_full[self.robot.qpos_index] = self.direct(rot_h)
        q_full[0:3] = targets[self._root_f]
        q_full[3:7] = _quat(rotations_to_mujoco(rot_h[0]))
        return q_full

    def run(self, clip: np.ndarray, offline: bool = False) -> Trajectory:
        """Retarget a whole clip (T, 56, 3) or (T, 55, 3) from a fresh start.

        offline=False: frame by frame as a stream would (`step`, the causal filter).
        offline=True: per-frame IK without the causal filter, then the zero-phase
        trajectory smoother over the whole clip (no lag; joints clipped to the ranges).
        The result is `stream`'s chunks joined.
        """
        return join(list(self.stream(clip, offline)), self.config.fps, self._n)

    def stream(self, clip, offline: bool = False, chunk: int = CHUNK, margin: int = MARGIN,
               progress=None):
        """`run`'s trajectory as consecutive `Trajectory` chunks of at most `chunk` frames,
        in bounded memory whatever the clip's length (a long clip may be an h5py dataset or
        a memory map: it is read `chunk` frames at a time). `progress(n)` is called with
        the frames retargeted since its last call.

        offline=True smooths overlapping windows, each chunk with `margin` frames of the
        per-frame IK either side: the smoother's influence decays within a few frames
        (its acceleration cost against the anchor, retarget/smoothing.py), so the chunks
        equal the whole-clip solve to well under a micro-radian (tested).
        """
        if chunk < 1 or margin < 0:
            raise RetargetError(f"stream needs chunk >= 1 and margin >= 0 frames; got {chunk}, {margin}")
        if not offline:
            self.reset()
            for start in range(0, len(clip), chunk):
                frames = [self.step(x) for x in np.asarray(clip[start:start + chunk])]
                if progress is not None:
                    progress(len(frames))
                yield _frames_to_trajectory(frames, self.config.fps, self._n)
            return
        causal, self._filter = self._filter, None
        try:
            yield from self._stream_offline(clip, chunk, margin, progress)
        finally:
            self._filter = causal
            self.reset()

    def _stream_offline(self, clip, chunk: int, margin: int, progress):
        """Per-frame IK ahead of the smoother: window [s - margin, e + margin) smoothed,
        frames [s, e) kept."""
        self.reset()
        T = len(clip)
        smoother = self._smoother
        if smoother is None:
            margin = 0
        lim = self.ik.collision_limit if self.ik is not None else None
        collisions = (lim.geom_id_pairs, self.ik.min_collision_distance) if lim is not None else None
        buf: list[RobotFrame] = []  # per-frame IK of frames [buf0, buf0 + len(buf))
        buf0 = done = 0
        for s in range(0, T, chunk):
            e = min(s + chunk, T)
            need = min(e + margin, T)
            for x in np.asarray(clip[buf0 + len(buf):need]):
                buf.append(self.step(x))
            w0 = max(0, s - margin)
            window = _frames_to_trajectory(buf[w0 - buf0:need - buf0], self.config.fps, self._n)
            if smoother is not None:
                window = self._keep_balanced_legs(
                    window, smooth_trajectory(self.robot, window, smoother, collisions))
            yield _slice(window, s - w0, e - w0)
            if progress is not None:
                progress(e - done)
                done = e
            drop = max(0, e - margin) - buf0  # frames no later window reaches
            del buf[:drop]
            buf0 += drop


    def _keep_balanced_legs(self, raw: Trajectory, smoothed: Trajectory) -> Trajectory:
        """With a balancer the legs and root stay as the IK planted them: the smoother
        knows neither the stance nor the CoM (it would let the feet slide)."""
        balancer = self.ik.balancer if self.ik is not None else None
        if balancer is None:
            return smoothed
        legs = [self.robot.joint_index(j) for j in balancer.leg_joints]
        q = smoothed.q.copy()
        q[:, legs] = raw.q[:, legs]
        return smoothed._replace(q=q, root_pos=raw.root_pos, root_quat=raw.root_quat)


def _frames_to_trajectory(frames: list[RobotFrame], fps: float, n: int) -> Trajectory:
    return Trajectory(
        q=np.array([f.q for f in frames]).reshape(len(frames), n),
        root_pos=np.array([f.root_pos for f in frames]).reshape(-1, 3),
        root_quat=np.array([f.root_quat for f in frames]).reshape(-1, 4),
        targets=np.array([f.targets for f in frames]),
        fps=fps,
    )


def _slice(traj: Trajectory, a: int, b: int) -> Trajectory:
    return Trajectory(traj.q[a:b], traj.root_pos[a:b], traj.root_quat[a:b], traj.targets[a:b], traj.fps)


def join(chunks: list[Trajectory], fps: float, n: int) -> Trajectory:
    """Consecutive chunks as one trajectory (an empty one for none)."""
    if not chunks:
        return _frames_to_trajectory([], fps, n)
    return Trajectory(*(np.concatenate([getattr(c, f) for c in chunks]) for f in ("q", "root_pos", "root_quat",
                                                                                  "targets")), fps)


def _quat(r: np.ndarray) -> np.ndarray:
    q = np.empty(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(r).reshape(9))
    return q
