"""The simulation's speed for `reactor bench retarget`: simulated seconds per wall-clock
second of a retargeted clip, root pinned and free, with tracking, falls, foot slide and
self-collision ticks."""

from __future__ import annotations

import time

import mujoco

from retarget.bench import ik_overrides
from retarget.retargeter import RetargetConfig, Retargeter
from sim.scene import build_scene
from sim.simulate import SimConfig, simulate


def sim_speed(robot, motion, seconds: float, skeleton=None, ik=None) -> dict:
    rt = Retargeter(robot, RetargetConfig(**ik_overrides(ik)), skeleton=skeleton)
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


class SelfCollisions:
    """Per clip of the retarget bench (`retarget.bench.quality(hook=...)`), for the causal
    and the offline trajectory: the commanded poses' self-contacts on every clip
    (kinematically: forward kinematics and MuJoCo's collision detection on each motion
    frame, no physics), and on every `sim_every`-th clip the pinned simulation's control
    ticks with any robot-robot contact. Counts, clips with any, and the pairs seen with
    the number of clips each was seen in."""

    MODES = ("causal", "offline")

    def __init__(self, robot, sim_every: int = 1):
        self.robot, self.sim_every = robot, max(1, int(sim_every))
        self.scene = build_scene(robot, actor=False)
        self._data = mujoco.MjData(robot.model)
        self.clips = 0
        self.sums: dict = {}

    def _commanded(self, traj) -> tuple[int, set[str]]:
        m, d = self.robot.model, self._data
        frames, pairs = 0, set()
        for q in traj.qpos(self.robot):
            d.qpos[:] = q
            mujoco.mj_kinematics(m, d)
            mujoco.mj_collision(m, d)
            hit = False
            for c in d.contact[:d.ncon]:
                if m.geom_bodyid[c.geom1] and m.geom_bodyid[c.geom2]:  # not the world's
                    hit = True
                    pairs.add("|".join(sorted((m.geom(c.geom1).name, m.geom(c.geom2).name))))
            frames += hit
        return frames, pairs

    def __call__(self, key: str, trajs: dict) -> None:
        simulated = self.clips % self.sim_every == 0
        self.clips += 1
        for mode in self.MODES:
            s = self.sums.setdefault(mode, {
                "frames": 0, "commanded_self_collision_frames": 0,
                "clips_with_commanded_self_collision": 0, "commanded_pairs": {},
                "simulated_clips": 0, "ticks": 0, "self_collision_ticks": 0,
                "simulated_clips_with_self_collision": 0, "pairs": {}})
            n, pairs = self._commanded(trajs[mode])
            s["frames"] += len(trajs[mode].q)
            s["commanded_self_collision_frames"] += n
            s["clips_with_commanded_self_collision"] += bool(n)
            for p in pairs:
                s["commanded_pairs"][p] = s["commanded_pairs"].get(p, 0) + 1
            if not simulated:
                continue
            m = simulate(self.scene, trajs[mode], config=SimConfig(mode="pinned")).metrics
            s["simulated_clips"] += 1
            s["ticks"] += m.ticks
            s["self_collision_ticks"] += m.self_collision_ticks
            s["simulated_clips_with_self_collision"] += bool(m.self_collision_ticks)
            for p in m.self_collision_pairs:
                s["pairs"][p] = s["pairs"].get(p, 0) + 1

    def result(self) -> dict:
        return self.sums
