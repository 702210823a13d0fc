"""The soak: `reactor run`'s session for a long time under hostile conditions, back to back.

Each session streams the demo clip over UDP at 30 Hz into the real controller (shipped
model in its worker process, op3, the `virtual` sink: the real SDK and driver on the
virtual XM430 chain backed by MuJoCo, with wire timing) and records it. Throughout,
hostile datagrams (controller/sources/fuzz.py, valid e-stop and end commands left out) go
to the same port.
On a seeded schedule each session also gets bus reply faults within the error budget
(dropped, corrupted, delayed replies) and ends one of four ways: its time limit, an
e-stop packet, the model worker killed (SIGKILL), or a servo hardware error (overload).

Counted over every session, each of which must be 0:
- crashes: `run_session` raised anything but the package's own error (a bug), or a
  session ended without a stop reason;
- silent thread deaths: a thread of the session (receiver, bus) dead without its fault
  having stopped the session, or a fault left unreported;
- goals outside limits: a Goal Position the chain received outside its Min/Max Position
  Limit;
- rate-limit breaches at the wire: the goals the chain received faster than 4 rad/s over
  50 or 200 ms windows, or 40 rad/s^2 over 100 ms windows (controller/bus/wire.py);
- lost recording frames: actor frames or commands the loop counted that the recording
  lacks, or a recording without its end line;
- torque left on: a servo with torque on after the session.
Reported beside them: sessions that ended other than scheduled (a safe fault stop the
machine caused, e.g. a model worker starved of CPU past its 5 s answer timeout) and
sessions that could not start (a documented error before the loop: e.g. a servo that
did not answer the start-up check in time), each with its reason; sessions started,
commands per started session, the start-up time (the model worker loading, the servos
checked and configured) and the load average at each session's start. The stream starts
with the loop, not before. `passed` needs every total 0 and at least half the sessions
started.
"""

from __future__ import annotations

import itertools
import os
import signal
import socket
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

from controller import session_options as so
from controller.bus.wire import chain_goals, wire_report
from controller.loop_bench import free_port
from controller.safety import SafetyConfig
from controller.session import run_session
from controller.sinks.bus import VirtualRig
from controller.sinks.recorder import read_recording
from controller.sources import frame as wire
from controller.sources import fuzz
from controller.sources.replay import load_actor
from dynamixel.control_table import Reg
from dynamixel.protocol import HardwareError
from marrs.errors import ReactorError
from marrs.hardware import describe

ENDINGS = ("time limit", "estop packet", "worker kill", "hardware fault")
EXPECTED = {"time limit": "time limit", "estop packet": "estop: stream command",
            "worker kill": "fault: ModelWorkerError", "hardware fault": "fault: dynamixel"}


class _Traffic:
    """The actor stream (binary and JSON frames) and hostile datagrams, to one port."""

    def __init__(self, port: int, actor: np.ndarray, seed: int, fuzz_hz: float):
        self.addr = ("127.0.0.1", port)
        self.actor, self.fuzz_hz = actor, fuzz_hz
        # the valid commands among them (e-stop, end of stream) are not hostile: the schedule
        # sends its own e-stops, and an end would end the session early
        self.hostile = (d for d in fuzz.packets(seed) if fuzz.command_kind(d) is None)
        self.stop = threading.Event()
        self.frames = self.fuzzed = 0
        self.seq = 0
        self._threads = [threading.Thread(target=f, daemon=True) for f in (self._stream, self._fuzz)]

    def start(self):
        for t in self._threads:
            t.start()
        return self

    def _stream(self):
        tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        t0 = time.perf_counter()
        while not self.stop.is_set():
            pose = self.actor[self.seq % len(self.actor)]
            now = time.perf_counter()
            data = wire.encode_json(self.seq, now, pose) if self.seq % 7 == 0 else wire.encode(self.seq, now, pose)
            tx.sendto(data, self.addr)
            self.seq += 1
            self.frames += 1
            self.stop.wait(max(0.0, t0 + self.frames / 30.0 - time.perf_counter()))
        tx.close()

    def _fuzz(self):
        tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        while not self.stop.wait(1.0 / self.fuzz_hz):
            tx.sendto(next(self.hostile), self.addr)
            self.fuzzed += 1
        tx.close()

    def estop(self):
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as tx:
            tx.sendto(wire.encode_command(wire.KIND_ESTOP, self.seq, time.perf_counter()), self.addr)

    def close(self):
        self.stop.set()
        for t in self._threads:
            if t.ident is not None:
                t.join(timeout=2.0)


