"""Figures of the camera path that need no MediaPipe (`reactor bench capture`): the fit
alone with both hands in view, and a reference timing to scale by."""

from __future__ import annotations

import time

import numpy as np


def reference_matmul3_us() -> float:
    """A 3 x 3 matrix product in numpy [us]: the figure to scale by on a shared machine."""
    a = np.eye(3)
    t = time.perf_counter()
    for _ in range(20000):
        a @ a
    return (time.perf_counter() - t) / 20000 * 1e6


def fit_with_hands(repeats: int, passes: int) -> dict:
    """The fit alone on landmarks with both hands in view (the photographs show none):
    MediaPipe's topology made from the demo clip's actor and reactor by forward
    kinematics, 1 cm of noise; each run fits both `passes` times (a fresh fit each), and
    its p50 and p99 per frame are taken; the medians over the runs, and the best run's
    CPU p50 (on a shared machine the run the others disturbed least)."""
    from controller.data import DEMO_CLIP
    from marrs.data.regennet import list_keys, read_clip
    from marrs.mocap.fit import FitConfig, LandmarkFit
    from marrs.mocap.landmarks import synthetic_landmarks

    clip = read_clip(DEMO_CLIP, list_keys(DEMO_CLIP)[0])
    marks = [synthetic_landmarks(p.astype(np.float64), rng=np.random.default_rng(0), noise=0.01)
             for p in (clip.actor, clip.reactor)]
    p50, p99, cpu = [], [], []
    n = 0
    for _ in range(repeats):
        wall_ms, cpu_ms = [], []
        for _ in range(passes):
            for body, vis, hands in marks:
                fit = LandmarkFit(FitConfig())
                for t in range(len(body)):
                    a, ac = time.perf_counter(), time.thread_time()
                    fit.fit(t / 30, body[t], vis[t], (hands[t, 0], hands[t, 1]))
                    wall_ms.append((time.perf_counter() - a) * 1e3)
                    cpu_ms.append((time.thread_time() - ac) * 1e3)
        n = len(wall_ms)
        p50.append(float(np.median(wall_ms)))
        p99.append(float(np.percentile(wall_ms, 99)))
        cpu.append(float(np.median(cpu_ms)))
    return {"frames_per_run": n, "runs": repeats, "ms_p50": round(float(np.median(p50)), 3),
            "ms_p99": round(float(np.median(p99)), 3), "cpu_ms_p50": round(float(np.median(cpu)), 3),
            "cpu_ms_p50_best_run": round(float(min(cpu)), 3),  # the run least disturbed by a shared machine
            "runs_ms_p50": [round(x, 3) for x in p50], "runs_ms_p99": [round(x, 3) for x in p99]}
