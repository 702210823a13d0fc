"""The SMPL-X joint topology, the body/hands units, and the project's own rest skeleton.

Rows of a pose array `[.., 56, 3]` (the ReGenNet layout): rows 0..54 are the 55 SMPL-X
joint rotations (axis-angle, each relative to its parent; row 0 is the pelvis' global
orientation), row 55 is the root translation [m]. Translation here means the world
position of the pelvis joint.

Canonical body frame (SMPL-X's): x = the subject's left, y = up, z = forward. The rest
pose is a T-pose. The synthetic data is written in a y-up world with the ground at y = 0.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

JOINT_NAMES: tuple[str, ...] = (
    "pelvis", "left_hip", "right_hip", "spine1", "left_knee", "right_knee", "spine2",
    "left_ankle", "right_ankle", "spine3", "left_foot", "right_foot", "neck",
    "left_collar", "right_collar", "head", "left_shoulder", "right_shoulder",
    "left_elbow", "right_elbow", "left_wrist", "right_wrist", "jaw", "left_eye",
    "right_eye",
    "left_index1", "left_index2", "left_index3", "left_middle1", "left_middle2",
    "left_middle3", "left_pinky1", "left_pinky2", "left_pinky3", "left_ring1",
    "left_ring2", "left_ring3", "left_thumb1", "left_thumb2", "left_thumb3",
    "right_index1", "right_index2", "right_index3", "right_middle1", "right_middle2",
    "right_middle3", "right_pinky1", "right_pinky2", "right_pinky3", "right_ring1",
    "right_ring2", "right_ring3", "right_thumb1", "right_thumb2", "right_thumb3",
)  # fmt: skip

# Parent of each joint (SMPL-X kinematic tree); -1 for the root.
PARENTS: tuple[int, ...] = (
    -1, 0, 0, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 9, 9, 12, 13, 14, 16, 17, 18, 19, 15, 15, 15,
    20, 25, 26, 20, 28, 29, 20, 31, 32, 20, 34, 35, 20, 37, 38,
    21, 40, 41, 21, 43, 44, 21, 46, 47, 21, 49, 50, 21, 52, 53,
)  # fmt: skip

N_JOINTS = 55
N_ROWS = 56  # 55 rotations + the root translation
MAX_ROTATION = 2.0 * np.pi + 1e-3  # [rad] an axis-angle longer than a full turn is junk
MAX_ROOT_DISTANCE = 100.0  # [m] a root further from the world origin is junk
TRANSL_ROW = 55
JOINT_INDEX: dict[str, int] = {n: i for i, n in enumerate(JOINT_NAMES)}

# The two MARRS units. hands = the 30 finger joints; body = every other row, the
# translation included.
LEFT_HAND = tuple(range(25, 40))
RIGHT_HAND = tuple(range(40, 55))
HAND_JOINTS = LEFT_HAND + RIGHT_HAND
BODY_JOINTS = tuple(range(0, 25))
UNITS: dict[str, tuple[int, ...]] = {
    "body": BODY_JOINTS + (TRANSL_ROW,),
    "hands": HAND_JOINTS,
}

FINGERS = ("index", "middle", "pinky", "ring", "thumb")


def joint(name: str) -> int:
    """Row index of a joint name; the error lists the valid names."""
    try:
        return JOINT_INDEX[name]
    except KeyError:
        raise KeyError(f"unknown joint {name!r}; joints are: {', '.join(JOINT_NAMES)}") from None


# Rest offsets of each joint from its parent [m] in the canonical frame, for the
# reference subject of REFERENCE_HEIGHT. Proportions follow SMPL-X's neutral body.
REFERENCE_HEIGHT = 1.70


def _reference_offsets() -> np.ndarray:
    off = np.zeros((N_JOINTS, 3))

    def put(name: str, xyz: tuple[float, float, float]) -> None:
        off[JOINT_INDEX[name]] = xyz

    for side, s in (("left", 1.0), ("right", -1.0)):
        put(f"{side}_hip", (s * 0.090, -0.080, 0.000))
        put(f"{side}_knee", (s * 0.010, -0.400, 0.000))
        put(f"{side}_ankle", (0.000, -0.410, -0.030))
        put(f"{side}_foot", (s * 0.010, -0.055, 0.130))
        put(f"{side}_collar", (s * 0.070, 0.115, -0.010))
        put(f"{side}_shoulder", (s * 0.115, 0.030, -0.010))
        put(f"{side}_elbow", (s * 0.265, 0.000, 0.000))
        put(f"{side}_wrist", (s * 0.250, 0.000, 0.000))
        put(f"{side}_eye", (s * 0.032, 0.060, 0.085))
        # Fingers point along the arm (+-x) in the T-pose, palm down (-y).
        bases = {
            "index": (0.090, 0.002, 0.026),
            "middle": (0.095, 0.002, 0.006),
            "ring": (0.089, 0.000, -0.013),
            "pinky": (0.080, -0.003, -0.030),
        }
        lengths = {
            "index": (0.037, 0.022),
            "middle": (0.040, 0.025),
            "ring": (0.037, 0.024),
            "pinky": (0.030, 0.018),
        }
        for f, (bx, by, bz) in bases.items():
            put(f"{side}_{f}1", (s * bx, by, bz))
            put(f"{side}_{f}2", (s * lengths[f][0], 0.0, 0.0))
            put(f"{side}_{f}3", (s * lengths[f][1], 0.0, 0.0))
        # The thumb leaves the palm forward and down, then runs forward.
        put(f"{side}_thumb1", (s * 0.025, -0.012, 0.030))
        put(f"{side}_thumb2", (s * 0.025, -0.006, 0.022))
        put(f"{side}_thumb3", (s * 0.022, -0.003, 0.016))
    put("spine1", (0.000, 0.110, -0.010))
    put("spine2", (0.000, 0.130, 0.000))
    put("spine3", (0.000, 0.060, 0.010))
    put("neck", (0.000, 0.210, -0.020))
    put("head", (0.000, 0.090, 0.040))
    put("jaw", (0.000, -0.010, 0.050))
    return off


# Ends of the distal segments, used for drawing and height (not SMPL-X joints) [m].
HEAD_TOP_OFFSET = np.array([0.0, 0.14, 0.0])  # from the head joint
FINGERTIP_LENGTH = {"index": 0.020, "middle": 0.022, "ring": 0.021, "pinky": 0.018, "thumb": 0.020}


@dataclass(frozen=True)
class Skeleton:
    """A rest skeleton: joint offsets from the parent [m] in the canonical frame.

    `Skeleton.default(height)` scales the reference body to a subject's height;
    `proportions` scales groups of segments (legs, arms, torso, shoulders, hands)
    relative to the rest, keeping the standing height.
    """

    offsets: np.ndarray  # (55, 3) [m]

    @staticmethod
    def default(height: float = REFERENCE_HEIGHT, proportions: dict[str, float] | None = None
                ) -> Skeleton:
        if not np.isfinite(height) or not 0.5 <= height <= 2.5:
            raise ValueError(f"subject height {height!r} m is outside 0.5..2.5 m")
        off = _reference_offsets() * (height / REFERENCE_HEIGHT)
        groups = {
            "legs": ("hip", "knee", "ankle", "foot"),
            "arms": ("elbow", "wrist"),
            "shoulders": ("collar", "shoulder"),
            "torso": ("spine1", "spine2", "spine3", "neck"),
            "hands": ("index", "middle", "ring", "pinky", "thumb"),
        }
        for group, factor in (proportions or {}).items():
            if group not in groups:
                raise ValueError(
                    f"unknown proportion group {group!r}; groups are: {', '.join(groups)}")
            for i, name in enumerate(JOINT_NAMES):
                if any(part in name for part in groups[group]):
                    off[i] *= factor
        # Proportions change relative lengths; the standing height stays the one asked for.
        sk = Skeleton(offsets=off)
        return Skeleton(offsets=off * (height / sk.height)) if proportions else sk

    def rest_positions(self) -> np.ndarray:
        """Joint positions in the rest (T) pose with the pelvis at the origin, (55, 3) [m]."""
        pos = np.zeros((N_JOINTS, 3))
        for j in range(1, N_JOINTS):
            pos[j] = pos[PARENTS[j]] + self.offsets[j]
        return pos

    @property
    def height(self) -> float:
        """Standing height in the rest pose [m] (foot sole to head top)."""
        pos = self.rest_positions()
        top = pos[JOINT_INDEX["head"], 1] + HEAD_TOP_OFFSET[1] * self.scale
        return float(top - self.sole_height_below_pelvis())

    @property
    def scale(self) -> float:
        return float(abs(self.offsets[JOINT_INDEX["left_knee"], 1]) / 0.400)

    def sole_height_below_pelvis(self) -> float:
        """Height of the foot sole relative to the pelvis in the rest pose [m] (< 0)."""
        pos = self.rest_positions()
        return float(pos[JOINT_INDEX["left_foot"], 1] - 0.015 * self.scale)

    def pelvis_standing_height(self) -> float:
        """Pelvis height above the ground when standing straight [m]."""
        return -self.sole_height_below_pelvis()


# Bones to draw: (child, parent) for every joint but the root.
BONES: tuple[tuple[int, int], ...] = tuple((j, PARENTS[j]) for j in range(1, N_JOINTS))
