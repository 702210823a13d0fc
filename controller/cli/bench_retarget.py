"""`reactor bench retarget`: retargeting speed and quality per robot, and simulation speed.

Speed: per-frame times of the whole `Retargeter.step` and of its IK solve alone (p50/p99),
pinned to one CPU core, as wall-clock and as the thread's CPU time (what the frame costs
when other processes share the core), over `--repeats` runs: each run's figures, their
medians and the quietest run. Quality, on the reactors of a ReGenNet file (the synthetic
test split, `--per-class` clips of each class, each with its subject's skeleton when the
dataset's manifest knows it) or a built-in motion: keypoint error after scaling (head,
elbows, wrists, feet; over robot height), limit violations, and jitter (RMS joint
acceleration) with and without the filter, on the clean reactors and with `--noise`
[rad] of Gaussian noise on the body joint rotations (errors then against the clean
motion). Simulation: simulated seconds per wall-clock second, pinned and free root.
"""

from __future__ import annotations

import argparse
import json
import os
import time


def register(bench_subparsers) -> None:
    p = bench_subparsers.add_parser(
        "retarget", help="retargeting speed (p50/p99 per frame) and quality per robot",
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--data", help="ReGenNet HDF5 file whose reactors to use "
                                  "(e.g. the synthetic xsub.test.h5); default: a built-in motion")
    p.add_argument("--robots", nargs="+", default=["op3", "humanoid"])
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
    """What the figures were measured on."""
    import platform

    cpu = platform.processor() or platform.machine()
    try:
        for line in open("/proc/cpuinfo"):
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    threads = {k: os.environ[k] for k in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS",
                                          "MKL_NUM_THREADS") if k in os.environ}
    return {"cpu": cpu, "cpus_online": os.cpu_count(),
            "cores_used": len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity")
            else os.cpu_count(), "threads": 1, "thread_env": threads,
            "python": platform.python_version(),
            "load_average_1_5_15": [round(x, 2) for x in os.getloadavg()]}


def _timing(robot, motion, frames: int) -> dict:
    """One timing run per method: wall and CPU time per frame [ms]."""
    import numpy as np

    from retarget.retargeter import RetargetConfig, Retargeter

    out = {}
    for method in ("ik", "direct"):
        rt = Retargeter(robot, RetargetConfig(method=method))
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


def _timings(robot, motion, frames: int, repeats: int) -> dict:
    """`repeats` runs; per figure the median over runs, and the quietest run (lowest
    median step time: other processes on the machine only ever slow a run down)."""
    import numpy as np

    runs = [_timing(robot, motion, frames) for _ in range(max(1, repeats))]
    out = {}
    for method in runs[0]:
        per = [r[method] for r in runs]
        out[method] = {
            "median": {k: float(np.median([p[k] for p in per])) for k in per[0]},
            "quietest": min(per, key=lambda p: p["step_ms_p50"]),
            "runs": per,
        }
    return out


