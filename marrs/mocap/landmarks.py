"""MediaPipe's landmark topology on the project's skeleton, and landmarks made from poses.

Body: MediaPipe Pose's 33 world landmarks (metres, origin between the hips, the camera's
axes: x to the image's right, y down, z away from the camera), each with a visibility.
Hands: 21 landmarks per hand in image-normalised x, y (0..1) and a relative depth z on
x's scale. A subject facing the camera has its left on the image's right, so the camera
axes are the SMPL-X body's (x left, y up, z forward) with y and z flipped: CAMERA_TO_WORLD.

Where a landmark sits on the skeleton: the joints it names (shoulders, elbows, wrists,
hips, knees, ankles, the hand's joints), and points fixed in a joint's frame for the face,
heels, toe tips and fingertips (`LandmarkModel`); the same model serves the fit's rest
directions and the synthetic landmarks the tests make, at 1.70 m, scaled with the height.
"""

from __future__ import annotations

import numpy as np

from marrs.kinematics import forward_kinematics
from marrs.skeleton import FINGERTIP_LENGTH, JOINT_INDEX, Skeleton

N_BODY, N_HAND = 33, 21
CAMERA_TO_WORLD = np.diag([1.0, -1.0, -1.0])  # camera (x right, y down, z away) -> body frame

BODY_NAMES = (
    "nose", "left_eye_inner", "left_eye", "left_eye_outer", "right_eye_inner", "right_eye",
    "right_eye_outer", "left_ear", "right_ear", "mouth_left", "mouth_right", "left_shoulder",
    "right_shoulder", "left_elbow", "right_elbow", "left_wrist", "right_wrist", "left_pinky",
    "right_pinky", "left_index", "right_index", "left_thumb", "right_thumb", "left_hip",
    "right_hip", "left_knee", "right_knee", "left_ankle", "right_ankle", "left_heel",
    "right_heel", "left_foot_index", "right_foot_index",
)  # fmt: skip
BODY = {n: i for i, n in enumerate(BODY_NAMES)}

# Hand landmarks: 0 wrist; per finger its three joints then the tip. SMPL-X finger joints
# 1, 2, 3 are MediaPipe's MCP, PIP, DIP (the thumb's CMC, MCP, IP).
HAND_FINGERS = {"thumb": (1, 2, 3, 4), "index": (5, 6, 7, 8), "middle": (9, 10, 11, 12),
                "ring": (13, 14, 15, 16), "pinky": (17, 18, 19, 20)}

# Body landmarks that are SMPL-X joints.
BODY_JOINTS = {f"{s}_{j}": f"{s}_{k}" for s in ("left", "right")
               for j, k in (("shoulder", "shoulder"), ("elbow", "elbow"), ("wrist", "wrist"),
                            ("hip", "hip"), ("knee", "knee"), ("ankle", "ankle"),
                            ("pinky", "pinky1"), ("index", "index1"), ("thumb", "thumb2"))}

# Points fixed in a joint's frame at 1.70 m [m]: (landmark, joint, offset).
_FACE = {"nose": (0.0, 0.02, 0.11), "eye_inner": (0.015, 0.05, 0.09), "eye": (0.032, 0.05, 0.085),
         "eye_outer": (0.045, 0.05, 0.075), "ear": (0.075, 0.03, 0.0), "mouth": (0.025, -0.02, 0.09)}
HEEL = (0.0, -0.05, -0.045)  # from the ankle
TOE_TIP = (0.0, 0.0, 0.05)  # from the foot (toe base) joint


def _fixed_points() -> list[tuple[str, str, np.ndarray]]:
    out = [("nose", "head", np.array(_FACE["nose"]))]
    for s, sign in (("left", 1.0), ("right", -1.0)):
        for k in ("eye_inner", "eye", "eye_outer", "ear"):
            x, y, z = _FACE[k]
            out.append((f"{s}_{k}", "head", np.array([sign * x, y, z])))
        x, y, z = _FACE["mouth"]
        out.append((f"mouth_{s}", "head", np.array([sign * x, y, z])))
        out.append((f"{s}_heel", f"{s}_ankle", np.array(HEEL)))
        out.append((f"{s}_foot_index", f"{s}_foot", np.array(TOE_TIP)))
    return out