def _schedule(rng: np.random.Generator, session_s: float) -> tuple[str, float, list[tuple[float, str, int]]]:
    """(ending, its time [s], reply faults [(time, kind, servo id)]) for one session."""
    ending = ENDINGS[int(rng.choice(len(ENDINGS), p=[0.4, 0.2, 0.2, 0.2]))]
    at = session_s if ending == "time limit" else float(rng.uniform(0.3, 0.9) * session_s)
    faults = sorted((float(rng.uniform(0.05, 0.95) * session_s), str(rng.choice(["drop", "corrupt", "delay"])),
                     int(rng.integers(1, 21))) for _ in range(int(rng.integers(3, 9))))
    return ending, at, faults


def _inject(loop_box: dict, t0: float, ending: str, at: float, faults, traffic: _Traffic,
            done: threading.Event, injected: dict) -> None:
    """Runs beside the session: reply faults, then the scheduled ending."""
    while "loop" not in loop_box and not done.is_set():
        time.sleep(0.05)
    if done.is_set():
        return
    loop = loop_box["loop"]
    rig = next(s for s in loop.sinks if isinstance(s, VirtualRig))
    events = [(t, kind, i) for t, kind, i in faults] + ([] if ending == "time limit" else [(at, ending, 0)])
    for t, kind, i in sorted(events):
        while not done.is_set() and time.perf_counter() - loop_box["t0"] < t:
            time.sleep(0.02)
        if done.is_set():
            return
        if kind == "drop":
            rig.chain.faults.drop(i, 2)
        elif kind == "corrupt":
            rig.chain.faults.corrupt(i, 2)
        elif kind == "delay":
            rig.chain.faults.delay(i, 0.02, 2)
        elif kind == "estop packet":
            traffic.estop()
        elif kind == "worker kill":
            os.kill(loop.reactor.pid, signal.SIGKILL)
        elif kind == "hardware fault":
            rig.chain.inject(i or 1, HardwareError.OVERLOAD, time.perf_counter())
        injected[kind] = injected.get(kind, 0) + 1


def _check_session(report: dict, rig, record: Path, ending: str) -> dict:
    """The per-session figures (each must be 0)."""
    out = {"crashes": 0, "silent_thread_deaths": 0, "goals_outside_limits": 0, "wire_breaches": 0,
           "lost_recording_frames": 0, "torque_left_on": 0}
    stopped = report["stopped_by"] or ""
    if not stopped:
        out["crashes"] += 1
    elif not stopped.startswith(EXPECTED[ending]):
        out["unscheduled_stop"] = stopped
    src = report["source"]
    if not src.get("receiver_alive", True) or src.get("fault"):
        out["silent_thread_deaths"] += not stopped.startswith("fault: udp")
    for s in report["sinks"]:
        if s.get("fault") and not stopped.startswith("fault: "):
            out["silent_thread_deaths"] += 1
    for servo in rig.chain.servos.values():
        lo, hi = servo.get(Reg.MIN_POSITION_LIMIT), servo.get(Reg.MAX_POSITION_LIMIT)
        out["goals_outside_limits"] += sum(not lo <= g <= hi for _, g in servo.goal_log)
        out["torque_left_on"] += servo.get(Reg.TORQUE_ENABLE) != 0
    t, g = chain_goals(rig.chain, rig.bus.table)
    c = SafetyConfig()
    wire = wire_report(t, g, c.max_velocity, c.max_acceleration)
    out["wire_breaches"] = wire["breaches"]
    out["wire"] = wire
    rec = read_recording(record)
    out["lost_recording_frames"] = (max(report["frames_in"] - len(rec.actor), 0)
                                    + max(report["commands"] - len(rec.q), 0) + (rec.end is None))
    return out


