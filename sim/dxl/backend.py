"""Where a virtual servo's motor lives: its own kinematic model, or a simulator.

A `MotionBackend` is handed the servos' setpoints (the profile generator's
output, in servo ticks; None = torque off) and the wall-clock time, and gives
back what the motors did. `MujocoBackend` drives position actuators of a MuJoCo
model, so present positions are simulated joint angles.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Protocol

from dynamixel.control_table import load_control_table
from sim.dxl.servo import MotionState
from sim.errors import SimError

_TABLE = load_control_table()
CENTER_TICK = _TABLE.center_tick
RAD_PER_TICK = 2 * math.pi / _TABLE.ticks_per_revolution
TORQUE_PER_AMP = 4.1 / 2.3  # [N m/A]: XM430-W350 stall torque over stall current at 12 V


class MotionBackend(Protocol):
    """Plug-in for simulated motors."""

    def step(self, now: float, setpoints: Mapping[int, float | None]) -> Mapping[int, MotionState]:
        """Advance to wall time `now` [s] driving each servo id to its setpoint [tick]
        (None: limp); return each servo's motion in ticks, tick/s and A."""
        ...


@dataclass(frozen=True)
class JointMount:
    """How a servo sits on a simulated joint: q = direction * shaft + zero_offset [rad]."""

    joint: str
    direction: int = 1
    zero_offset: float = 0.0


class MujocoBackend:
    """Servos on the hinge joints of a MuJoCo model, through its position actuators.

    Stepping catches physics up with wall time (at most `max_lag` [s] per call,
    so a stalled host does not make it run for ever).
    """

    def __init__(self, model, data, mounts: Mapping[int, JointMount], max_lag: float = 0.05):
        import mujoco

        self._mj = mujoco
        self.model, self.data = model, data
        self.mounts = dict(mounts)
        self.max_lag = max_lag
        self._t0: float | None = None
        self._qpos: dict[int, int] = {}
        self._dof: dict[int, int] = {}
        self._act: dict[int, int] = {}
        for dxl_id, mount in self.mounts.items():
            jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, mount.joint)
            if jid < 0:
                names = [model.joint(i).name for i in range(model.njnt)]
                raise SimError(f"servo {dxl_id}: joint {mount.joint!r} not in the model; joints are: {names}")
            acts = [a for a in range(model.nu) if model.actuator_trnid[a, 0] == jid]
            if not acts:
                raise SimError(f"servo {dxl_id}: joint {mount.joint!r} has no actuator")
            self._qpos[dxl_id] = int(model.jnt_qposadr[jid])
            self._dof[dxl_id] = int(model.jnt_dofadr[jid])
            self._act[dxl_id] = acts[0]

    def _ticks_to_q(self, dxl_id: int, ticks: float) -> float:
        m = self.mounts[dxl_id]
        return m.direction * (ticks - CENTER_TICK) * RAD_PER_TICK + m.zero_offset

    def _q_to_ticks(self, dxl_id: int, q: float) -> float:
        m = self.mounts[dxl_id]
        return CENTER_TICK + m.direction * (q - m.zero_offset) / RAD_PER_TICK

    def step(self, now: float, setpoints: Mapping[int, float | None]) -> dict[int, MotionState]:
        d = self.data
        if self._t0 is None:
            self._t0 = now - d.time
        for dxl_id, sp in setpoints.items():
            if dxl_id not in self._act:
                continue
            a = self._act[dxl_id]
            # limp: the position servo follows the joint, so it pushes nothing but damping
            d.ctrl[a] = d.qpos[self._qpos[dxl_id]] if sp is None else self._ticks_to_q(dxl_id, sp)
        target = now - self._t0
        if target - d.time > self.max_lag:
            self._t0 = now - d.time - self.max_lag
            target = d.time + self.max_lag
        while d.time < target:
            self._mj.mj_step(self.model, d)
        out = {}
        for dxl_id in self.mounts:
            q, qd = d.qpos[self._qpos[dxl_id]], d.qvel[self._dof[dxl_id]]
            m = self.mounts[dxl_id]
            force = d.actuator_force[self._act[dxl_id]]
            out[dxl_id] = MotionState(self._q_to_ticks(dxl_id, q), m.direction * qd / RAD_PER_TICK, abs(force) / TORQUE_PER_AMP)
        return out
