"""One synthetic clip: place two subjects, script the actor, script the reaction."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from marrs.synth.actions import Action
from marrs.synth.curves import FPS
from marrs.synth.stage import Stage, Subject

MIN_FRAMES, MAX_FRAMES = 60, 150  # 2-5 s at 30 fps


@dataclass(frozen=True)
class Sample:
    actor: np.ndarray  # (T, 56, 3) float32
    reactor: np.ndarray  # (T, 56, 3) float32
    mode: str
    delay: float  # the reactor's reaction time [s]
    distance: float  # [m]


def generate(action: Action, actor: Subject, reactor: Subject, rng: np.random.Generator) -> Sample:
    size = (actor.height + reactor.height) / (2 * 1.7)
    lo, hi = action.distance
    distance = float(rng.uniform(lo, hi) * size)
    stage = Stage(rng, actor, reactor, distance=distance, angle=float(rng.uniform(-0.25, 0.25)),
                  facing=float(rng.uniform(-0.15, 0.15)), delay=float(rng.uniform(0.15, 0.40)))
    mode, end = action.script(stage, rng)
    a_pose, _ = stage.actor()
    r_pose = stage.R.pose()
    frames = int(np.clip(round((end + rng.uniform(0.0, 0.8)) * FPS), MIN_FRAMES, MAX_FRAMES))
    return Sample(a_pose[:frames], r_pose[:frames], mode, stage.delay, distance)
