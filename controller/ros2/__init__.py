"""ROS 2 without rclpy: Cyclone DDS (the `cyclonedds` binding) speaking ROS 2's wire
conventions directly (controller/ros2/messages.py), so ROS 2 nodes see this controller's
topics and it sees theirs.

- `Ros2Options`: domain id (0..232, checked when parsed), QoS (reliability, history depth,
  durability) and the topic names; ROS names (`/joint_states`) become DDS topics
  (`rt/joint_states`).
- `persons_tf` / `pose_from_tf`: a person's pose (56 ReGenNet rows: 55 axis-angle joint
  rotations, the pelvis position) <-> TF frames: `PREFIX/pelvis` under the world frame
  (the MuJoCo world, z up, metres, the person's own size), each other joint under its
  parent with the skeleton's bone offset and the joint's local rotation.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field

import numpy as np

from controller.errors import ControllerError
from marrs.rotations import (
    axis_angle_to_matrix,
    matrix_to_axis_angle,
    matrix_to_quaternion,
    quaternion_to_matrix,
)
from marrs.skeleton import JOINT_NAMES, N_JOINTS, N_ROWS, PARENTS, TRANSL_ROW, Skeleton

MAX_DOMAIN = 232  # the highest id whose RTPS ports fit in 16 bits (ROS 2 advises 0..101)
RELIABILITY = ("reliable", "best_effort")
DURABILITY = ("volatile", "transient_local")
# what the sink publishes and the source reads, and the ROS topic each goes to by default
TOPICS = {"joint_states": "/joint_states", "joint_commands": "/joint_commands", "tf": "/tf"}
_NAME = re.compile(r"^/?[A-Za-z][A-Za-z0-9_]*(/[A-Za-z][A-Za-z0-9_]*)*$")
# MuJoCo world = P @ human world (retarget/frames.py: z up, x forward)
P_MUJOCO_HUMAN = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])


def check_domain(domain: int) -> int:
    if not 0 <= domain <= MAX_DOMAIN:
        raise ControllerError(f"ROS 2 domain id {domain} outside 0..{MAX_DOMAIN} "
                              "(ROS 2 advises 0..101)")
    return domain


def dds_topic(name: str) -> str:
    """A ROS 2 topic name -> its DDS topic: '/joint_states' -> 'rt/joint_states'."""
    if not _NAME.match(name):
        raise ControllerError(f"ROS 2 topic name {name!r} is not valid: use letters, digits and "
                              "underscores in '/'-separated parts, each starting with a letter "
                              "(e.g. /joint_states)")
    return "rt/" + name.lstrip("/")


@dataclass(frozen=True)
class Ros2Options:
    domain: int = 0
    reliability: str = "reliable"
    depth: int = 10  # history: keep the last N samples
    durability: str = "volatile"
    topics: dict[str, str] = field(default_factory=lambda: dict(TOPICS))
    frame_id: str = "world"  # the parent frame of the persons' TF and the JointStates' frame

    def __post_init__(self):
        check_domain(self.domain)
        if self.reliability not in RELIABILITY:
            raise ControllerError(f"ROS 2 reliability {self.reliability!r}; use one of {RELIABILITY}")
        if self.durability not in DURABILITY:
            raise ControllerError(f"ROS 2 durability {self.durability!r}; use one of {DURABILITY}")
        if self.depth < 1:
            raise ControllerError(f"ROS 2 history depth {self.depth}; it must be at least 1")
        bad = set(self.topics) - set(TOPICS)
        if bad:
            raise ControllerError(f"unknown ROS 2 topic kind(s) {sorted(bad)}; kinds are {list(TOPICS)}")
        for name in self.topics.values():
            dds_topic(name)

    def topic(self, kind: str) -> str:
        return dds_topic({**TOPICS, **self.topics}[kind])

    def qos(self):
        from cyclonedds.qos import Policy, Qos
        from cyclonedds.util import duration

        rel = (Policy.Reliability.Reliable(duration(milliseconds=100)) if self.reliability == "reliable"
               else Policy.Reliability.BestEffort)
        dur = Policy.Durability.Volatile if self.durability == "volatile" else Policy.Durability.TransientLocal
        return Qos(rel, Policy.History.KeepLast(self.depth), dur)


def participant(domain: int):
    from cyclonedds.core import DDSException
    from cyclonedds.domain import DomainParticipant

    try:
        return DomainParticipant(check_domain(domain))
    except DDSException as e:
        raise ControllerError(f"cannot join ROS 2 domain {domain} ({e})") from None


def persons_tf(pose: np.ndarray, prefix: str, skeleton: Skeleton | None = None):
    """(frame, parent, translation (3,), quaternion (x, y, z, w)) per joint of one pose
    (56, 3); the first is the pelvis under the world ('' parent)."""

    pose = np.asarray(pose, float)
    off = (skeleton or Skeleton.default()).offsets
    rot = axis_angle_to_matrix(pose[:N_JOINTS])
    rot[0] = P_MUJOCO_HUMAN @ rot[0]  # the pelvis frame seen from the z-up world
    quat = matrix_to_quaternion(rot)[:, [1, 2, 3, 0]]  # wxyz -> ROS's xyzw
    out = [(prefix + JOINT_NAMES[0], "", P_MUJOCO_HUMAN @ pose[TRANSL_ROW], quat[0])]
    for j in range(1, N_JOINTS):
        out.append((prefix + JOINT_NAMES[j], prefix + JOINT_NAMES[PARENTS[j]], off[j], quat[j]))
    return out


def pose_from_tf(frames: dict[str, tuple[np.ndarray, np.ndarray]], prefix: str) -> np.ndarray:
    """The pose (56, 3) from {frame: (translation, quaternion x y z w)} holding every joint
    of `prefix` (the bone translations are the sender's; only rotations and the pelvis
    position are taken). A missing joint raises, naming it."""

    missing = [n for n in JOINT_NAMES if prefix + n not in frames]
    if missing:
        raise ControllerError(f"TF for {prefix!r} lacks {len(missing)} joint frame(s), e.g. "
                              f"{prefix + missing[0]!r}")
    quat = np.array([frames[prefix + n][1] for n in JOINT_NAMES], float)[:, [3, 0, 1, 2]]
    rot = quaternion_to_matrix(quat)
    rot[0] = P_MUJOCO_HUMAN.T @ rot[0]
    pose = np.empty((N_ROWS, 3), np.float32)
    pose[:N_JOINTS] = matrix_to_axis_angle(rot)
    pose[TRANSL_ROW] = P_MUJOCO_HUMAN.T @ np.asarray(frames[prefix + JOINT_NAMES[0]][0], float)
    return pose
