"""Contact sheets of every synthetic class per robot, and a demo video per robot.

    PYTHONPATH=. python scripts/contact_sheets.py build/synth/xsub.test.h5 \
        --robots op3 g1 h1 t1 humanoid --out docs/img --videos build/videos

Per robot: the first test-split clip of each of the 12 classes, its reactor retargeted as
a whole clip (`reactor retarget`'s default: per-frame IK + the offline smoother, the
subject's own skeleton), simulated with the root pinned, one frame at `--at` of the clip
(the actor in blue) -> OUT/retarget_<robot>_classes.png. With --videos, the handshake
(A058) clip of each robot as an MP4 there (kept out of the repository: build/). With
--hands PNG, the G1's Dex3 hands in the generator's fist, open, point, V and grip shapes.

    PYTHONPATH=. python scripts/contact_sheets.py build/synth/xsub.test.h5 --free \
        --robots op3 g1 --out docs/img --videos build/videos

--free: the robot on its own feet, as the controller drives it. Push, kick, hug and bow
(the first test clip of each), the reactor streamed through the retargeter frame by frame
(`Retargeter.step`: the causal filter, the balance filter where the body map names one,
the robot's default legs), played in free-root physics; frames at 30, 60 and 95 % of the
clip -> OUT/balance_<robot>.png, the run's falls, stance slide and CoM margin in the JSON,
with --videos one MP4 per clip (balance_<robot>_<key>.mp4).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
os.environ.setdefault("MUJOCO_GL", "egl")


def main() -> int:
    import imageio.v2 as imageio
    from tqdm import tqdm

    from marrs.data.clips import ClipSkeletons
    from marrs.data.regennet import iter_clips
    from retarget.quality import evaluate
    from retarget.retargeter import Retargeter
    from retarget.robots import load_robot
    from sim import render
    from sim.scene import build_scene, place_actor
    from sim.simulate import simulate

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("data")
    ap.add_argument("--robots", nargs="+", default=["op3", "g1", "h1", "t1", "humanoid"])
    ap.add_argument("--out", default="docs/img")
    ap.add_argument("--videos", help="folder for one demo MP4 per robot (handshake)")
    ap.add_argument("--at", type=float, default=0.55, help="where in each clip the frame is")
    ap.add_argument("--width", type=int, default=320)
    ap.add_argument("--height", type=int, default=240)
    ap.add_argument("--hands", help="also write the G1's hand shapes (fist, open palm, point, "
                                    "V, grip) close up to this PNG")
    ap.add_argument("--free", action="store_true",
                    help="free-root sheets of push, kick, hug and bow (above) instead")
    args = ap.parse_args()
    if args.free:
        print(json.dumps(free_sheets(args), indent=1, default=float))
        return 0
    if args.hands:
        hand_sheet(args.hands, args.width, args.height)

    first = {}
    for clip in iter_clips(args.data):
        first.setdefault(clip.key[-4:], clip)
    classes = sorted(first)
    report = {}
    for name in args.robots:
        robot = load_robot(name)
        tiles, labels, per = [], [], {}
        for cls in tqdm(classes, desc=name):
            clip = first[cls]
            skel_a, skel_r = ClipSkeletons(args.data)(clip.key)
            rt = Retargeter(robot, skeleton=skel_r)
            traj = rt.run(clip.reactor, offline=True)
            scale = rt.scaled.root_scale
            scene = build_scene(robot, actor=True, actor_scale=scale, skeleton=skel_a,
                                width=args.width, height=args.height)
            actor = place_actor(clip.actor, scale, skel_a)
            sim = simulate(scene, traj, actor)
            q = evaluate(robot, traj)
            per[cls] = {"key": clip.key, "keypoint_error": q.keypoint_error,
                        "limit_violations": q.limit_violations,
                        "self_collision_ticks": sim.metrics.self_collision_ticks}
            t = min(int(args.at * len(traj.q)), len(traj.q) - 1)
            cam = render.camera_for(render.scene_points(scene, sim.qpos, actor))
            cam.distance *= 1.3  # the near robot whole, feet and head (perspective)
            tiles.append(next(render.frames(scene, sim.qpos[t:t + 1], actor[t:t + 1],
                                            args.width, args.height, camera=cam)))
            labels.append(clip.key)
            if args.videos and cls == "A058":
                Path(args.videos).mkdir(parents=True, exist_ok=True)
                video = Path(args.videos) / f"{name}_{clip.key}.mp4"
                render.write_video(video, render.frames(scene, sim.qpos, actor, args.width,
                                                        args.height, camera=cam), fps=traj.fps)
                per[cls]["video"] = str(video)
        Path(args.out).mkdir(parents=True, exist_ok=True)
        path = Path(args.out) / f"retarget_{name}_classes.png"
        imageio.imwrite(path, render.contact_sheet(tiles, labels, cols=4))
        report[name] = {"sheet": str(path), "classes": per}
    print(json.dumps(report, indent=1, default=float))
    return 0


FREE_CLASSES = {"A052": "push", "A051": "kick", "A055": "hug", "A035": "bow"}
FREE_AT = (0.3, 0.6, 0.95)


def free_sheets(args) -> dict:
    import imageio.v2 as imageio
    from tqdm import tqdm

    from marrs.data.clips import ClipSkeletons
    from marrs.data.regennet import iter_clips
    from retarget.balance import ROBOT_LEGS, resolve_legs
    from retarget.ik import IKConfig
    from retarget.retargeter import RetargetConfig, Retargeter
    from retarget.robots import load_robot
    from sim import render
    from sim.scene import build_scene, place_actor
    from sim.simulate import SimConfig, simulate

    first = {}
    for clip in iter_clips(args.data):
        if clip.key[-4:] in FREE_CLASSES:
            first.setdefault(clip.key[-4:], clip)
    report = {}
    for name in args.robots:
        robot = load_robot(name)
        legs = resolve_legs(robot, ROBOT_LEGS)
        tiles, labels, per = [], [], {}
        for cls in tqdm(FREE_CLASSES, desc=f"{name} free"):
            clip = first[cls]
            skel_a, skel_r = ClipSkeletons(args.data)(clip.key)
            rt = Retargeter(robot, RetargetConfig(ik=IKConfig(legs=legs)), skeleton=skel_r)
            traj = rt.run(clip.reactor)  # frame by frame: what the controller sends
            scale = rt.scaled.root_scale
            scene = build_scene(robot, actor=True, actor_scale=scale, skeleton=skel_a,
                                width=args.width, height=args.height)
            actor = place_actor(clip.actor, scale, skel_a)
            sim = simulate(scene, traj, actor, config=SimConfig(mode="free"))
            m = sim.metrics
            per[cls] = {"key": clip.key, "legs": legs, "fell": m.fell, "fall_time": m.fall_time,
                        "fall_reason": m.fall_reason, "stance_slide_m": m.stance_slide,
                        "com_margin_min_m": m.com_margin_min}
            cam = render.camera_for(render.scene_points(scene, sim.qpos, actor))
            cam.distance *= 1.3
            for at in FREE_AT:
                t = min(int(at * len(sim.qpos)), len(sim.qpos) - 1)
                tiles.append(next(render.frames(scene, sim.qpos[t:t + 1], actor[t:t + 1],
                                                args.width, args.height, camera=cam)))
                s = t / traj.fps
                state = f"fell at {m.fall_time:.1f} s" if m.fell and s >= m.fall_time else "up"
                labels.append(f"{FREE_CLASSES[cls]} {cls} {legs} {s:.1f} s: {state}")
            if args.videos:
                Path(args.videos).mkdir(parents=True, exist_ok=True)
                video = Path(args.videos) / f"balance_{name}_{clip.key}.mp4"
                render.write_video(video, render.frames(scene, sim.qpos, actor, args.width,
                                                        args.height, camera=cam),
                                   fps=traj.fps)
                per[cls]["video"] = str(video)
        Path(args.out).mkdir(parents=True, exist_ok=True)
        path = Path(args.out) / f"balance_{name}.png"
        imageio.imwrite(path, render.contact_sheet(tiles, labels, cols=len(FREE_AT)))
        report[name] = {"sheet": str(path), "legs": legs, "classes": per}
    return report


def hand_sheet(path: str, width: int, height: int) -> None:
    """The generator's hand shapes (marrs/synth/hands.py) on the G1's Dex3 hands, right
    hand reaching forward, seen close up from the front-right."""
    import imageio.v2 as imageio
    import numpy as np

    from marrs.skeleton import JOINT_INDEX, Skeleton
    from marrs.synth.hands import finger_rotations, shape_vector
    from retarget.retargeter import RetargetConfig, Retargeter
    from retarget.robots import load_robot
    from sim import render
    from sim.scene import build_scene

    robot = load_robot("g1")
    # the full meshes: clustered, the 2 cm fingers lose their shape
    scene = build_scene(robot, actor=False, width=width, height=height, render_detail=True)
    tiles, labels = [], []
    for shape in ("fist", "open", "point", "v", "grip"):
        pose = np.zeros((56, 3))
        pose[55, 1] = Skeleton.default().pelvis_standing_height()
        pose[JOINT_INDEX["left_shoulder"]] = (0, 0, -1.3)
        pose[JOINT_INDEX["right_shoulder"]] = (0, 1.3, 0.3)  # reaching forward
        pose[JOINT_INDEX["right_elbow"]] = (0, 0.3, 0)
        for side in ("left", "right"):
            for row, aa in finger_rotations(shape_vector(shape)[None], side).items():
                pose[row] = aa[0]
        out = Retargeter(robot, RetargetConfig(filter=None)).run(np.repeat(pose[None], 10, 0))
        qpos = out.qpos(robot)[-1:]
        import mujoco

        d = mujoco.MjData(robot.model)
        d.qpos[:] = qpos[0]
        mujoco.mj_kinematics(robot.model, d)
        hand = d.body("right_wrist_yaw_link").xpos
        cam = mujoco.MjvCamera()
        cam.type = mujoco.mjtCamera.mjCAMERA_FREE
        cam.lookat[:] = hand + d.body("right_wrist_yaw_link").xmat.reshape(3, 3) @ [0.1, 0, 0]
        cam.azimuth, cam.elevation, cam.distance = -60.0, -25.0, 0.32
        tiles.append(next(render.frames(scene, qpos, None, width, height, camera=cam)))
        labels.append(f"G1 right hand: {shape}")
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    imageio.imwrite(path, render.contact_sheet(tiles, labels, cols=5))


if __name__ == "__main__":
    sys.exit(main())
