"""The Dynamixel sink: a thread that owns the bus cycle at the sink's rate (125 Hz), each
cycle handing the driver the latest safe command and reading the servos back. The driver
moves the goals toward it under the velocity and acceleration caps over the wall-clock
time of its own writes (controller/bus/driver.py), so the goals on the wire hold the caps
whatever the timing of the loop's commands.

`virtual_bus_sink` builds the "both at once" rig: the real SDK and driver talking, over a
pseudo-terminal, to the virtual XM430 chain whose motors are the simulated robot's joints
(sim/dxl/backend.py), root pinned to the retargeted root.
"""

from __future__ import annotations

import threading
import time
from contextlib import ExitStack

import numpy as np

from controller.bus import DynamixelBus
from controller.bus.errors import BusError
from controller.errors import ControllerError
from controller.safety import SafetyConfig
from dynamixel.servo_table import ServoTable
from sim.dxl import VirtualBus, VirtualChain
from sim.dxl.backend import JointMount, MujocoBackend
from sim.physics import Physics


class BusSink:
    """A controller.stages.Sink: the driver's cycles on their own thread."""

    name = "dynamixel"
    measured = True  # start() returns the robot's real pose
    fall = None  # a real robot's fall is not detected here (no IMU read)

    def __init__(self, bus: DynamixelBus, rate_hz: float = 125.0, loop_hz: float = 30.0,
                 takeover: bool = False, on_cycle=None):
        self.bus, self.period, self.loop_period = bus, 1.0 / rate_hz, 1.0 / loop_hz
        self.takeover = takeover
        self.on_cycle = on_cycle  # called after each cycle (the virtual rig pins its root)
        self.fault: str | None = None
        self.cycles = 0
        self.late_cycles = 0
        self._err_sq, self._err_max, self._n = 0.0, 0.0, 0
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._prev_goal: np.ndarray | None = None
        self._target: np.ndarray | None = None  # the latest safe command [rad]
        self.cycle_ms: list[float] = []
        self._measured: np.ndarray | None = None  # the servos' positions at the last fresh read

    def start(self, q_rest, root_pos, root_quat, now: float) -> np.ndarray:
        self.bus.check_models()
        self.bus.configure(takeover=self.takeover)
        state = self.bus.torque_on()  # holds the present pose
        q0 = np.asarray(state.position, float)
        self._target = q0.copy()
        self._thread = threading.Thread(target=self._run, name="bus-sink", daemon=True)
        self._thread.start()
        return q0

    def command(self, now: float, q, root_pos, root_quat, actor=None) -> None:
        self._target = np.array(q, dtype=float)  # one reference swap: the bus thread reads it whole
        self.last_root = (np.asarray(root_pos), np.asarray(root_quat))

    def _run(self) -> None:
        try:
            self._cycles()
        except BaseException as e:  # noqa: BLE001 - a dead bus thread must stop the session
            self.fault = f"bus thread died: {type(e).__name__}: {e}"

    def _cycles(self) -> None:
        next_t = time.perf_counter()
        while not self._stop.is_set():
            t0 = time.perf_counter()
            goal = self._target
            try:
                state = self.bus.cycle(goal)
            except (BusError, ControllerError) as e:
                self.fault = f"{type(e).__name__}: {e}"
                return
            t1 = time.perf_counter()
            self.cycle_ms.append((t1 - t0) * 1e3)
            if self._prev_goal is not None and state.fresh:
                err = state.position - self._prev_goal  # the goal sent one cycle earlier
                self._err_sq += float(np.mean(err**2))
                self._err_max = max(self._err_max, float(np.abs(err).max()))
                self._n += 1
            self._prev_goal = self.bus.limiter.last  # the goal the driver actually sent
            if state.fresh:
                self._measured = np.asarray(state.position, float)
            self.cycles += 1
            if self.on_cycle is not None:
                self.on_cycle(self)
            next_t += self.period
            if next_t < t1:
                self.late_cycles += 1
                next_t = t1 + self.period
            self._stop.wait(max(0.0, next_t - time.perf_counter()))

    def idle(self, now: float) -> None:
        pass  # the bus thread keeps its own time

    def measured_q(self) -> np.ndarray | None:
        """The servos' positions at the last fresh read [rad] (None before one)."""
        return self._measured

    def torque_off(self, now: float) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
        try:
            self.bus.torque_off()
        except BusError as e:
            self.fault = self.fault or f"torque off: {e}"

    def close(self) -> dict:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
        c = np.array(self.cycle_ms) if self.cycle_ms else np.zeros(1)
        return {"sink": self.name, "rate_hz": 1.0 / self.period, "cycles": self.cycles,
                "late_cycles": self.late_cycles, "fault": self.fault,
                "cycle_ms_p50": round(float(np.percentile(c, 50)), 3),
                "cycle_ms_p99": round(float(np.percentile(c, 99)), 3),
                "tracking_rms_rad": float(np.sqrt(self._err_sq / max(self._n, 1))),
                "tracking_max_rad": self._err_max, "driver": dict(self.bus.stats)}


