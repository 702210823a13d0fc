"""Offscreen rendering: a short clip of the scene becomes a non-empty MP4."""

import os

import imageio.v2 as imageio  # noqa: E402
import numpy as np  # noqa: E402
from _retarget_poses import motion  # noqa: E402

from marrs.kinematics import forward_kinematics  # noqa: E402
from retarget.frames import positions_to_mujoco  # noqa: E402
from retarget.retargeter import Retargeter  # noqa: E402
from sim import render  # noqa: E402
from sim.scene import build_scene  # noqa: E402
from sim.simulate import simulate  # noqa: E402


def test_render_writes_a_video_showing_robot_and_actor(tmp_path):
    rt = Retargeter("op3")
    clip = motion(8)
    traj = rt.run(clip)
    s = rt.scaled.root_scale
    scene = build_scene(rt.robot, actor_scale=s, width=160, height=120)
    actor_pose = clip.copy()
    actor_pose[:, 0] = (0, np.pi, 0)
    actor_pose[:, 55, 2] = 1.3
    actor = positions_to_mujoco(forward_kinematics(actor_pose).positions) * s
    res = simulate(scene, traj, actor)
    path = render.write_video(tmp_path / "clip.mp4",
                              render.frames(scene, res.qpos, actor, 160, 120), fps=30)
    assert os.path.getsize(path) > 1000
    with imageio.get_reader(path, format="ffmpeg") as reader:
        frames = [f for f in reader]
    assert len(frames) == 8
    img = frames[0].astype(float)
    assert img.std() > 5  # not a blank frame
    # The actor's blue is on screen.
    blue = (img[..., 2] > 120) & (img[..., 0] < 90)
    assert blue.sum() > 20
