"""The retargeting benchmark's figures (`reactor bench retarget`): speed per frame of
`Retargeter.step` and of its IK solve (wall clock and thread CPU time, several runs: each,
their medians and the quietest), the offline smoother's CPU time, and quality (keypoint
error after scaling, limit violations, jitter of each smoothing mode against unfiltered
IK, clean and with pose noise). The simulation's speed is sim/bench.py's."""

from __future__ import annotations

import os
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
from tqdm import tqdm

from marrs.data.clips import ClipSkeletons
from marrs.data.labels import parse_label
from marrs.data.regennet import iter_clips
from marrs.hardware import describe
from marrs.skeleton import JOINT_INDEX, Skeleton
from retarget.ik import IKConfig
from retarget.quality import evaluate, jitter, keypoint_error
from retarget.retargeter import RetargetConfig, Retargeter, Trajectory
from retarget.smoothing import smooth_trajectory


def builtin_motion(frames: int = 300):
    """A standing person waving, reaching and bending (T, 56, 3), 30 fps."""


    t = np.arange(frames) / 30.0
    pose = np.zeros((frames, 56, 3))
    pose[:, 55, 1] = Skeleton.default().pelvis_standing_height()
    J = JOINT_INDEX
    pose[:, J["left_shoulder"], 2] = -1.2 + 0.6 * np.sin(1.3 * t)
    pose[:, J["right_shoulder"]] = np.stack([0 * t, 0.9 + 0.5 * np.sin(0.9 * t), 0.8 + 0 * t], 1)
    pose[:, J["right_elbow"], 1] = 0.8 + 0.6 * np.sin(2.1 * t)
    pose[:, J["left_elbow"], 1] = -0.5 - 0.4 * np.sin(1.7 * t)
    for side in ("left", "right"):
        d = 0.25 * (1 - np.cos(0.8 * t))
        pose[:, J[f"{side}_hip"], 0] = -d
        pose[:, J[f"{side}_knee"], 0] = 2 * d
        pose[:, J[f"{side}_ankle"], 0] = -d
    pose[:, 55, 1] -= 0.81 * (1 - np.cos(0.25 * (1 - np.cos(0.8 * t))))
    pose[:, 0, 1] = 0.4 * np.sin(0.5 * t)
    pose[:, J["spine2"], 0] = 0.2 * np.sin(0.6 * t)
    return pose.astype(np.float32)


def pick_clips(data: str | None, per_class: int = 4, limit: int = 0) -> list[tuple]:
    """[(key, reactor (T, 56, 3), reactor Skeleton | None)]: the first `per_class` clips of
    each class of a ReGenNet file (0: all; at most `limit` in all, 0: no limit), each with
    its subject's skeleton where the file knows it; without `data`, the built-in motion."""
    if not data:
        return [("builtin", builtin_motion(), None)]

    skeletons = ClipSkeletons(Path(data))
    out, taken = [], {}
    for clip in iter_clips(data):
        cls = clip.key[-4:]
        if per_class and taken.get(cls, 0) >= per_class:
            continue
        taken[cls] = taken.get(cls, 0) + 1
        out.append((clip.key, clip.reactor, skeletons(clip.key)[1]))
        if limit and len(out) >= limit:
            break
    return out


def machine() -> dict:
    """What the figures were measured on (the bench runs one thread)."""

    return describe(threads=1, thread_env={k: os.environ[k] for k in (
        "OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS") if k in os.environ})


def ik_overrides(collisions: bool | None) -> dict:
    """RetargetConfig keywords for --collisions / --no-collisions (None: the robot's)."""

    return {} if collisions is None else {"ik": IKConfig(collision_avoidance=collisions)}


