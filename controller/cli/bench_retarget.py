"""`reactor bench retarget`: retargeting speed and quality per robot, and simulation speed.

Speed: per-frame times of the whole `Retargeter.step` and of its IK solve alone (p50/p99),
pinned to one CPU core, as wall-clock and as the thread's CPU time (what the frame costs
when other processes share the core), over `--repeats` runs: each run's figures, their
medians and the quietest run. Quality, on the reactors of a ReGenNet file (the synthetic
test split, `--per-class` clips of each class, each with its subject's skeleton when the
dataset's manifest knows it) or a built-in motion: keypoint error after scaling (head,
elbows, wrists, feet; over robot height), limit violations, and jitter (RMS joint
acceleration) of each mode against the unfiltered per-frame IK: the causal filter (what
a stream gets, `Retargeter.step`) and the offline whole-clip smoother (what `reactor
retarget` uses, `Retargeter.run(clip, offline=True)`), as the jitter ratio and the
keypoint error change, on all joints and on the body alone (no fingers), on the clean
reactors and with `--noise` [rad] of Gaussian noise on the body joint rotations (errors
then also against the clean motion). Simulation: simulated seconds per wall-clock
second, pinned and free root, self-collision ticks; "hardware": CPU model, cores and the
one thread the bench runs on, load average before and after.
"""

from __future__ import annotations

import argparse
import json
import os
import time

from controller.cli.robot_option import ROBOT_HELP


def register(bench_subparsers) -> None:
    p = bench_subparsers.add_parser(
        "retarget", help="retargeting speed (p50/p99 per frame) and quality per robot",
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--data", help="ReGenNet HDF5 file whose reactors to use "
                                  "(e.g. the synthetic xsub.test.h5); default: a built-in motion")
    p.add_argument("--robot", "--robots", dest="robots", nargs="+",
                   default=["op3", "g1", "h1", "t1", "humanoid"], help=f"one or more: {ROBOT_HELP}")
    p.add_argument("--clips", type=int, default=0, help="use only the first N clips (0: all)")
    p.add_argument("--per-class", type=int, default=4,
                   help="with --data: the first N clips of each class (0: every clip)")
    p.add_argument("--timing-frames", type=int, default=600, help="frames timed per robot")
    p.add_argument("--repeats", type=int, default=3, help="timing runs per robot")
    p.add_argument("--sim-seconds", type=float, default=4.0)
    p.add_argument("--noise", type=float, default=0.02,
                   help="also report quality with Gaussian noise of this std [rad] on the body "
                        "joint rotations (pose-estimator-like input), errors against the clean "
                        "motion (0: clean only)")
    p.add_argument("--seed", type=int, default=0, help="seed of the noise")
    p.add_argument("--collisions", action=argparse.BooleanOptionalAction, default=None,
                   help="self-collision avoidance in the IK (default: each robot's own)")
    p.add_argument("--all-cores", action="store_true", help="do not pin to one core")
    p.add_argument("--out", help="also write the JSON here")
    p.set_defaults(func=run)


def builtin_motion(frames: int = 300):
    """A standing person waving, reaching and bending (T, 56, 3), 30 fps."""
    import numpy as np

    from marrs.skeleton import JOINT_INDEX, Skeleton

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


def _clips(args):
    """[(key, reactor (T, 56, 3), reactor Skeleton | None)]."""
    if not args.data:
        return [("builtin", builtin_motion(), None)]
    from pathlib import Path

    from marrs.data.regennet import iter_clips
    from marrs.synth.dataset import load_manifest, subject_skeletons

    manifest = load_manifest(Path(args.data).parent) or {}
    out, per_class = [], {}
    for clip in iter_clips(args.data):
        cls = clip.key[-4:]
        if args.per_class and per_class.get(cls, 0) >= args.per_class:
            continue
        per_class[cls] = per_class.get(cls, 0) + 1
        known = clip.key in manifest.get("clips", {})
        out.append((clip.key, clip.reactor,
                    subject_skeletons(manifest, clip.key)[1] if known else None))
        if args.clips and len(out) >= args.clips:
            break
    return out


def machine() -> dict:
    """What the figures were measured on (the bench runs one thread)."""
    from marrs.hardware import describe

    return describe(threads=1, thread_env={k: os.environ[k] for k in (
        "OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS") if k in os.environ})


def _ik(collisions) -> dict:
    """RetargetConfig keywords for --collisions / --no-collisions (None: the robot's)."""
    from retarget.ik import IKConfig

    return {} if collisions is None else {"ik": IKConfig(collision_avoidance=collisions)}