def _quality(robot, clips, noise: float = 0.0, seed: int = 0) -> dict:
    import numpy as np

    from marrs.data.labels import parse_label
    from retarget.quality import evaluate, jitter, keypoint_error
    from retarget.retargeter import RetargetConfig, Retargeter

    filt = Retargeter(robot)
    raw = Retargeter(robot, RetargetConfig(filter=None))
    direct = Retargeter(robot, RetargetConfig(method="direct"))
    rng = np.random.default_rng(seed)
    rows, per_class, clean_err = [], {}, []
    for key, clean, skeleton in clips:
        for rt in (filt, raw, direct):
            rt.set_skeleton(skeleton)
        motion = clean
        if noise > 0:
            motion = clean.copy()
            motion[:, :22] += rng.normal(scale=noise, size=motion[:, :22].shape)
        tf, qr = filt.run(motion), raw.run(motion)
        qf, qr_eval = evaluate(robot, tf), evaluate(robot, qr)
        if noise > 0:
            truth = raw.scaled.targets(clean)[0]
            clean_err.append((keypoint_error(robot, tf._replace(targets=truth))[0],
                              keypoint_error(robot, qr._replace(targets=truth))[0]))
        qd = evaluate(robot, direct.run(motion))
        rows.append((qf.keypoint_error, qr_eval.keypoint_error, qf.jitter,
                     jitter(qr.q, qr.fps), qf.limit_violations + qr_eval.limit_violations
                     + qd.limit_violations, qd.keypoint_error, len(motion)))
        try:
            label = f"A{parse_label(key) + 1:03d}"
        except Exception:
            label = "?"
        per_class.setdefault(label, []).append(qf.keypoint_error)
    a = np.array(rows)
    w = a[:, 6] / a[:, 6].sum()  # frame-weighted means
    kp_f, kp_r = float(w @ a[:, 0]), float(w @ a[:, 1])
    j_f, j_r = float(w @ a[:, 2]), float(w @ a[:, 3])
    extra = {}
    if clean_err:
        c = np.array(clean_err)
        e_f, e_r = float(w @ c[:, 0]), float(w @ c[:, 1])
        extra = {"noise_rad": noise, "keypoint_error_vs_clean": e_f,
                 "keypoint_error_vs_clean_unfiltered": e_r,
                 "keypoint_error_vs_clean_change": e_f / e_r - 1 if e_r else None}
    return extra | {
        "clips": len(clips), "frames": int(a[:, 6].sum()),
        "subject_skeletons": sum(sk is not None for _, _, sk in clips),
        "keypoint_error": kp_f, "keypoint_error_m": kp_f * robot.height,
        "keypoint_error_unfiltered": kp_r, "keypoint_error_direct": float(w @ a[:, 5]),
        "jitter": j_f, "jitter_unfiltered": j_r, "jitter_ratio": j_r / j_f if j_f else None,
        "keypoint_error_change": kp_f / kp_r - 1 if kp_r else None,
        "limit_violations": int(a[:, 4].sum()),
        "keypoint_error_per_class": {k: float(np.mean(v)) for k, v in sorted(per_class.items())},
    }


def _sim_speed(robot, motion, seconds: float, skeleton=None) -> dict:
    from retarget.retargeter import Retargeter
    from sim.scene import build_scene
    from sim.simulate import SimConfig, simulate

    traj = Retargeter(robot, skeleton=skeleton).run(motion[: int(seconds * 30) + 1])
    scene = build_scene(robot, actor=False)
    out = {}
    for mode in ("pinned", "free"):
        t0 = time.perf_counter()
        res = simulate(scene, traj, config=SimConfig(mode=mode))
        wall = time.perf_counter() - t0
        out[mode] = {"realtime_factor": res.metrics.duration / wall,
                     "tracking_rms": res.metrics.tracking_rms, "fell": res.metrics.fell,
                     "foot_slide": res.metrics.foot_slide,
                     "self_collision_ticks": res.metrics.self_collision_ticks}
    return out


def run(args) -> int:
    from retarget.robots import load_robot

    if not args.all_cores and hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})
    clips = _clips(args)
    longest = max(clips, key=lambda c: len(c[1]))
    report = {"data": args.data or "builtin", "one_core": not args.all_cores,
              "machine": machine(), "robots": {}}
    for name in args.robots:
        robot = load_robot(name)
        entry = {"timing": _timings(robot, longest[1], args.timing_frames, args.repeats),
                 "quality": _quality(robot, clips, 0.0, args.seed)}
        if args.noise > 0:
            entry["quality_noisy"] = _quality(robot, clips, args.noise, args.seed)
        entry["sim"] = _sim_speed(robot, longest[1], args.sim_seconds, longest[2])
        report["robots"][name] = entry
    report["machine"]["load_average_after"] = [round(x, 2) for x in os.getloadavg()]
    text = json.dumps(report, indent=1)
    print(text)
    if args.out:
        with open(args.out, "w") as f:
            f.write(text + "\n")
    return 0
