"""The MuJoCo sink: the robot in physics under its joint servos; commands interpolated to
`control_hz` (125 Hz, 4 physics steps each at 500 Hz). Mode "free" (the default for a
robot whose body map names feet: `default_mode`): a free root under gravity, the robot
standing on the floor on its own, its servos with the torque feed-forward of the
measured pose where its body map asks for it (sim/servo.py); a fall (root under half its
starting height or tilted past 60 deg, sim/metrics.py) sets `fall` (when and why), which
stops the loop with its own kind and exit status (controller/stops.py). Mode "pinned"
(`--sim-mode pinned`; a robot without feet): the root held on the retargeted root.
Physics catches up with the loop clock on each command (at most `max_catchup` [s] at
once, so a stalled host does not make it spin), and on the loop's idle ticks (waiting
for the first frame or the model), so no command has to simulate a long wait at once.
The first command places a free robot where its reaction starts (ground position and
heading of the retargeted root). Keeps the configuration and the actor's joint positions
at every command for the video, and the tracking error."""

from __future__ import annotations

import mujoco
import numpy as np

from controller.interpolation import Interpolator
from sim.errors import SimError
from sim.metrics import MetricsRecorder
from sim.physics import Physics
from sim.servo import Servos
from sim.simulate import MODES, default_mode, substeps


def _heading(quat) -> float:
    """The yaw [rad] of a w, x, y, z quaternion's x axis."""
    r = np.zeros(9)
    mujoco.mju_quat2Mat(r, np.asarray(quat, float))
    return float(np.arctan2(r[3], r[0]))


class SimSink:
    """A controller.stages.Sink."""

    name = "sim"
    measured = False  # start() returns the pose it was given

    def __init__(self, scene, control_hz: float = 125.0, loop_hz: float = 30.0,
                 max_catchup: float = 0.25, keep_frames: bool = True, mode: str | None = None):
        self.scene, self.robot = scene, scene.robot
        self.mode = default_mode(scene.robot) if mode is None else mode
        if self.mode not in MODES:
            raise SimError(f"unknown simulation mode {self.mode!r}; modes are: {', '.join(MODES)}")
        self.free = self.mode == "free"
        self.fall: str | None = None  # free root: why and when it fell
        self.physics = Physics(scene.model, scene.robot)
        self.dt_ctrl = 1.0 / control_hz
        self.n_sub = substeps(self.physics.timestep, self.dt_ctrl)
        self.loop_period = 1.0 / loop_hz
        self.max_catchup = max_catchup
        self.keep_frames = keep_frames
        self.frames_qpos: list[np.ndarray] = []
        self.frames_actor: list[np.ndarray | None] = []
        self.fault: str | None = None
        self.limp = False
        self.ticks = 0

    def start(self, q_rest, root_pos, root_quat, now: float) -> np.ndarray:
        p = self.physics
        p.set_joint_positions(q_rest)
        p.pin_root(root_pos, root_quat)
        p.set_controls(q_rest)
        p.forward()
        # a late command ramps over the gap it came after (up to 3 loop periods)
        self.q_interp = Interpolator(q_rest, self.loop_period, 3 * self.loop_period)
        self.root_interp = Interpolator(np.concatenate([root_pos, root_quat]), self.loop_period,
                                        3 * self.loop_period)
        self.metrics = MetricsRecorder(self.scene, p, free=self.free)
        self.servos = Servos(self.scene, p, self.free)
        self.placed = not self.free
        self.t = now
        return p.joint_positions()

    def _place(self, root_pos, root_quat) -> None:
        """Free root: the first command puts the standing robot where its reaction starts
        (the retargeted root's ground position and heading; a real robot is set down
        there before the session), still at rest, before anything has moved it."""
        p = self.physics
        pos, quat = p.root_pose()
        turn = np.zeros(4)
        mujoco.mju_axisAngle2Quat(turn, np.array([0.0, 0.0, 1.0]), _heading(root_quat) - _heading(quat))
        new = np.zeros(4)
        mujoco.mju_mulQuat(new, turn, quat)
        p.pin_root(np.array([root_pos[0], root_pos[1], pos[2]]), new)
        p.forward()
        self.metrics = MetricsRecorder(self.scene, p, free=True)
        self.placed = True

    def command(self, now: float, q, root_pos, root_quat, actor=None) -> None:
        self._advance(now)
        if not self.placed:
            self._place(root_pos, root_quat)
        self.q_interp.push(now, q)
        self.root_interp.push(now, np.concatenate([root_pos, root_quat]))
        if actor is not None and self.scene.has_actor:
            self.physics.set_mocap(*self.scene.actor_mocap(actor))
        if self.keep_frames:
            self.physics.forward()
            self.frames_qpos.append(self.physics.qpos())
            self.frames_actor.append(None if actor is None else np.asarray(actor))

    def idle(self, now: float) -> None:
        """A tick with nothing to command: physics keeps up with the clock anyway, so the
        next command does not have to simulate the whole wait at once."""
        self._advance(now)

    def _advance(self, now: float) -> None:
        p = self.physics
        if now - self.t > self.max_catchup:
            self.t = now - self.max_catchup
        while self.t + self.dt_ctrl <= now:
            self.t += self.dt_ctrl
            q = self.q_interp.sample(self.t)
            root = self.root_interp.sample(self.t)
            quat = root[3:] / np.linalg.norm(root[3:])
            if self.limp:
                self.servos.relax()
            else:
                self.servos.command(q, (root[:3], quat), self.dt_ctrl)
            if self.free:
                p.step(self.n_sub)
            else:
                for _ in range(self.n_sub):
                    p.pin_root(root[:3], quat)
                    p.step()
                p.pin_root(root[:3], quat)
                p.forward()
            if not self.limp:
                self.metrics.update(q, self.n_sub * p.timestep)
                m = self.metrics
                if m.fall_time is not None and self.fall is None:
                    self.fall = f"{m.fall_reason} at {m.fall_time:.2f} s"
            self.ticks += 1

    def measured_q(self) -> np.ndarray:
        """The simulated joints' positions now [rad]."""
        return self.physics.joint_positions()

    def torque_off(self, now: float) -> None:
        self._advance(now)
        self.limp = True  # actuators follow the joints: no torque, only damping

    def close(self) -> dict:
        m = self.metrics.result().as_dict()
        return {"sink": self.name, "mode": self.mode, "control_hz": 1.0 / self.dt_ctrl,
                "ticks": self.ticks, "fell": m["fell"], "fall_time_s": m["fall_time"],
                "fall_reason": m["fall_reason"], "stumble_time_s": m["stumble_time"],
                "stumble_reason": m["stumble_reason"], "foot_tilt_max_deg": m["foot_tilt_max"],
                "stance_slide_m": m["stance_slide"],
                "com_margin_min_m": m["com_margin_min"],
                "tracking_rms_rad": m["tracking_rms"], "tracking_max_rad": m["tracking_max"],
                "limit_hit_ticks": m["limit_hit_ticks"], "self_collision_ticks": m["self_collision_ticks"]}