def _timing(robot, motion, frames: int, ik=None) -> dict:
    """One timing run per method: wall and CPU time per frame [ms]."""
    import numpy as np

    from retarget.retargeter import RetargetConfig, Retargeter

    out = {}
    for method in ("ik", "direct"):
        rt = Retargeter(robot, RetargetConfig(method=method, **_ik(ik)))
        step_t, step_c, ik_t = [], [], []
        if rt.ik is not None:
            solve = rt.ik.solve

            def timed(*a, _solve=solve, _log=ik_t, **k):
                t0 = time.perf_counter()
                r = _solve(*a, **k)
                _log.append(time.perf_counter() - t0)
                return r
            rt.ik.solve = timed
        rt.step(motion[0])  # the first frame converges from scratch; not timed
        ik_t.clear()
        load0 = os.getloadavg()[0]
        for i in range(frames):
            x = motion[1 + i % (len(motion) - 1)]
            t0, c0 = time.perf_counter(), time.thread_time()
            rt.step(x)
            step_c.append(time.thread_time() - c0)
            step_t.append(time.perf_counter() - t0)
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


def _timings(robot, motion, frames: int, repeats: int, ik=None) -> dict:
    """`repeats` runs; per figure the median over runs, and the quietest run (lowest
    median step time: other processes on the machine only ever slow a run down)."""
    import numpy as np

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


def _quality(robot, clips, noise: float = 0.0, seed: int = 0, ik=None) -> dict:
    """Quality of each mode on the clips: unfiltered per-frame IK, the causal (streaming)
    filter, the offline (whole-clip) smoother, the direct fallback. Means are weighted by
    frames; with noise, errors also against the clean motion."""
    import numpy as np

    from marrs.data.labels import parse_label
    from retarget.quality import evaluate, jitter, keypoint_error
    from retarget.retargeter import RetargetConfig, Retargeter

    kw = _ik(ik)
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


def _sim_speed(robot, motion, seconds: float, skeleton=None, ik=None) -> dict:
    from retarget.retargeter import RetargetConfig, Retargeter
    from sim.scene import build_scene
    from sim.simulate import SimConfig, simulate

    rt = Retargeter(robot, RetargetConfig(**_ik(ik)), skeleton=skeleton)
    clip = motion[: int(seconds * 30) + 1]
    trajs = {"causal": rt.run(clip), "offline": rt.run(clip, offline=True)}
    scene = build_scene(robot, actor=False)
    out = {}
    for mode, smoothing in (("pinned", "causal"), ("free", "causal"), ("pinned", "offline")):
        t0 = time.perf_counter()
        res = simulate(scene, trajs[smoothing], config=SimConfig(mode=mode))
        wall = time.perf_counter() - t0
        out[mode if smoothing == "causal" else f"{mode}_{smoothing}"] = {
            "realtime_factor": res.metrics.duration / wall,
            "tracking_rms": res.metrics.tracking_rms, "fell": res.metrics.fell,
            "foot_slide": res.metrics.foot_slide, "ticks": res.metrics.ticks,
            "self_collision_ticks": res.metrics.self_collision_ticks,
            "self_collision_pairs": list(res.metrics.self_collision_pairs)}
    return out


def _smoother_time(robot, motion, skeleton=None, ik=None) -> dict:
    """CPU time of the offline smoother alone, per frame of the clip [ms]."""
    from retarget.retargeter import RetargetConfig, Retargeter
    from retarget.smoothing import smooth_trajectory

    rt = Retargeter(robot, RetargetConfig(filter=None, **_ik(ik)), skeleton=skeleton)
    traj = rt.run(motion)
    lim = rt.ik.collision_limit
    collisions = (lim.geom_id_pairs, rt.ik.min_collision_distance) if lim is not None else None
    c0 = time.thread_time()
    smooth_trajectory(robot, traj, robot.body_map.smoother, collisions)
    return {"frames": len(motion), "cpu_ms_per_frame": (time.thread_time() - c0) * 1e3 / len(motion)}


def run(args) -> int:
    from retarget.robots import load_robot

    if not args.all_cores and hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})
    clips = _clips(args)
    longest = max(clips, key=lambda c: len(c[1]))
    report = {"data": args.data or "builtin", "one_core": not args.all_cores,
              "hardware": machine(), "robots": {}}
    for name in args.robots:
        robot = load_robot(name)
        ik = args.collisions
        entry = {"timing": _timings(robot, longest[1], args.timing_frames, args.repeats, ik)
                 | {"offline_smoother": _smoother_time(robot, longest[1], longest[2], ik)},
                 "quality": _quality(robot, clips, 0.0, args.seed, ik)}
        if args.noise > 0:
            entry["quality_noisy"] = _quality(robot, clips, args.noise, args.seed, ik)
        entry["sim"] = _sim_speed(robot, longest[1], args.sim_seconds, longest[2], ik)
        report["robots"][name] = entry
    report["hardware"]["load_average_after"] = [round(x, 2) for x in os.getloadavg()]
    text = json.dumps(report, indent=1)
    print(text)
    if args.out:
        with open(args.out, "w") as f:
            f.write(text + "\n")
    return 0