def _timing(robot, motion, frames: int, ik=None) -> dict:
    """One timing run per method: wall and CPU time per frame [ms]."""


    out = {}
    for method in ("ik", "direct"):
        rt = Retargeter(robot, RetargetConfig(method=method, **ik_overrides(ik)))
        step_t, step_c, ik_t = [], [], []
        rt.step(motion[0])  # the first frame converges from scratch; not timed
        load0 = os.getloadavg()[0]
        for i in range(frames):
            x = motion[1 + i % (len(motion) - 1)]
            t0, c0 = time.perf_counter(), time.thread_time()
            rt.step(x)
            step_c.append(time.thread_time() - c0)
            step_t.append(time.perf_counter() - t0)
            if rt.ik is not None:
                ik_t.append(rt.ik.solve_seconds)
        s, c = np.array(step_t) * 1e3, np.array(step_c) * 1e3
        res = {"step_ms_p50": float(np.percentile(s, 50)), "step_ms_p99": float(np.percentile(s, 99)),
               "frames_per_s": float(1e3 / s.mean()),
               "cpu_ms_p50": float(np.percentile(c, 50)), "cpu_ms_p99": float(np.percentile(c, 99)),
               "frames_per_cpu_s": float(1e3 / c.mean()),
               "load_average_1min": round((load0 + os.getloadavg()[0]) / 2, 2)}
        if ik_t:
            k = np.array(ik_t) * 1e3
            res |= {"ik_ms_p50": float(np.percentile(k, 50)), "ik_ms_p99": float(np.percentile(k, 99))}
        out[method] = res
    return out


def timings(robot, motion, frames: int, repeats: int, ik=None) -> dict:
    """`repeats` runs; per figure the median over runs, and the quietest run (lowest
    median step time: other processes on the machine only ever slow a run down)."""

    runs = [_timing(robot, motion, frames, ik) for _ in range(max(1, repeats))]
    out = {}
    for method in runs[0]:
        per = [r[method] for r in runs]
        out[method] = {
            "median": {k: float(np.median([p[k] for p in per])) for k in per[0]},
            "quietest": min(per, key=lambda p: p["step_ms_p50"]),
            "runs": per,
        }
    return out


def causal_from(rt: Retargeter, raw: Trajectory) -> Trajectory:
    """What `rt.run(clip)` (the streaming path, `step` with its causal filter) gives,
    from the same clip's unfiltered per-frame IK `raw`: the IK does not see the filter
    (its warm start is its own last solution), so one IK pass serves both."""
    f = rt._filter
    if f is None:
        return raw
    f.reset()
    n, lo, hi = raw.q.shape[1], rt.robot.joint_limits[:, 0], rt.robot.joint_limits[:, 1]
    q, pos, quat = np.empty_like(raw.q), np.empty_like(raw.root_pos), np.empty_like(raw.root_quat)
    last = None
    for t in range(len(raw.q)):
        rq = raw.root_quat[t]
        if last is not None and np.dot(rq, last) < 0:
            rq = -rq
        y = f(np.concatenate([raw.q[t], raw.root_pos[t], rq]))
        q[t], pos[t] = np.clip(y[:n], lo, hi), y[n:n + 3]
        quat[t] = last = y[n + 3:] / np.linalg.norm(y[n + 3:])
    f.reset()
    return raw._replace(q=q, root_pos=pos, root_quat=quat)


def clip_trajectories(rt: Retargeter, direct: Retargeter, motion: np.ndarray,
                      skeleton) -> tuple[dict[str, Trajectory], float]:
    """The four modes of one clip from one IK pass of `rt`: unfiltered, causal
    (`causal_from`), offline (the smoother on the unfiltered IK, as `run(clip,
    offline=True)`), direct; and the IK pass's thread CPU time [s]."""
    rt.set_skeleton(skeleton)
    direct.set_skeleton(skeleton)
    causal, rt._filter = rt._filter, None  # as run(offline=True) does
    try:
        c0 = time.thread_time()
        raw = rt.run(motion)
        cpu = time.thread_time() - c0
    finally:
        rt._filter = causal
    lim = rt.ik.collision_limit
    collisions = (lim.geom_id_pairs, rt.ik.min_collision_distance) if lim is not None else None
    trajs = {"unfiltered": raw, "causal": causal_from(rt, raw),
             "offline": (smooth_trajectory(rt.robot, raw, rt._smoother, collisions)
                         if rt._smoother is not None else raw),
             "direct": direct.run(motion)}
    return trajs, cpu


def class_label(key: str) -> str:
    try:
        return f"A{parse_label(key) + 1:03d}"
    except Exception:
        return "?"


