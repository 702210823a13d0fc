"""What the loop measures, kept apart from what it controls: per-stage timings, latency,
late commands, deadline misses (with the loop thread's CPU time in each), the slowest
tick and the garbage collector's pauses.

A deadline miss = a work tick (one that took frames in or commanded a reactor frame)
whose work took longer than one frame period; a missed tick in which the thread computed
for less than a period (`misses_off_cpu`) spent the rest off the CPU. The first 50 missed
ticks are listed with both figures.
"""

from __future__ import annotations

import time
from collections import defaultdict

import numpy as np

STAGES = ("receive", "model", "retarget", "safety", "sinks", "sinks_idle", "record", "observe", "tick")
MAX_LISTED_MISSES = 50


def percentiles_ms(x) -> dict | None:
    """p50 / p99 / max [ms] and the count of durations `x` [s]; None when empty."""
    if not x:
        return None
    a = np.asarray(x) * 1e3
    return {"p50": round(float(np.percentile(a, 50)), 3), "p99": round(float(np.percentile(a, 99)), 3),
            "max": round(float(a.max()), 3), "n": len(a)}


def _ms(stages: dict[str, float]) -> dict[str, float]:
    return {k: round(v * 1e3, 3) for k, v in stages.items()}


class LoopMetrics:
    def __init__(self, period: float, latency_target: float):
        self.period = period  # [s] the deadline of a tick
        self.latency_target = latency_target  # [s]
        self.timings: dict[str, list[float]] = defaultdict(list)  # per stage [s]
        self.latencies: list[float] = []  # [s] actor frame arrival -> its command
        self.late_commands = 0
        self.deadline_misses = 0
        self.misses_off_cpu = 0
        self.missed: list[dict] = []  # the first MAX_LISTED_MISSES missed ticks
        self.commands = 0
        self.reactor_frames = 0  # that came back from the model
        self.superseded = 0  # reactor frames passed over: a newer one was answerable in the same tick
        self.ticks = 0  # ticks that took actor frames in
        self.work_ticks = 0  # ticks that took frames in or commanded a reactor frame
        self.frames_in = 0
        self.segments = 0
        self.gc_pauses: dict[int, list[float]] = defaultdict(list)  # per generation [s]
        self._gc_t: float | None = None
        self._slowest: tuple = (0.0, None, None, None, None)  # [s], at [s], work tick?, CPU [s], stages [ms]

    def frames(self, n: int) -> None:
        """A tick took `n` actor frames in."""
        self.ticks += 1
        self.frames_in += n

    def command(self, latency: float | None) -> None:
        """A command went to the sinks; `latency` [s] when it answers a known actor frame."""
        self.commands += 1
        if latency is not None:
            self.latencies.append(latency)
            self.late_commands += latency > self.latency_target

    def tick(self, stages: dict[str, float], at: float, seconds: float, cpu: float, work: bool) -> None:
        """One tick's stage durations [s], its start `at` [s into the run], its length and
        the loop thread's CPU time in it [s]."""
        stages["tick"] = seconds
        if seconds > self._slowest[0]:
            self._slowest = (seconds, at, work, cpu, _ms(stages))
        if work:
            self.work_ticks += 1
            if seconds > self.period:
                self.deadline_misses += 1
                self.misses_off_cpu += cpu <= self.period
                if len(self.missed) < MAX_LISTED_MISSES:
                    self.missed.append({"at_s": round(at, 3), "ms": round(seconds * 1e3, 3),
                                        "cpu_ms": round(cpu * 1e3, 3), "stages_ms": _ms(stages)})
        for k, v in stages.items():
            self.timings[k].append(v)

    def gc_callback(self, phase: str, info: dict) -> None:
        """For `gc.callbacks`: times each collection, per generation."""
        if phase == "start":
            self._gc_t = time.perf_counter()
        elif self._gc_t is not None:
            self.gc_pauses[info.get("generation", 0)].append(time.perf_counter() - self._gc_t)
            self._gc_t = None

    def latency_report(self) -> dict:
        return {
            "latency_ms": percentiles_ms(self.latencies),
            "latency_target_ms": round(self.latency_target * 1e3, 1),
            "late_commands": int(self.late_commands),
            "deadline_ms": round(self.period * 1e3, 2),
            "deadline_misses": int(self.deadline_misses),
            "ticks_with_frames": self.ticks,
            "work_ticks": self.work_ticks,
        }

    def tick_report(self) -> dict:
        slowest, at, work, cpu, stages = self._slowest
        return {
            "misses_off_cpu": int(self.misses_off_cpu),
            "missed_ticks": self.missed,
            "slowest_tick": {"ms": round(slowest * 1e3, 3), "at_s": None if at is None else round(at, 3),
                             "work": work, "cpu_ms": None if cpu is None else round(cpu * 1e3, 3),
                             "stages_ms": stages},
            "gc_pauses_ms": {f"gen{g}": percentiles_ms(self.gc_pauses[g]) for g in sorted(self.gc_pauses)},
        }

    def stages_report(self) -> dict:
        return {k: percentiles_ms(self.timings[k]) for k in STAGES if self.timings.get(k)}