FIXED = _fixed_points()


def body_landmarks(positions: np.ndarray, rotations: np.ndarray, skeleton: Skeleton) -> np.ndarray:
    """World positions (..., 33, 3) of the body landmarks from FK positions / rotations."""
    out = np.empty(positions.shape[:-2] + (N_BODY, 3))
    for lm, j in BODY_JOINTS.items():
        out[..., BODY[lm], :] = positions[..., JOINT_INDEX[j], :]
    for lm, j, off in FIXED:
        ji = JOINT_INDEX[j]
        out[..., BODY[lm], :] = positions[..., ji, :] + rotations[..., ji, :, :] @ (off * skeleton.scale)
    return out


def fingertip_offset(side: str, finger: str, skeleton: Skeleton) -> np.ndarray:
    """The tip from the finger's last joint, in that joint's frame [m]."""
    d = skeleton.offsets[JOINT_INDEX[f"{side}_{finger}3"]]
    return d / np.linalg.norm(d) * FINGERTIP_LENGTH[finger] * skeleton.scale


def hand_landmarks(positions: np.ndarray, rotations: np.ndarray, skeleton: Skeleton, side: str
                   ) -> np.ndarray:
    """World positions (..., 21, 3) of one hand's landmarks."""
    out = np.empty(positions.shape[:-2] + (N_HAND, 3))
    out[..., 0, :] = positions[..., JOINT_INDEX[f"{side}_wrist"], :]
    for f, idx in HAND_FINGERS.items():
        for n, lm in enumerate(idx[:3], 1):
            out[..., lm, :] = positions[..., JOINT_INDEX[f"{side}_{f}{n}"], :]
        j3 = JOINT_INDEX[f"{side}_{f}3"]
        out[..., idx[3], :] = positions[..., j3, :] + rotations[..., j3, :, :] @ fingertip_offset(side, f, skeleton)
    return out


def synthetic_landmarks(pose: np.ndarray, skeleton: Skeleton | None = None, *, rng=None,
                        noise: float = 0.0, hand_noise: float | None = None,
                        dropout: float = 0.0, view_width: float = 2.0, aspect: float = 4 / 3):
    """What MediaPipe Holistic would report for poses (T, 56, 3) seen by a camera the
    subject faces: body (T, 33, 3) world landmarks in camera axes about the hips' centre,
    visibility (T, 33), hands (T, 2, 21, 3) image-normalised (left, right) for a view
    `view_width` [m] wide at the subject. `noise` [m] is added to every landmark (hands:
    `hand_noise`, default the same); with `dropout` a landmark vanishes (visibility 0.05,
    its position off by 30 cm) for 3..15 frames at that rate per frame."""
    skeleton = skeleton or Skeleton.default()
    rng = rng or np.random.default_rng(0)
    fk = forward_kinematics(np.asarray(pose, float), skeleton)
    body = body_landmarks(fk.positions, fk.rotations, skeleton)
    hands = np.stack([hand_landmarks(fk.positions, fk.rotations, skeleton, s) for s in ("left", "right")], 1)
    centre = 0.5 * (body[:, BODY["left_hip"]] + body[:, BODY["right_hip"]])
    body = (body - centre[:, None]) @ CAMERA_TO_WORLD.T  # the matrix is its own inverse
    hands = (hands - centre[:, None, None]) @ CAMERA_TO_WORLD.T
    hn = noise if hand_noise is None else hand_noise
    body = body + rng.normal(0.0, noise, body.shape) if noise else body
    hands = hands + rng.normal(0.0, hn, hands.shape) if hn else hands
    T = len(body)
    vis = np.full((T, N_BODY), 0.99)
    if dropout:
        for t in range(T):
            for lm in np.nonzero(rng.random(N_BODY) < dropout)[0]:
                span = int(rng.integers(3, 16))
                vis[t:t + span, lm] = 0.05
                body[t:t + span, lm] += rng.normal(0.0, 0.3, 3)
    view_h = view_width / aspect
    norm = np.empty_like(hands)
    norm[..., 0] = 0.5 + hands[..., 0] / view_width
    norm[..., 1] = 0.5 + hands[..., 1] / view_h
    norm[..., 2] = hands[..., 2] / view_width
    return body, vis, norm
