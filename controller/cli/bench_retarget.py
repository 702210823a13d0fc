"""`reactor bench retarget`: retargeting speed and quality per robot, and simulation speed.

Speed: per-frame times of the whole `Retargeter.step` and of its IK solve alone (p50/p99),
pinned to one CPU core. Quality, on the reactors of a ReGenNet file (the synthetic test
split) or a built-in motion: keypoint error after scaling (head, elbows, wrists, feet;
over robot height), limit violations, and jitter (RMS joint acceleration) with and
without the filter. Simulation: simulated seconds per wall-clock second, pinned root.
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
    p.add_argument("--timing-frames", type=int, default=600, help="frames timed per robot")
    p.add_argument("--sim-seconds", type=float, default=4.0)
    p.add_argument("--noise", type=float, default=0.0,
                   help="add Gaussian noise of this std [rad] to the body joint rotations "
                        "(pose-estimator-like input); errors are then also reported against "
                        "the clean motion")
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
    if not args.data:
        return [("builtin", builtin_motion())]
    from marrs.data.regennet import iter_clips

    out = []
    for clip in iter_clips(args.data):
        out.append((clip.key, clip.reactor))
        if args.clips and len(out) >= args.clips:
            break
    return out


def _timing(robot, motion, frames: int) -> dict:
    import numpy as np

    from retarget.retargeter import RetargetConfig, Retargeter

    out = {}
    for method in ("ik", "direct"):
        rt = Retargeter(robot, RetargetConfig(method=method))
        step_t, ik_t = [], []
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
        for i in range(frames):
            x = motion[1 + i % (len(motion) - 1)]
            t0 = time.perf_counter()
            rt.step(x)
            step_t.append(time.perf_counter() - t0)
        s = np.array(step_t) * 1e3
        res = {"step_ms_p50": float(np.percentile(s, 50)), "step_ms_p99": float(np.percentile(s, 99)),
               "frames_per_s": float(1e3 / s.mean())}
        if ik_t:
            k = np.array(ik_t) * 1e3
            res |= {"ik_ms_p50": float(np.percentile(k, 50)), "ik_ms_p99": float(np.percentile(k, 99))}
        out[method] = res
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
    for key, clean in clips:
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
            label = str(parse_label(key))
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
        extra = {"noise_rad": noise, "keypoint_error_vs_clean": float(w @ c[:, 0]),
                 "keypoint_error_vs_clean_unfiltered": float(w @ c[:, 1])}
    return extra | {
        "clips": len(clips), "frames": int(a[:, 6].sum()),
        "keypoint_error": kp_f, "keypoint_error_m": kp_f * robot.height,
        "keypoint_error_unfiltered": kp_r, "keypoint_error_direct": float(w @ a[:, 5]),
        "jitter": j_f, "jitter_unfiltered": j_r, "jitter_ratio": j_r / j_f if j_f else None,
        "keypoint_error_change": kp_f / kp_r - 1 if kp_r else None,
        "limit_violations": int(a[:, 4].sum()),
        "keypoint_error_per_class": {k: float(np.mean(v)) for k, v in sorted(per_class.items())},
    }


def _sim_speed(robot, motion, seconds: float) -> dict:
    from retarget.retargeter import Retargeter
    from sim.scene import build_scene
    from sim.simulate import SimConfig, simulate

    traj = Retargeter(robot).run(motion[: int(seconds * 30) + 1])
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
    timing_motion = max((m for _, m in clips), key=len)
    report = {"data": args.data or "builtin", "one_core": not args.all_cores, "robots": {}}
    for name in args.robots:
        robot = load_robot(name)
        report["robots"][name] = {
            "timing": _timing(robot, timing_motion, args.timing_frames),
            "quality": _quality(robot, clips, args.noise, args.seed),
            "sim": _sim_speed(robot, timing_motion, args.sim_seconds),
        }
    text = json.dumps(report, indent=1)
    print(text)
    if args.out:
        with open(args.out, "w") as f:
            f.write(text + "\n")
    return 0