def _clip_rows(robot, clips, indices, noise, seed, ik, hook_factory, position=0) -> dict:
    """Per-clip figures of `clips[i]` for i in `indices` (one worker's share)."""
    kw = ik_overrides(ik)
    rt = Retargeter(robot, RetargetConfig(**kw))
    direct = Retargeter(robot, RetargetConfig(method="direct"))
    hand = [robot.joint_index(f.joint) for f in robot.body_map.fingers]
    body = np.setdiff1d(np.arange(robot.n_joints), hand)
    hook = hook_factory(robot) if hook_factory is not None else None
    out = {"rows": {}, "classes": [], "frames": [], "violations": 0, "ik_cpu": 0.0}
    for i in tqdm(indices, desc=f"{robot.name}: clips", unit="clip", leave=False,
                  disable=None, position=position):
        key, clean, skeleton = clips[i]
        motion = clean
        if noise > 0:  # seeded per clip: the same noise whatever the number of workers
            motion = clean.copy()
            rng = np.random.default_rng([seed, i])
            motion[:, :22] += rng.normal(scale=noise, size=motion[:, :22].shape)
        trajs, cpu = clip_trajectories(rt, direct, motion, skeleton)
        out["ik_cpu"] += cpu
        plain = replace(rt.scaled, arm_abduction=0.0)
        asked = plain.targets(motion)[0]
        truth = plain.targets(clean)[0] if noise > 0 else None
        for mode, traj in trajs.items():
            q = evaluate(robot, traj._replace(targets=asked))
            out["violations"] += q.limit_violations
            row = [q.keypoint_error, q.jitter, jitter(traj.q[:, body], traj.fps)]
            if truth is not None:
                row.append(keypoint_error(robot, traj._replace(targets=truth))[0])
            out["rows"].setdefault(mode, []).append(row)
        if hook is not None:
            hook(key, trajs)
        out["classes"].append(class_label(key))
        out["frames"].append(len(motion))
    out["collision_fallbacks"] = rt.ik.collision_fallbacks if rt.ik is not None else 0
    out["collision_avoidance"] = rt.ik.collision_limit is not None
    out["hook"] = hook.result() if hook is not None else None
    return out


_JOB: tuple | None = None  # the work a forked worker reads (its share is an index range)


def _worker(job):
    position, indices = job
    return _clip_rows(*_JOB[:2], indices, *_JOB[2:], position=position)


