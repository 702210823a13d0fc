"""Benchmark: sustained control rate of the driver against a virtual OP3-sized chain.

Each cycle is what the controller does: sync write of Goal Position to every
servo, then a read of Present Current..Present Position (10 bytes) back: SYNC_READ
(a status packet per servo, each after its return delay) or FAST_SYNC_READ (one
status packet for all of them, one return delay). The chain runs in its own process
(python -m sim.dxl) with wire timing at the baud rate, so host and emulator do not
share one interpreter lock. The bound is the wire time of one cycle's packets plus
the servos' return delays.
"""

from __future__ import annotations

import os
import platform
import statistics
import subprocess
import sys
import threading
import time
from importlib.metadata import PackageNotFoundError, version

import numpy as np

from controller.bus.driver import DynamixelBus
from controller.bus.errors import BusError
from controller.bus.wire import cycle_bytes
from dynamixel.control_table import Reg
from dynamixel.protocol import BITS_PER_BYTE
from dynamixel.servo_table import demo_table
from marrs.hardware import describe

READS = ("sync", "fast")  # SYNC_READ, FAST_SYNC_READ


def _proc_cpu_s(pid: int) -> float | None:
    """CPU time [s] (user + system) of a process, from /proc (Linux); None elsewhere."""
    try:
        fields = open(f"/proc/{pid}/stat").read().rsplit(")", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
    except (OSError, ValueError, IndexError):
        return None


class Emulator:
    """`python -m sim.dxl` in a child process; `.path` is its pty."""

    def __init__(self, ids: str, baud: int, return_delay: int, wire_timing: bool = True, batch_us: float = 0.0):
        cmd = [sys.executable, "-m", "sim.dxl", "--ids", ids, "--baud", str(baud),
               "--return-delay", str(return_delay), "--watch-stdin", "--batch-us", str(batch_us)]
        if not wire_timing:
            cmd.append("--no-wire-timing")
        self.proc = subprocess.Popen(cmd, stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
        line = self.proc.stdout.readline()
        if not line.startswith("port "):
            self.close()
            raise BusError(f"virtual chain did not start (said {line!r})")
        self.path = line.split()[1]

    def close(self) -> None:
        if self.proc.poll() is None:
            self.proc.stdin.close()  # --watch-stdin: exits when stdin closes
            try:
                self.proc.wait(timeout=3)
            except subprocess.TimeoutExpired:
                self.proc.terminate()
                self.proc.wait(timeout=3)


def bench_one(baud: int, n: int, seconds: float, runs: int, return_delay: int, latency_ms: float,
              read: str = "sync") -> dict:
    table = demo_table(range(1, n + 1), lower=-1.0, upper=1.0)
    emu = Emulator(f"1-{n}", baud, return_delay)
    try:
        with DynamixelBus(emu.path, baud, table, return_delay=return_delay, latency_ms=latency_ms,
                          max_step=0.05, fast_read=read == "fast", log=lambda _m: None) as bus:
            bus.check_models()
            bus.configure()
            bus.torque_on()
            threads = threading.active_count()
            phase = np.linspace(0, np.pi, n)
            t_start = time.perf_counter()

            def goal():
                return 0.5 * np.sin(2 * np.pi * 0.5 * (time.perf_counter() - t_start) + phase)

            for _ in range(50):  # warm-up
                bus.cycle(goal())
            rates, cycles = [], []
            host_cpu0, emu_cpu0 = time.process_time(), _proc_cpu_s(emu.proc.pid)
            for _ in range(runs):
                count, t0 = 0, time.perf_counter()
                while True:
                    c0 = time.perf_counter()
                    bus.cycle(goal())
                    c1 = time.perf_counter()
                    cycles.append(c1 - c0)
                    count += 1
                    if c1 - t0 >= seconds:
                        break
                rates.append(count / (c1 - t0))
            host_cpu = (time.process_time() - host_cpu0) / len(cycles)
            emu_cpu1 = _proc_cpu_s(emu.proc.pid)
            emu_cpu = None if emu_cpu0 is None or emu_cpu1 is None else (emu_cpu1 - emu_cpu0) / len(cycles)
            stats = dict(bus.stats)
    finally:
        emu.close()
    ct = bus.ct
    b = cycle_bytes(n, ct[Reg.GOAL_POSITION].size, bus._state_span[1], read)
    delays = n if read == "sync" else 1  # return delays before status packets
    wire_s = b["total"] * BITS_PER_BYTE / baud + delays * return_delay * ct.return_delay_unit_s
    hz = statistics.median(rates)
    ms = np.array(cycles) * 1e3
    return {
        "baud": baud,
        "read": {"sync": "SYNC_READ", "fast": "FAST_SYNC_READ"}[read],
        "servos": n,
        "sustained_hz_median": round(hz, 1),
        "sustained_hz_per_run": [round(r, 1) for r in rates],
        "cycle_ms_median": round(float(np.median(ms)), 3),
        "cycle_ms_p99": round(float(np.percentile(ms, 99)), 3),
        "cycles_measured": len(cycles),
        "wire_bytes_per_cycle": b,
        "wire_bound_ms": round(wire_s * 1e3, 3),
        "wire_bound_hz": round(1 / wire_s, 1),
        "fraction_of_bound": round(hz * wire_s, 3),  # sustained rate / bound rate
        "fraction_of_bound_at_median_cycle": round(wire_s / float(np.median(cycles)), 3),
        # CPU per cycle does not depend on how busy the machine is: below the wire time,
        # an idle core would let the cycle approach the bound
        "cpu_ms_per_cycle_host": round(host_cpu * 1e3, 3),
        "cpu_ms_per_cycle_emulator": None if emu_cpu is None else round(emu_cpu * 1e3, 3),
        "retries": stats["retries"],
        "failed_cycles": stats["failed_cycles"],
        "watchdog_trips": stats["watchdog_trips"],
        "host_threads": threads,
    }


def run_bench(bauds=(1_000_000, 2_000_000), n: int = 20, seconds: float = 1.0, runs: int = 5,
              return_delay: int = 1, latency_ms: float = 5.0) -> dict:
    load_before = os.getloadavg()
    results = [bench_one(b, n, seconds, runs, return_delay, latency_ms, read)
               for b in bauds for read in READS]
    load_after = os.getloadavg()
    at2m = {r["read"]: r for r in results if r["baud"] == 2_000_000}
    return {
        "benchmark": "reactor bus bench",
        "cycle": "sync write goal_position (4 B) + SYNC_READ or FAST_SYNC_READ of "
                 "present_current..present_position (10 B), through DynamixelBus.cycle (checks, "
                 "clamp, step cap, retries)",
        "hardware": describe(load_average_1min_before_after=[round(load_before[0], 2),
                                                             round(load_after[0], 2)]),
        "python": platform.python_version(),
        "dynamixel_sdk": _sdk_version(),
        "emulator": "sim.dxl in a child process on a pty, wire timing at the baud rate, "
                    f"return delay {return_delay} x 2 us",
        "processes": "benchmark (main thread + the port thread) and the emulator (one thread)",
        "reply_timeout_latency_ms": latency_ms,
        "runs": runs,
        "seconds_per_run": seconds,
        "results": results,
        "targets": {read: {
            "hz_at_2mbps": r["sustained_hz_median"], "meets_125hz": r["sustained_hz_median"] >= 125,
            "fraction_of_bound_at_2mbps": r["fraction_of_bound"],
            "meets_90pct_of_bound": r["fraction_of_bound"] >= 0.9,
        } for read, r in at2m.items()} or None,
    }


def _sdk_version() -> str:
    try:
        return version("dynamixel-sdk")
    except PackageNotFoundError:
        return "unknown"
