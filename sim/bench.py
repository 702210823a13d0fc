"""The simulation's speed for `reactor bench retarget`: simulated seconds per wall-clock
second of a retargeted clip, root pinned and free, with tracking, falls, foot slide and
self-collision ticks."""

from __future__ import annotations

import time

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
    """Per clip of the retarget bench (`retarget.bench.quality(hook=SelfCollisions)`):
    the causal and offline trajectories played in the pinned simulation; control ticks
    with any robot-robot contact, clips with one, and how often each pair was seen
    (in ticks' clips)."""

    MODES = ("causal", "offline")

    def __init__(self, robot):
        self.scene = build_scene(robot, actor=False)
        self.sums: dict = {}

    def __call__(self, key: str, trajs: dict) -> None:
        for mode in self.MODES:
            m = simulate(self.scene, trajs[mode], config=SimConfig(mode="pinned")).metrics
            s = self.sums.setdefault(mode, {"ticks": 0, "self_collision_ticks": 0,
                                            "clips_with_self_collision": 0, "pairs": {}})
            s["ticks"] += m.ticks
            s["self_collision_ticks"] += m.self_collision_ticks
            s["clips_with_self_collision"] += bool(m.self_collision_ticks)
            for p in m.self_collision_pairs:
                s["pairs"][p] = s["pairs"].get(p, 0) + 1

    def result(self) -> dict:
        return self.sums
