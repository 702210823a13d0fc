"""The retargeting stage of the loop, the robot's rest pose, and the actor's placement in
the robot's world (for display)."""

from __future__ import annotations

import numpy as np

from marrs.skeleton import JOINT_INDEX, N_ROWS, TRANSL_ROW, Skeleton
from retarget.balance import resolve_legs
from retarget.errors import RetargetError
from retarget.ik import IKConfig
from retarget.retargeter import RetargetConfig, Retargeter, RobotFrame
from sim.scene import place_actor


def neutral_pose(skeleton: Skeleton | None = None) -> np.ndarray:
    """A person standing, arms hanging (56, 3): the reference for the rest pose."""
    sk = skeleton or Skeleton.default()
    p = np.zeros((N_ROWS, 3), np.float32)
    p[JOINT_INDEX["left_shoulder"], 2] = -1.2  # [rad] about the forward axis: arm down
    p[JOINT_INDEX["right_shoulder"], 2] = 1.2
    p[TRANSL_ROW] = (0.0, sk.pelvis_standing_height(), 0.0)
    return p


def stage_config(robot, legs: str | None = None) -> RetargetConfig:
    """The loop's retargeting: balanced (retarget/balance.py) with `legs` (ROBOT_LEGS: the
    robot's own default; unbalanced for a robot whose body map names no feet; None:
    unbalanced). One stage feeds every sink: the simulation and the servo bus get the
    same (balanced) commands."""
    return RetargetConfig(ik=IKConfig(legs=resolve_legs(robot, legs)))


def rest_frame(robot, legs: str | None = None) -> RobotFrame:
    """The robot standing with its arms down: where the watchdog takes it."""
    return Retargeter(robot, stage_config(robot, legs)).step(neutral_pose())


class RetargetStage:
    def __init__(self, robot, skeleton: Skeleton | None = None, legs: str | None = None):
        self.rt = Retargeter(robot, stage_config(robot, legs), skeleton=skeleton)
        self.failures = 0
        self.last_error: str | None = None

    def reset(self) -> None:
        self.rt.reset()

    def __call__(self, pose: np.ndarray) -> RobotFrame | None:
        try:
            return self.rt.step(pose)
        except RetargetError as e:  # a bad generated pose: skip it, the last command holds
            self.failures += 1
            self.last_error = str(e)
            return None

    @property
    def root_scale(self) -> float:
        return float(self.rt.scaled.root_scale)


class ActorPlacer:
    """Actor pose (56, 3) -> joint positions (55, 3) in the robot's MuJoCo world."""

    def __init__(self, scale: float, skeleton: Skeleton | None = None):
        self.scale, self.skeleton = scale, skeleton

    def __call__(self, pose: np.ndarray) -> np.ndarray:
        return place_actor(np.asarray(pose)[None], self.scale, self.skeleton)[0]
