"""VMC protocol bones (Unity HumanBodyBones) <-> SMPL-X rotations (numpy).

A VMC performer sends `/VMC/Ext/Root/Pos` (the avatar's root: position, quaternion x y z
w) and `/VMC/Ext/Bone/Pos` per bone (name, local position, local quaternion) in Unity's
left-handed frame (x right, y up, z forward). Taken here: a humanoid rig whose bones are
the identity in its T-pose (VRM's normalised bones, which VSeeFace, VirtualMotionCapture
and the other senders drive), facing +z. Unity -> SMPL-X is the mirror x -> -x: positions
(x, y, z) -> (-x, y, z), quaternions (x, y, z, w) -> (w, x, -y, -z).
"""

from __future__ import annotations

import numpy as np

from marrs.rotations import (
    axis_angle_to_quaternion,
    matrix_to_quaternion,
    quaternion_to_axis_angle,
    quaternion_to_matrix,
)  # fmt: skip
from marrs.skeleton import JOINT_INDEX, JOINT_NAMES, N_JOINTS, N_ROWS, TRANSL_ROW, Skeleton


def _bones() -> dict[str, str]:
    out = {"pelvis": "Hips", "spine1": "Spine", "spine2": "Chest", "spine3": "UpperChest",
           "neck": "Neck", "head": "Head", "jaw": "Jaw"}
    finger = {"index": "Index", "middle": "Middle", "ring": "Ring", "pinky": "Little", "thumb": "Thumb"}
    for s, S in (("left", "Left"), ("right", "Right")):
        out.update({f"{s}_hip": f"{S}UpperLeg", f"{s}_knee": f"{S}LowerLeg", f"{s}_ankle": f"{S}Foot",
                    f"{s}_foot": f"{S}Toes", f"{s}_collar": f"{S}Shoulder",
                    f"{s}_shoulder": f"{S}UpperArm", f"{s}_elbow": f"{S}LowerArm",
                    f"{s}_wrist": f"{S}Hand", f"{s}_eye": f"{S}Eye"})
        for f, F in finger.items():
            for n, part in ((1, "Proximal"), (2, "Intermediate"), (3, "Distal")):
                out[f"{s}_{f}{n}"] = f"{S}{F}{part}"
    return out


SMPLX_TO_UNITY: dict[str, str] = _bones()
UNITY_TO_JOINT: dict[str, int] = {u: JOINT_INDEX[j] for j, u in SMPLX_TO_UNITY.items()}
_MIRROR = np.array([-1.0, 1.0, 1.0])


def unity_to_quaternion(q_xyzw: np.ndarray) -> np.ndarray:
    """Unity (x, y, z, w) -> SMPL-X frame (w, x, y, z)."""
    q = np.asarray(q_xyzw, dtype=np.float64)
    return np.stack([q[..., 3], q[..., 0], -q[..., 1], -q[..., 2]], -1)


def quaternion_to_unity(q_wxyz: np.ndarray) -> np.ndarray:
    q = np.asarray(q_wxyz, dtype=np.float64)
    return np.stack([q[..., 1], -q[..., 2], -q[..., 3], q[..., 0]], -1)


def bones_to_pose(root: tuple[np.ndarray, np.ndarray] | None,
                  bones: dict[str, tuple[np.ndarray, np.ndarray]]) -> np.ndarray:
    """One SMPL-X pose (56, 3) from the root transform (position, quaternion xyzw) and the
    latest local transform of each Unity bone; bones not (yet) sent stay at rest."""
    pose = np.zeros((N_ROWS, 3))
    for name, (_, q) in bones.items():
        j = UNITY_TO_JOINT.get(name)
        if j is not None:
            pose[j] = quaternion_to_axis_angle(unity_to_quaternion(q))
    hips_p, hips_q = bones.get("Hips", (np.zeros(3), np.array([0.0, 0.0, 0.0, 1.0])))
    root_p, root_q = root if root is not None else (np.zeros(3), np.array([0.0, 0.0, 0.0, 1.0]))
    R_root = quaternion_to_matrix(unity_to_quaternion(root_q))
    R_hips = quaternion_to_matrix(unity_to_quaternion(hips_q))
    pose[0] = quaternion_to_axis_angle(matrix_to_quaternion(R_root @ R_hips))
    pose[TRANSL_ROW] = np.asarray(root_p) * _MIRROR + R_root @ (np.asarray(hips_p) * _MIRROR)
    return pose


def pose_to_bones(pose: np.ndarray, skeleton: Skeleton | None = None
                  ) -> tuple[tuple[np.ndarray, np.ndarray], list[tuple[str, np.ndarray, np.ndarray]]]:
    """A pose (56, 3) as a VMC performer would send it: the root (on the floor under the
    pelvis, no rotation) and every bone's (name, local position, local quaternion xyzw)."""
    pose = np.asarray(pose, dtype=np.float64)
    skeleton = skeleton or Skeleton.default()
    pelvis = pose[TRANSL_ROW]
    root = (np.array([pelvis[0], 0.0, pelvis[2]]) * _MIRROR, np.array([0.0, 0.0, 0.0, 1.0]))
    q = quaternion_to_unity(axis_angle_to_quaternion(pose[:N_JOINTS]))
    bones = []
    for j in range(N_JOINTS):
        name = SMPLX_TO_UNITY.get(JOINT_NAMES[j])
        if name is None:
            continue
        pos = np.array([0.0, pelvis[1], 0.0]) if j == 0 else skeleton.offsets[j] * _MIRROR
        bones.append((name, pos, q[j]))
    return root, bones