def soak(minutes: float, session_s: float = 90.0, seed: int = 0, fuzz_hz: float = 50.0, workdir: str | None = None,
         progress=None) -> dict:
    """Run sessions back to back for `minutes`; the figures summed, and each session's."""
    actor, _ = load_actor(str(Path(__file__).parent / "data" / "demo_actor.h5"), None)
    rng = np.random.default_rng(seed)
    work = Path(workdir or tempfile.mkdtemp(prefix="reactor-soak-"))
    work.mkdir(parents=True, exist_ok=True)
    totals = {"crashes": 0, "silent_thread_deaths": 0, "goals_outside_limits": 0, "wire_breaches": 0,
              "lost_recording_frames": 0, "torque_left_on": 0}
    sessions, injected = [], {}
    counts = {"frames_sent": 0, "hostile_datagrams": 0, "frames_in": 0, "commands": 0, "rejected": 0,
              "bus_cycles": 0, "bus_failed_cycles": 0, "goal_writes": 0}
    t_start = time.perf_counter()
    for k in itertools.count():
        left = minutes * 60 - (time.perf_counter() - t_start)
        if left <= 10:
            break
        length = min(session_s, left)
        ending, at, faults = _schedule(rng, length)
        port = free_port()
        record = work / f"session{k:03d}.jsonl"
        # the stream starts with the loop: frames sent while the session starts (the model
        # worker loading, the servos being configured) would only fill the socket's buffer
        traffic = _Traffic(port, actor, seed * 1000 + k, fuzz_hz)
        box: dict = {}
        done = threading.Event()
        t_call = time.perf_counter()

        def on_loop(loop, box=box, traffic=traffic):
            box["t0"] = time.perf_counter()
            box["loop"] = loop
            traffic.start()
        inj = threading.Thread(target=_inject, args=(box, 0.0, ending, at, faults, traffic, done, injected),
                               daemon=True)
        inj.start()
        opts = so.SessionOptions(source=so.SourceOptions(f"udp://127.0.0.1:{port}"), robot="op3",
                                 model=so.ModelOptions(seed=k), sinks=so.SinkOptions(("virtual",)),
                                 outputs=so.OutputOptions(record=str(record)), run=so.RunOptions(max_seconds=length))
        entry = {"session": k, "ending": ending, "at_s": round(at, 1), "reply_faults": len(faults),
                 "load_1min": round(os.getloadavg()[0], 2)}
        try:
            report, rig = run_session(opts, on_loop=on_loop)
        except Exception as e:  # noqa: BLE001 - a crash is what the soak counts
            done.set()
            traffic.close()
            entry["start_s"] = round(time.perf_counter() - t_call, 2)  # until it failed
            if isinstance(e, ReactorError):  # documented: an error before the loop ran (exit 2)
                entry["start_failure"] = f"{type(e).__name__}: {e}"[:300]
            else:
                totals["crashes"] += 1
                entry["crash"] = f"{type(e).__name__}: {e}"[:300]
            sessions.append(entry)
            if progress is not None:
                progress(k, entry, totals)
            continue
        done.set()
        traffic.close()
        inj.join(timeout=2.0)
        if "t0" in box:
            entry["start_s"] = round(box["t0"] - t_call, 2)
        figures = _check_session(report, rig, record, ending)
        for key in totals:
            totals[key] += figures[key]
        sink = report["sinks"][0]
        counts["frames_sent"] += traffic.frames
        counts["hostile_datagrams"] += traffic.fuzzed
        counts["frames_in"] += report["frames_in"]
        counts["commands"] += report["commands"]
        counts["rejected"] += report["source"].get("rejected_total", 0)
        counts["bus_cycles"] += sink.get("cycles", 0)
        counts["bus_failed_cycles"] += sink.get("driver", {}).get("failed_cycles", 0)
        counts["goal_writes"] += figures["wire"]["writes"]
        entry.update(stopped_by=report["stopped_by"], exit_status=report["exit_status"],
                     seconds=report["seconds"], frames_in=report["frames_in"], commands=report["commands"],
                     **{key: figures[key] for key in totals}, wire=figures["wire"],
                     **({"unscheduled_stop": figures["unscheduled_stop"]} if "unscheduled_stop" in figures else {}))
        sessions.append(entry)
        record.unlink(missing_ok=True)  # checked; a soak of hours would fill the disk
        if progress is not None:
            progress(k, entry, totals)
    return {"hardware": describe(threads=1), "minutes": round((time.perf_counter() - t_start) / 60, 2),
            "seed": seed, "fuzz_hz": fuzz_hz, "session_s": session_s, "injected": injected,
            **summarize(sessions, counts, totals)}


def summarize(sessions: list[dict], counts: dict, totals: dict) -> dict:
    """The soak's figures over its sessions. A session that did not start (a documented
    error before its loop ran) is counted with its reason; `passed` needs every total 0
    and at least half the sessions started (a soak whose sessions mostly never ran
    proves nothing, whatever its totals)."""
    started = [s for s in sessions if "start_failure" not in s and "crash" not in s]
    start_s = sorted(s["start_s"] for s in started if "start_s" in s)
    loads = sorted(s["load_1min"] for s in sessions if "load_1min" in s)
    all_zero = not any(totals.values())
    return {"sessions": len(sessions), "sessions_started": len(started),
            "sessions_not_started": len(sessions) - len(started),
            "commands_per_started_session": round(counts["commands"] / len(started), 1) if started else 0.0,
            "start_s_median_max": [start_s[len(start_s) // 2], start_s[-1]] if start_s else None,
            "load_1min_min_median_max": [loads[0], loads[len(loads) // 2], loads[-1]] if loads else None,
            "endings": {e: sum(s["ending"] == e for s in sessions) for e in ENDINGS},
            **counts, "totals": totals, "all_zero": all_zero,
            "passed": all_zero and 2 * len(started) >= len(sessions) > 0,
            "unscheduled_stops": [s["unscheduled_stop"] for s in sessions if "unscheduled_stop" in s],
            "start_failures": [s["start_failure"] for s in sessions if "start_failure" in s],
            "per_session": sessions}
