"""The retargeting benchmark's figures (`reactor bench retarget`): speed per frame of
`Retargeter.step` and of its IK solve (wall clock and thread CPU time, several runs: each,
their medians and the quietest), the offline smoother's CPU time, and quality (keypoint
error after scaling, limit violations, jitter of each smoothing mode against unfiltered
IK, clean and with pose noise). The simulation's speed is sim/bench.py's."""

from __future__ import annotations

import os
import time
from pathlib import Path

import numpy as np

from marrs.data.clips import ClipSkeletons
from marrs.data.labels import parse_label
from marrs.data.regennet import iter_clips
from marrs.hardware import describe
from marrs.skeleton import JOINT_INDEX, Skeleton
from retarget.ik import IKConfig
from retarget.quality import evaluate, jitter, keypoint_error
from retarget.retargeter import RetargetConfig, Retargeter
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


def quality(robot, clips, noise: float = 0.0, seed: int = 0, ik=None) -> dict:
    """Quality of each mode on the clips: unfiltered per-frame IK, the causal (streaming)
    filter, the offline (whole-clip) smoother, the direct fallback. Means are weighted by
    frames; with noise, errors also against the clean motion."""


    kw = ik_overrides(ik)
    rts = {"unfiltered": Retargeter(robot, RetargetConfig(filter=None, **kw)),
           "causal": Retargeter(robot, RetargetConfig(**kw)),
           "offline": Retargeter(robot, RetargetConfig(**kw)),
           "direct": Retargeter(robot, RetargetConfig(method="direct"))}
    hand = [robot.joint_index(f.joint) for f in robot.body_map.fingers]
    body = np.setdiff1d(np.arange(robot.n_joints), hand)
    rng = np.random.default_rng(seed)
    acc: dict[str, list] = {m: [] for m in rts}
    per_class: dict[str, dict[str, list]] = {}
    frames, violations = [], 0
    for key, clean, skeleton in clips:
        motion = clean
        if noise > 0:
            motion = clean.copy()
            motion[:, :22] += rng.normal(scale=noise, size=motion[:, :22].shape)
        truth = None
        for mode, rt in rts.items():
            rt.set_skeleton(skeleton)
            if truth is None and noise > 0:
                truth = rt.scaled.targets(clean)[0]
            traj = rt.run(motion, offline=mode == "offline")
            q = evaluate(robot, traj)
            violations += q.limit_violations
            row = [q.keypoint_error, q.jitter, jitter(traj.q[:, body], traj.fps)]
            if truth is not None:
                row.append(keypoint_error(robot, traj._replace(targets=truth))[0])
            acc[mode].append(row)
            try:
                label = f"A{parse_label(key) + 1:03d}"
            except Exception:
                label = "?"
            per_class.setdefault(mode, {}).setdefault(label, []).append(q.keypoint_error)
        frames.append(len(motion))
    w = np.array(frames, float) / sum(frames)  # frame-weighted means
    mean = {m: w @ np.array(v) for m, v in acc.items()}
    base = mean["unfiltered"]

    def mode_entry(m):
        e = {"keypoint_error": float(mean[m][0]), "keypoint_error_m": float(mean[m][0] * robot.height),
             "jitter": float(mean[m][1]), "jitter_body": float(mean[m][2]),
             "keypoint_error_per_class": {k: float(np.mean(v))
                                          for k, v in sorted(per_class[m].items())}}
        if m != "unfiltered":
            e |= {"jitter_ratio": float(base[1] / mean[m][1]) if mean[m][1] else None,
                  "jitter_ratio_body": float(base[2] / mean[m][2]) if mean[m][2] else None,
                  "keypoint_error_change": float(mean[m][0] / base[0] - 1) if base[0] else None}
        if noise > 0:
            e["keypoint_error_vs_clean"] = float(mean[m][3])
            if m != "unfiltered":
                e["keypoint_error_vs_clean_change"] = float(mean[m][3] / base[3] - 1)
        return e

    modes = {m: mode_entry(m) for m in rts}
    c = modes["causal"]
    out = {"clips": len(clips), "frames": int(sum(frames)),
           "subject_skeletons": sum(sk is not None for _, _, sk in clips),
           "collision_avoidance": rts["unfiltered"].ik.collision_limit is not None,
           "limit_violations": int(violations),  # every mode, every frame
           "modes": modes,
           # The figures of earlier versions of this report: the causal filter's.
           "keypoint_error": c["keypoint_error"], "keypoint_error_m": c["keypoint_error_m"],
           "keypoint_error_unfiltered": modes["unfiltered"]["keypoint_error"],
           "keypoint_error_direct": modes["direct"]["keypoint_error"],
           "jitter": c["jitter"], "jitter_unfiltered": modes["unfiltered"]["jitter"],
           "jitter_ratio": c["jitter_ratio"], "keypoint_error_change": c["keypoint_error_change"],
           "keypoint_error_per_class": c["keypoint_error_per_class"]}
    if noise > 0:
        out["noise_rad"] = noise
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
                  noise: float = 0.0, seed: int = 0, collisions: bool | None = None) -> dict:
    """Timing (on the longest clip) and quality (on all `clips`) of one robot."""
    longest = max(clips, key=lambda c: len(c[1]))
    entry = {"timing": timings(robot, longest[1], timing_frames, repeats, collisions)
             | {"offline_smoother": smoother_time(robot, longest[1], longest[2], collisions)},
             "quality": quality(robot, clips, 0.0, seed, collisions)}
    if noise > 0:
        entry["quality_noisy"] = quality(robot, clips, noise, seed, collisions)
    return entry