def bus_caps(safety, rate_hz: float) -> dict:
    """The driver's goal caps from the session's safety config (None: its defaults); one
    write may use up to 2.5 bus periods of motion (a late cycle catches up, a stall does not)."""

    c = safety or SafetyConfig()
    return {"max_velocity": c.max_velocity, "max_acceleration": c.max_acceleration, "max_dt": 2.5 / rate_hz}


class PinnedBackend(MujocoBackend):
    """The simulated joints behind the virtual servos, with the robot's root held on the
    latest commanded root pose at every backend step (the bus drives joints only)."""

    def __init__(self, physics, mounts):
        super().__init__(physics.model, physics.data, mounts)
        self.physics = physics
        self.root: tuple[np.ndarray, np.ndarray] | None = None
        self.lock = threading.Lock()

    def step(self, now, setpoints):
        with self.lock:
            if self.root is not None:
                self.physics.pin_root(*self.root)
            return super().step(now, setpoints)


class VirtualRig:
    """Scene physics + virtual chain + VirtualBus (pty) + DynamixelBus + BusSink: a
    controller.stages.Sink."""

    name = "dynamixel (virtual chain backed by MuJoCo)"
    measured = True
    fall = None  # its simulation holds the root (PinnedBackend): it cannot fall

    def __init__(self, scene, table: ServoTable, rate_hz: float = 125.0, loop_hz: float = 30.0,
                 baud: int = 2_000_000, wire_timing: bool = True, safety=None):
        self.scene = scene
        self.physics = Physics(scene.model, scene.robot)
        mounts = {r.id: JointMount(r.joint, r.direction, r.zero_offset) for r in table}
        self.backend = PinnedBackend(self.physics, mounts)
        self.chain = VirtualChain(table.ids, backend=self.backend, return_delay=1)
        self._stack = ExitStack()
        self.link = self._stack.enter_context(VirtualBus(self.chain, baud=baud if wire_timing else None))
        # reply timeouts as for the SDK's default 16 ms latency timer: a loaded machine that
        # answers a ping late is not taken for a servo missing
        self.bus = self._stack.enter_context(DynamixelBus(self.link.path, baud, table, latency_ms=16.0,
                                                          log=lambda m: None, **bus_caps(safety, rate_hz)))
        self.sink = BusSink(self.bus, rate_hz, loop_hz)
        self.sink.name = "dynamixel (virtual chain backed by MuJoCo)"
        self.frames_qpos: list[np.ndarray] = []
        self.frames_actor: list = []

    @property
    def fault(self) -> str | None:
        return self.sink.fault

    # The loop talks to the rig as to any sink.
    def start(self, q_rest, root_pos, root_quat, now):
        p = self.physics
        with self.backend.lock:
            p.set_joint_positions(q_rest)
            p.set_controls(q_rest)
            p.pin_root(root_pos, root_quat)
            self.backend.root = (np.asarray(root_pos), np.asarray(root_quat))
            p.forward()
        # the virtual servos start where the simulated joints are
        self.chain.update(time.perf_counter())
        return self.sink.start(q_rest, root_pos, root_quat, now)

    def command(self, now, q, root_pos, root_quat, actor=None):
        self.sink.command(now, q, root_pos, root_quat, actor)
        with self.backend.lock:
            self.backend.root = (np.asarray(root_pos), np.asarray(root_quat))
            if actor is not None and self.scene.has_actor:
                self.physics.set_mocap(*self.scene.actor_mocap(actor))
            self.frames_qpos.append(self.physics.qpos())
        self.frames_actor.append(None if actor is None else np.asarray(actor))

    def idle(self, now):
        pass  # the bus thread steps the physics

    def measured_q(self):
        return self.sink.measured_q()

    def torque_off(self, now):
        self.sink.torque_off(now)

    def close(self) -> dict:
        out = self.sink.close()
        self._stack.close()
        return out
