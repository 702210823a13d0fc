"""Play a retargeted trajectory in physics under position control.

Physics runs at the model's timestep (500 Hz for both robots); commands are the motion
frames resampled to `control_hz` (125 Hz: the OP3 bus cycle), which must divide the
physics rate exactly (30 fps does not divide 500 Hz, so frames are interpolated).
Modes: "pinned" holds the root on the retargeted root trajectory while the joints move
under physics; "free" leaves balance to the robot and reports a fall.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from retarget.retargeter import Trajectory
from sim.errors import SimError
from sim.metrics import MetricsRecorder, SimMetrics
from sim.physics import Physics
from sim.scene import Scene
from sim.servo import Servos

MODES = ("pinned", "free")


def default_mode(robot) -> str:
    """"free" (gravity, the robot stands on its own feet) for a robot whose body map names
    feet, else "pinned"."""
    return "free" if robot.body_map.feet else "pinned"


@dataclass(frozen=True)
class SimConfig:
    mode: str | None = "pinned"  # None: default_mode(robot)
    control_hz: float = 125.0  # [Hz] command rate


class SimResult(NamedTuple):
    qpos: np.ndarray  # (T, nq) state at each motion frame (for rendering)
    q_actual: np.ndarray  # (N, n) joints at each control tick [rad]
    q_command: np.ndarray  # (N, n) [rad]
    metrics: SimMetrics


def substeps(physics_dt: float, control_dt: float) -> int:
    """Physics steps per command; the command period must be a whole number of them."""
    ratio = control_dt / physics_dt
    n = int(round(ratio))
    if n < 1 or abs(ratio - n) > 1e-6 * ratio:
        raise SimError(f"command period {control_dt:.6g} s is not a whole multiple of the "
                       f"physics timestep {physics_dt:.6g} s (ratio {ratio:.4f}); choose a "
                       f"command rate that divides {1 / physics_dt:.6g} Hz")
    return n


def resample(traj: Trajectory, hz: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Joint targets, root positions and quaternions at `hz` by linear interpolation."""
    T = len(traj.q)
    t_src = np.arange(T) / traj.fps
    t = np.arange(int(np.floor(t_src[-1] * hz + 1e-9)) + 1) / hz
    def lerp(x):
        return np.stack([np.interp(t, t_src, x[:, k]) for k in range(x.shape[1])], axis=1)
    quat = lerp(traj.root_quat)
    quat /= np.linalg.norm(quat, axis=1, keepdims=True)
    return lerp(traj.q), lerp(traj.root_pos), quat


def simulate(scene: Scene, traj: Trajectory, actor: np.ndarray | None = None,
             config: SimConfig | None = None, progress=None) -> SimResult:
    """Run `traj` in `scene`. `actor`: (T, 55, 3) joint positions, MuJoCo world, placed.
    `progress(n)`: called now and then with the motion frames simulated since its last call."""
    config = config or SimConfig()
    mode = default_mode(scene.robot) if config.mode is None else config.mode
    if mode not in MODES:
        raise SimError(f"unknown simulation mode {mode!r}; modes are: {', '.join(MODES)}")
    if len(traj.q) < 2:
        raise SimError(f"a trajectory needs at least 2 frames, got {len(traj.q)}")
    physics = Physics(scene.model, scene.robot)
    n_sub = substeps(physics.timestep, 1.0 / config.control_hz)
    q_cmd, root_pos, root_quat = resample(traj, config.control_hz)
    physics.set_joint_positions(traj.q[0])
    physics.pin_root(traj.root_pos[0], traj.root_quat[0])
    if actor is not None and scene.has_actor:
        physics.set_mocap(*scene.actor_mocap(actor[0]))
    physics.forward()
    free = mode == "free"
    servos = Servos(scene, physics, free)
    rec = MetricsRecorder(scene, physics, free=free)
    frame_tick = np.round(np.arange(len(traj.q)) / traj.fps * config.control_hz).astype(int)
    frame_tick = np.minimum(frame_tick, len(q_cmd) - 1)
    states, actual = [], []
    reported = 0
    for k in range(len(q_cmd)):
        servos.command(q_cmd[k], (root_pos[k], root_quat[k]), 1.0 / config.control_hz)
        if free:
            physics.step(n_sub)
        else:
            for _ in range(n_sub):
                physics.pin_root(root_pos[k], root_quat[k])
                physics.step()
            physics.pin_root(root_pos[k], root_quat[k])
            physics.forward()
        rec.update(q_cmd[k], n_sub * physics.timestep)
        states.append(physics.qpos())
        actual.append(physics.joint_positions())
        if progress is not None and (k % 250 == 0 or k == len(q_cmd) - 1):
            done = len(traj.q) if k == len(q_cmd) - 1 else min(int(k / config.control_hz * traj.fps) + 1,
                                                                len(traj.q))
            progress(done - reported)
            reported = done
    qpos = np.array(states)[frame_tick]
    return SimResult(qpos=qpos, q_actual=np.array(actual), q_command=q_cmd,
                     metrics=rec.result())
