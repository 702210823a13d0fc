"""`reactor retarget CLIP --robot op3|humanoid`: a clip's reactor (or actor) on a robot.

Writes the joint trajectory (NPZ and CSV), a video of the robot facing the actor in
simulation, and prints a JSON summary of retargeting quality and simulation metrics.

The clip is retargeted as a whole (offline): per-frame IK, then the zero-phase
trajectory smoother (retarget/smoothing.py), no lag. `--causal` retargets it as the
controller does a stream, frame by frame with the causal filter; `--no-filter` gives
the raw per-frame IK.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from controller.cli.robot_option import ROBOT_HELP


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "retarget", help="retarget a clip's reactor onto a robot, simulate it, write a video",
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("clip", help="ReGenNet HDF5 file (.h5, with --key) or a .npy/.npz [T,56,6|3] array (one person: retarget it)")
    p.add_argument("--robot", default="op3", help=f"{ROBOT_HELP} (default: op3)")
    p.add_argument("--key", help="clip key in the HDF5 file (default: the first)")
    p.add_argument("--person", choices=("reactor", "actor"), default="reactor",
                   help="whom to put on the robot; the other one is drawn as the actor")
    p.add_argument("--out", default="runs/retarget", help="output folder")
    p.add_argument("--method", choices=("ik", "direct"), default="ik")
    smooth = p.add_mutually_exclusive_group()
    smooth.add_argument("--causal", action="store_true",
                        help="frame by frame with the causal (streaming) filter instead of the "
                             "offline whole-clip smoother")
    smooth.add_argument("--no-filter", action="store_true",
                        help="neither: the per-frame IK as it comes")
    p.add_argument("--collisions", action=argparse.BooleanOptionalAction, default=None,
                   help="self-collision avoidance in the IK (default: the robot's, on for "
                        "the humanoid)")
    p.add_argument("--mode", choices=("pinned", "free"), default=None,
                   help="free: free root under gravity, the robot stands on its own feet "
                        "(falls reported); pinned: root follows the retargeted root (default: "
                        "free for a robot whose body map names feet with --method ik, else pinned)")
    p.add_argument("--legs", choices=("follow", "stand"),
                   help="balanced IK (retarget/balance.py): follow = whole body, feet planted, "
                        "a foot lifts only when the person's does and the CoM is over the "
                        "other; stand = fixed stance, only the upper body follows (default: "
                        "the robot's own with --mode free, none with --mode pinned)")
    p.add_argument("--no-video", action="store_true")
    p.add_argument("--width", type=int, default=960)
    p.add_argument("--height", type=int, default=540)
    p.add_argument("--fps", type=float, default=30.0, help="clip frame rate [Hz]")
    p.set_defaults(func=run)


def run(args) -> int:
    from tqdm import tqdm

    from marrs.data.clips import ClipSkeletons, load_motion
    from retarget.balance import ROBOT_LEGS, no_feet_error, resolve_legs
    from retarget.errors import RetargetError
    from retarget.ik import IKConfig
    from retarget.retargeter import ROBOT_FILTER, RetargetConfig, Retargeter
    from retarget.robots import load_robot
    from retarget.trajectory import retarget_to_files
    from sim import render
    from sim.scene import build_scene, place_actor
    from sim.simulate import SimConfig, default_mode, simulate

    name, actor, reactor = load_motion(args.clip, args.key)
    # The subjects' own skeletons (height, proportions) when the dataset records them:
    # scaling by the default 1.70 m body floats a tall subject's robot off the floor.
    skel_a, skel_r = ClipSkeletons(args.clip)(name)
    if reactor is None:  # a single-person file: that person, alone
        person, other, skel_p, skel_o = actor, None, skel_a, None
    elif args.person == "reactor":
        person, other, skel_p, skel_o = reactor, actor, skel_r, skel_a
    else:
        person, other, skel_p, skel_o = actor, reactor, skel_a, skel_r
    robot = load_robot(args.robot)
    legs = None
    mode = args.mode or (default_mode(robot) if args.method == "ik" else "pinned")
    if args.method == "ik":
        legs = resolve_legs(robot, args.legs or (ROBOT_LEGS if mode == "free" else None))
        if mode == "free" and legs is None:
            raise no_feet_error(robot)
    elif args.legs:
        raise RetargetError(f"--legs {args.legs} balances the IK; it needs --method ik")
    config = RetargetConfig(method=args.method, fps=args.fps,
                            ik=IKConfig(collision_avoidance=args.collisions, legs=legs),
                            filter=ROBOT_FILTER if args.causal else None,
                            smoother=None if args.no_filter else ROBOT_FILTER)
    rt = Retargeter(robot, config, skeleton=skel_p)
    smoothing = "none" if args.no_filter else "causal" if args.causal else "offline"
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    stem = out / f"{name}.{robot.name}"
    with tqdm(total=len(person), desc="retarget", unit="frame", mininterval=2.0) as bar:
        traj, quality, npz, csv = retarget_to_files(rt, person, stem, smoothing == "offline", bar.update)
    scale = rt.scaled.root_scale
    scene = build_scene(robot, actor=other is not None, actor_scale=scale, skeleton=skel_o,
                        width=args.width, height=args.height)
    actor_pos = place_actor(other, scale, skel_o) if other is not None else None
    with tqdm(total=len(traj.q), desc="simulate", unit="frame", mininterval=2.0) as bar:
        sim = simulate(scene, traj, actor_pos, SimConfig(mode=mode), progress=bar.update)
    summary = {"clip": name, "robot": robot.name, "frames": len(traj.q),
               "subject_height_m": rt.skeleton.height, "subject_known": skel_p is not None,
               "smoothing": smoothing, "mode": mode, "legs": legs,
               "collision_avoidance": rt.ik is not None and rt.ik.collision_limit is not None,
               "npz": str(npz), "csv": str(csv),
               "quality": quality.as_dict(), "sim": sim.metrics.as_dict()}
    if not args.no_video:
        video = Path(f"{stem}.mp4")
        images = tqdm(render.frames(scene, sim.qpos, actor_pos, args.width, args.height),
                      total=len(sim.qpos), desc="video", unit="frame", mininterval=2.0)
        render.write_video(video, images, fps=args.fps)
        summary["video"] = str(video)
    print(json.dumps(summary, indent=1, default=float))
    return 0
