"""The MuJoCo sink: the robot in physics under position control; commands interpolated to
`control_hz` (125 Hz, 4 physics steps each at 500 Hz). Mode "pinned" (the default): the
root held on the retargeted root. Mode "free" (`--sim-mode free`; None: free for a robot
whose body map names feet): a free root under gravity, standing on the floor on its own;
a fall (root under half its starting height or tilted past 60 deg, sim/metrics.py) sets
`fall` (when and why), which stops the loop with its own kind and exit status
(controller/stops.py). Physics catches up with the loop clock on each command (at most `max_catchup`
[s] at once, so a stalled host does not make it spin), and on the loop's idle ticks (waiting
for the first frame or the model), so no command has to simulate a long wait at once.
Keeps the configuration and the
actor's joint positions at every command for the video, and the tracking error."""

from __future__ import annotations

import numpy as np

from controller.interpolation import Interpolator
from sim.errors import SimError
from sim.metrics import MetricsRecorder
from sim.physics import Physics
from sim.simulate import MODES, default_mode, substeps


class SimSink:
    """A controller.stages.Sink."""

    name = "sim"
    measured = False  # start() returns the pose it was given

    def __init__(self, scene, control_hz: float = 125.0, loop_hz: float = 30.0,
                 max_catchup: float = 0.25, keep_frames: bool = True, mode: str | None = "pinned"):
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
        self.q_interp = Interpolator(q_rest, self.loop_period)
        self.root_interp = Interpolator(np.concatenate([root_pos, root_quat]), self.loop_period)
        self.metrics = MetricsRecorder(self.scene, p, free=self.free)
        self.t = now
        return p.joint_positions()

    def command(self, now: float, q, root_pos, root_quat, actor=None) -> None:
        self._advance(now)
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
            p.set_controls(p.joint_positions() if self.limp else q)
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
                "fall_reason": m["fall_reason"], "stance_slide_m": m["stance_slide"],
                "com_margin_min_m": m["com_margin_min"],
                "tracking_rms_rad": m["tracking_rms"], "tracking_max_rad": m["tracking_max"],
                "limit_hit_ticks": m["limit_hit_ticks"], "self_collision_ticks": m["self_collision_ticks"]}
