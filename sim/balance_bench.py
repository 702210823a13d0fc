"""`reactor bench balance`: the balanced retargeting in free-root physics, per robot and
legs mode, against today's (unbalanced) IK.

Each clip's person is retargeted as the controller streams it (`Retargeter.step`, the
causal filter) with `legs` = follow / stand, and played in free-root physics (sim/
simulate.py, 500 Hz, position servos): falls (when and why), stumbles (a foot on the floor
tipped onto its edge, the robot staying up: when and why) and the most a foot on the floor
tilted, stance slide per clip (each stance's drift from where it began, summed: sim/
metrics.py), the CoM's margin in the support polygon of the feet on the floor (min and 5th
percentile of the ticks, per clip and over all), feet lifted by the IK. Against the
unbalanced IK on the same clips (what the pinned simulation gets): keypoint error of hands
and head, and the retargeting's CPU time per frame (the thread's CPU time of `step`, every
frame of every clip, first frames excluded), their ratio and difference.
"""

from __future__ import annotations

import time

import numpy as np

from retarget.balance import LEGS
from retarget.ik import IKConfig
from retarget.quality import frame_positions
from retarget.retargeter import RetargetConfig, Retargeter, Trajectory
from sim.scene import build_scene
from sim.simulate import SimConfig, simulate

UPPER = ("head", "left_wrist", "right_wrist")  # the keypoints the reaction is about


def _stream(rt: Retargeter, motion) -> tuple[Trajectory, list[float]]:
    """The clip frame by frame (`step`), with the thread CPU time of each frame [s]."""
    rt.reset()
    frames, cpu = [], []
    for x in motion:
        c0 = time.thread_time()
        frames.append(rt.step(x))
        cpu.append(time.thread_time() - c0)
    n = rt.robot.n_joints
    traj = Trajectory(q=np.array([f.q for f in frames]).reshape(-1, n),
                      root_pos=np.array([f.root_pos for f in frames]),
                      root_quat=np.array([f.root_quat for f in frames]),
                      targets=np.array([f.targets for f in frames]), fps=rt.config.fps)
    return traj, cpu[1:]


def upper_error(robot, traj: Trajectory) -> float:
    """Mean distance [m] of head and hands to their scaled human targets."""
    sel = [i for i, f in enumerate(robot.body_map.frames) if f.human in UPPER]
    pos = frame_positions(robot, traj.qpos(robot))
    return float(np.linalg.norm(pos[:, sel] - traj.targets[:, sel], axis=-1).mean())


def balance_figures(robot, clips, legs=LEGS, progress=None) -> dict:
    """`clips`: [(key, motion (T, 56, 3), skeleton | None)]."""
    scene = build_scene(robot, actor=False)
    modes = {None: "pinned_ik", **{m: m for m in legs}}
    rts = {m: Retargeter(robot, RetargetConfig(ik=IKConfig(legs=m))) for m in modes}
    rows: dict[str, list[dict]] = {name: [] for name in modes.values()}
    cpu: dict[str, list[float]] = {name: [] for name in modes.values()}
    for key, motion, skel in clips:
        for m, name in modes.items():
            rt = rts[m]
            rt.set_skeleton(skel)
            before = (rt.ik.balance_fallbacks, rt.ik.dynamic_fallbacks)  # counted per solver
            traj, c = _stream(rt, motion)
            cpu[name] += c
            row = {"clip": key, "upper_error_m": upper_error(robot, traj)}
            if m is not None:
                sim = simulate(scene, traj, config=SimConfig(mode="free")).metrics
                row |= {"fell": sim.fell, "fall_time": sim.fall_time,
                        "fall_reason": sim.fall_reason, "stumble_time": sim.stumble_time,
                        "stumble_reason": sim.stumble_reason,
                        "foot_tilt_max_deg": sim.foot_tilt_max, "stance_slide_m": sim.stance_slide,
                        "com_margin_min_m": sim.com_margin_min,
                        "com_margin_p5_m": sim.com_margin_p5,
                        "feet_lifted": rt.ik.balancer.lifts,
                        "com_fallbacks": rt.ik.balance_fallbacks - before[0],
                        "dynamic_fallbacks": rt.ik.dynamic_fallbacks - before[1]}
            rows[name].append(row)
        if progress is not None:
            progress(1)
    base_err = np.mean([r["upper_error_m"] for r in rows["pinned_ik"]])
    base_cpu = float(np.median(cpu["pinned_ik"]))
    out = {"clips": len(clips), "frames": sum(len(c[1]) for c in clips),
           "pinned_ik": {"upper_error_m": float(base_err),
                         "cpu_ms_per_frame_p50": base_cpu * 1e3,
                         "cpu_ms_per_frame_p99": float(np.percentile(cpu["pinned_ik"], 99)) * 1e3}}
    for name in modes.values():
        if name == "pinned_ik":
            continue
        r = rows[name]
        slide = np.array([x["stance_slide_m"] for x in r])
        mins = [x["com_margin_min_m"] for x in r if x["com_margin_min_m"] is not None]
        p5s = [x["com_margin_p5_m"] for x in r if x["com_margin_p5_m"] is not None]
        err = float(np.mean([x["upper_error_m"] for x in r]))
        c = float(np.median(cpu[name]))
        out[name] = {
            "falls": int(sum(x["fell"] for x in r)),
            "fallen": [{k: x[k] for k in ("clip", "fall_time", "fall_reason")}
                       for x in r if x["fell"]],
            # stumbles: a foot on the floor on its edge (sim/metrics.py), standing up after
            "stumbles": int(sum(x["stumble_time"] is not None and not x["fell"] for x in r)),
            "stumbled": [{k: x[k] for k in ("clip", "stumble_time", "stumble_reason")}
                         for x in r if x["stumble_time"] is not None and not x["fell"]],
            "foot_tilt_max_deg": {"median": float(np.median([x["foot_tilt_max_deg"] for x in r])),
                                  "max": float(max(x["foot_tilt_max_deg"] for x in r))},
            "stance_slide_m": {"median": float(np.median(slide)), "p95": float(
                np.percentile(slide, 95)), "max": float(slide.max())},
            "com_margin_m": {"min": float(min(mins)) if mins else None,
                             "p5_median": float(np.median(p5s)) if p5s else None,
                             "p5_min": float(min(p5s)) if p5s else None},
            "upper_error_m": err, "upper_error_vs_pinned_ik": err / base_err,
            "cpu_ms_per_frame_p50": c * 1e3,
            "cpu_ms_per_frame_p99": float(np.percentile(cpu[name], 99)) * 1e3,
            "cpu_ms_more_than_pinned_ik": (c - base_cpu) * 1e3,
            "feet_lifted": int(sum(x["feet_lifted"] for x in r)),
            "com_fallbacks": int(sum(x["com_fallbacks"] for x in r)),
            "dynamic_fallbacks": int(sum(x["dynamic_fallbacks"] for x in r)),
            "per_clip": r,
        }
    return out