def quality(robot, clips, noise: float = 0.0, seed: int = 0, ik=None, hook=None,
            workers: int = 1) -> dict:
    """Quality of each mode on the clips: unfiltered per-frame IK, the causal (streaming)
    filter, the offline (whole-clip) smoother, the direct fallback. Means are weighted by
    frames; with noise, errors also against the clean motion. Keypoint errors are
    against the scaled human without the body map's `arm_abduction` (what the robot
    was asked to follow), so that offset's cost shows.

    `hook(robot)`, where given, makes an object called with `(key, trajectories)` per
    clip whose `result()` is a dict of figures summed over clips (the simulation's:
    sim/bench.py), under "per_clip". `workers` > 1: the clips shared among forked
    processes (the figures do not depend on it)."""
    global _JOB
    parts = np.array_split(np.arange(len(clips)), max(1, min(workers, len(clips))))
    if len(parts) == 1:
        results = [_clip_rows(robot, clips, parts[0], noise, seed, ik, hook)]
    else:
        import multiprocessing

        _JOB = (robot, clips, noise, seed, ik, hook)
        try:
            with multiprocessing.get_context("fork").Pool(len(parts)) as pool:
                results = pool.map(_worker, list(enumerate(parts)))
        finally:
            _JOB = None
    modes = list(results[0]["rows"])
    acc = {m: [r for res in results for r in res["rows"][m]] for m in modes}
    classes = [c for res in results for c in res["classes"]]
    frames = [f for res in results for f in res["frames"]]
    ik_cpu = sum(res["ik_cpu"] for res in results)
    w = np.array(frames, float) / sum(frames)  # frame-weighted means
    mean = {m: w @ np.array(v) for m, v in acc.items()}
    base = mean["unfiltered"]

    def mode_entry(m):
        per_class: dict[str, list] = {}
        for c, row in zip(classes, acc[m], strict=True):
            per_class.setdefault(c, []).append(row[0])
        e = {"keypoint_error": float(mean[m][0]), "keypoint_error_m": float(mean[m][0] * robot.height),
             "jitter": float(mean[m][1]), "jitter_body": float(mean[m][2]),
             "keypoint_error_per_class": {k: float(np.mean(v)) for k, v in sorted(per_class.items())}}
        if m != "unfiltered":
            e |= {"jitter_ratio": float(base[1] / mean[m][1]) if mean[m][1] else None,
                  "jitter_ratio_body": float(base[2] / mean[m][2]) if mean[m][2] else None,
                  "keypoint_error_change": float(mean[m][0] / base[0] - 1) if base[0] else None}
        if noise > 0:
            e["keypoint_error_vs_clean"] = float(mean[m][3])
            if m != "unfiltered":
                e["keypoint_error_vs_clean_change"] = float(mean[m][3] / base[3] - 1)
        return e

    out_modes = {m: mode_entry(m) for m in modes}
    c = out_modes["causal"]
    out = {"clips": len(clips), "frames": int(sum(frames)),
           "subject_skeletons": sum(sk is not None for _, _, sk in clips),
           "collision_avoidance": results[0]["collision_avoidance"],
           "arm_abduction": robot.body_map.arm_abduction,
           "limit_violations": int(sum(res["violations"] for res in results)),  # every mode, every frame
           # the per-frame IK over every clip, thread CPU time (load shows in it less)
           "ik_frames_per_cpu_s": float(sum(frames) / ik_cpu) if ik_cpu else None,
           "collision_fallbacks": int(sum(res["collision_fallbacks"] for res in results)),
           "workers": len(parts),
           "modes": out_modes,
           # The figures of earlier versions of this report: the causal filter's.
           "keypoint_error": c["keypoint_error"], "keypoint_error_m": c["keypoint_error_m"],
           "keypoint_error_unfiltered": out_modes["unfiltered"]["keypoint_error"],
           "keypoint_error_direct": out_modes["direct"]["keypoint_error"],
           "jitter": c["jitter"], "jitter_unfiltered": out_modes["unfiltered"]["jitter"],
           "jitter_ratio": c["jitter_ratio"], "keypoint_error_change": c["keypoint_error_change"],
           "keypoint_error_per_class": c["keypoint_error_per_class"]}
    if hook is not None:
        out["per_clip"] = merge_sums([res["hook"] for res in results])
    if noise > 0:
        out["noise_rad"] = noise
    return out


def merge_sums(parts: list[dict]) -> dict:
    """Sum dicts of numbers (and dicts of them) key by key."""
    out: dict = {}
    for p in parts:
        for k, v in p.items():
            if isinstance(v, dict):
                out[k] = merge_sums([out.get(k, {}), v])
            else:
                out[k] = out.get(k, 0) + v
    return out


def smoother_time(robot, motion, skeleton=None, ik=None) -> dict:
    """CPU time of the offline smoother alone, per frame of the clip [ms]."""

    rt = Retargeter(robot, RetargetConfig(filter=None, **ik_overrides(ik)), skeleton=skeleton)
    traj = rt.run(motion)
    lim = rt.ik.collision_limit
    collisions = (lim.geom_id_pairs, rt.ik.min_collision_distance) if lim is not None else None
    c0 = time.thread_time()
    smooth_trajectory(robot, traj, robot.body_map.smoother, collisions)
    return {"frames": len(motion), "cpu_ms_per_frame": (time.thread_time() - c0) * 1e3 / len(motion)}


def robot_figures(robot, clips: list[tuple], timing_frames: int = 600, repeats: int = 3,
                  noise: float = 0.0, seed: int = 0, collisions: bool | None = None,
                  hook=None, workers: int = 1) -> dict:
    """Timing (on the longest clip, in this process) and quality (on all `clips`, with
    `hook` per clip, over `workers` processes) of one robot."""
    longest = max(clips, key=lambda c: len(c[1]))
    entry = {"timing": timings(robot, longest[1], timing_frames, repeats, collisions)
             | {"offline_smoother": smoother_time(robot, longest[1], longest[2], collisions)},
             "quality": quality(robot, clips, 0.0, seed, collisions, hook, workers)}
    if noise > 0:
        entry["quality_noisy"] = quality(robot, clips, noise, seed, collisions, None, workers)
    return entry
