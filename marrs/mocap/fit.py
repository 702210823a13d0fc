"""Camera landmarks -> SMPL-X rotations on the project's skeleton (numpy, per frame).

Bone directions give each joint's swing, neighbouring landmarks its twist:
- pelvis from the hip line and the torso's up (hips' centre -> shoulders' centre), the
  top of the spine from the shoulder line and the same up, spine1..3 sharing the turn
  between them; the collars swing so the shoulders land on the shoulder landmarks;
- upper arms and thighs from the bone and the plane it makes with the next bone (the
  elbow and knee are hinges in that plane); nearly straight, the swing alone, with the
  twist from above; forearm and shin the hinge;
- the hand from its landmarks (wrist -> middle knuckle, index -> pinky knuckle), or from
  the body's wrist, index and pinky points; each finger bone the smallest swing onto its
  landmark bone; the feet from heel -> toe and heel -> ankle; the head from the ears and
  the nose, the neck taking half of its turn.

The subject's height comes from the landmarks' segment lengths (median over the first
frames with everything visible). The camera gives no depth: the pelvis stays above the
origin, at the height that puts the lower foot on the floor.

Visibility: a limb whose landmarks are occluded (visibility < `visible`) holds its last
rotations for `hold_s`, then relaxes to rest over `relax_s`; a frame without body
landmarks, or whose shoulders are occluded, gives no pose (the person is lost: the stream
pauses and the next frame after it starts a new segment); the hips, MediaPipe's origin,
are always taken, even out of the picture. Landmarks are filtered with a
One-Euro filter at their own sample times.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from marrs.errors import MocapError
from marrs.filtering import OneEuroConfig, OneEuroFilter
from marrs.mocap.align import cross, smallest_rotations, triad, unit
from marrs.mocap.landmarks import (
    BODY,
    CAMERA_TO_WORLD,
    FIXED,
    HAND_FINGERS,
    HEEL,
    N_BODY,
    N_HAND,
    TOE_TIP,
    fingertip_offset,
)  # fmt: skip
from marrs.rotations import axis_angle_to_matrix, matrix_to_axis_angle
from marrs.skeleton import (
    JOINT_INDEX,
    N_JOINTS,
    N_ROWS,
    PARENTS,
    REFERENCE_HEIGHT,
    TRANSL_ROW,
    Skeleton,
)  # fmt: skip

J = JOINT_INDEX
SIDES = ("left", "right")
FORWARD, BACKWARD = np.array([0.0, 0.0, 1.0]), np.array([0.0, 0.0, -1.0])  # elbows, knees bend


@dataclass(frozen=True)
class FitConfig:
    visible: float = 0.5  # landmark visibility below which it counts as occluded
    hold_s: float = 0.5  # [s] an occluded limb holds this long ...
    relax_s: float = 1.0  # [s] ... then relaxes to rest over this long
    straight: float = 0.25  # sin(bend) below which a limb counts as straight (twist from above)
    height: float | None = None  # the subject's height [m]; None: from the landmarks
    height_frames: int = 15  # frames with every segment visible that the estimate takes
    filter: OneEuroConfig | None = field(
        default_factory=lambda: OneEuroConfig(min_cutoff=0.5, beta=6.0, d_cutoff=1.0))


# Limbs: the landmarks that must be visible, the joints whose rotations they drive.
LIMBS = {
    **{f"{s}_upper_arm": ((f"{s}_shoulder", f"{s}_elbow"), (f"{s}_shoulder",)) for s in SIDES},
    **{f"{s}_forearm": ((f"{s}_shoulder", f"{s}_elbow", f"{s}_wrist"), (f"{s}_elbow",)) for s in SIDES},
    **{f"{s}_thigh": ((f"{s}_hip", f"{s}_knee"), (f"{s}_hip",)) for s in SIDES},
    **{f"{s}_shin": ((f"{s}_hip", f"{s}_knee", f"{s}_ankle"), (f"{s}_knee",)) for s in SIDES},
    **{f"{s}_foot": ((f"{s}_ankle", f"{s}_heel", f"{s}_foot_index"), (f"{s}_ankle",)) for s in SIDES},
    "head": (("nose", "left_ear", "right_ear"), ("neck", "head")),
}  # fmt: skip
TORSO = ("left_shoulder", "right_shoulder")  # the hips are MediaPipe's origin: always there
SEGMENTS = [(f"{s}_{a}", f"{s}_{b}", f"{s}_{c}") for s in SIDES
            for a, b, c in (("shoulder", "elbow", "elbow"), ("elbow", "wrist", "wrist"),
                            ("hip", "knee", "knee"), ("knee", "ankle", "ankle"))]


_SPINE = [J["spine1"], J["spine2"], J["spine3"]]
_COLLARS = [J[f"{s}_collar"] for s in SIDES]
_SHOULDERS = [J[f"{s}_shoulder"] for s in SIDES]
_HIPS = [J[f"{s}_hip"] for s in SIDES]
_UPPER = _SHOULDERS + _HIPS  # the four limbs: upper joint, lower joint, end
_LOWER = [J[f"{s}_elbow"] for s in SIDES] + [J[f"{s}_knee"] for s in SIDES]
_END = [J[f"{s}_wrist"] for s in SIDES] + [J[f"{s}_ankle"] for s in SIDES]
_LM_UPPER = [BODY[f"{s}_shoulder"] for s in SIDES] + [BODY[f"{s}_hip"] for s in SIDES]
_LM_LOWER = [BODY[f"{s}_elbow"] for s in SIDES] + [BODY[f"{s}_knee"] for s in SIDES]
_LM_END = [BODY[f"{s}_wrist"] for s in SIDES] + [BODY[f"{s}_ankle"] for s in SIDES]
_ANKLES = [J[f"{s}_ankle"] for s in SIDES]
_FEET = [J[f"{s}_foot"] for s in SIDES]
_WRISTS = [J[f"{s}_wrist"] for s in SIDES]
_ELBOWS = [J[f"{s}_elbow"] for s in SIDES]
_FINGER_JOINTS = [[J[f"{s}_{f}{n}"] for s in SIDES for f in HAND_FINGERS] for n in (1, 2, 3)]  # 3 x 10
_FINGER_LM = np.array([[idx[k] for _ in SIDES for idx in HAND_FINGERS.values()] for k in range(4)])
_PARENTS = np.array(PARENTS[1:])


def _power(R: np.ndarray, f: float) -> np.ndarray:
    """R^f for one rotation matrix of less than ~170 degrees (in floats: numpy's per-call
    cost would dominate the fit); larger ones take the general path."""
    (a, b, c), (d, e, g), (h, i, k) = R.tolist()
    cos = max(-1.0, min(1.0, 0.5 * (a + e + k - 1.0)))
    if cos < -0.99:
        return axis_angle_to_matrix(matrix_to_axis_angle(R) * f)
    theta = math.acos(cos)
    vx, vy, vz = i - g, c - h, d - b  # 2 sin(theta) * axis
    if theta > 1e-7:
        s = 2.0 * math.sin(theta)
        x, y, z, t = vx / s, vy / s, vz / s, theta * f
    else:  # tiny: the vector part is the angle itself
        n = 0.5 * math.sqrt(vx * vx + vy * vy + vz * vz)
        if n < 1e-12:
            return np.eye(3)
        x, y, z, t = 0.5 * vx / n, 0.5 * vy / n, 0.5 * vz / n, n * f
    ct, st = math.cos(t), math.sin(t)
    C = 1.0 - ct
    return np.array([[ct + x * x * C, x * y * C - z * st, x * z * C + y * st],
                     [y * x * C + z * st, ct + y * y * C, y * z * C - x * st],
                     [z * x * C - y * st, z * y * C + x * st, ct + z * z * C]])


class LandmarkFit:
    """Per frame: `fit(t, body, visibility, hands, aspect)` -> pose (56, 3) or None."""

    def __init__(self, config: FitConfig | None = None):
        self.config = config or FitConfig()
        self.skeleton = Skeleton.default(self.config.height or REFERENCE_HEIGHT)
        self._heights: list[float] = []
        self.height_estimated = self.config.height is not None
        self._set_rest()
        self._limbs = self._limb_table()
        self.reset()

    def reset(self) -> None:
        """Forget the past (the person was lost): filters, held limbs."""
        self._t: float | None = None
        f = self.config.filter
        self._f_body = OneEuroFilter(1 / 30, f) if f else None
        self._f_hands = {s: OneEuroFilter(1 / 30, f) if f else None for s in SIDES}
        self._body_prev: np.ndarray | None = None
        self._held = np.zeros((N_JOINTS, 3))  # last seen local rotations (axis-angle)
        self._seen: dict[str, float] = {}  # limb -> last time it was seen

    @property
    def height(self) -> float:
        return float(self.skeleton.height)

    def _set_rest(self) -> None:
        sk = self.skeleton
        r = self.rest = sk.rest_positions()
        self.off = sk.offsets
        self.dir = unit(sk.offsets)
        self.rest_left = r[J["left_hip"]] - r[J["right_hip"]]
        self.rest_shoulders = r[J["left_shoulder"]] - r[J["right_shoulder"]]
        self.rest_up = 0.5 * (r[J["left_shoulder"]] + r[J["right_shoulder"]]) - 0.5 * (
            r[J["left_hip"]] + r[J["right_hip"]])
        self.hip_centre = 0.5 * (r[J["left_hip"]] + r[J["right_hip"]])  # from the pelvis
        head = {lm: o for lm, j, o in FIXED if j == "head"}
        ears = (head["left_ear"] - head["right_ear"]) * sk.scale
        nose = (head["nose"] - 0.5 * (head["left_ear"] + head["right_ear"])) * sk.scale
        bend = np.stack([FORWARD, FORWARD, BACKWARD, BACKWARD])
        self.limb_a = self.dir[_LOWER]  # upper bones at rest
        self.limb_n = cross(self.limb_a, bend)  # their bend axes at rest
        toe = sk.offsets[_FEET] + np.asarray(TOE_TIP) * sk.scale
        heel = np.asarray(HEEL) * sk.scale
        along = r[[J[f"{s}_middle1"] for s in SIDES]] - r[_WRISTS]
        along_body = 0.5 * (r[[J[f"{s}_index1"] for s in SIDES]] + r[[J[f"{s}_pinky1"] for s in SIDES]]) - r[_WRISTS]
        across = r[[J[f"{s}_index1"] for s in SIDES]] - r[[J[f"{s}_pinky1"] for s in SIDES]]
        # rest pairs (first, second) of the frames: feet (2), hands from hand landmarks (2),
        # hands from the body's points (2), head (1)
        self.frame_src1 = np.concatenate([toe - heel, along, along_body, ears[None]])
        self.frame_src2 = np.concatenate([np.broadcast_to(-heel, (2, 3)), across, across, nose[None]])
        tips = np.array([fingertip_offset(s, f, sk) for s in SIDES for f in HAND_FINGERS])
        self.finger_base = sk.offsets[_FINGER_JOINTS[0]]  # knuckles from the wrist
        self.finger_bones = [sk.offsets[_FINGER_JOINTS[1]], sk.offsets[_FINGER_JOINTS[2]], tips]
        self.finger_dirs = [unit(b) for b in self.finger_bones]
        palm = [J[f"{s}_{f}1"] for s in SIDES for f in ("index", "middle", "pinky")]
        self.palm_len = np.linalg.norm(sk.offsets[palm], axis=-1).reshape(2, 3)  # wrist -> knuckles

    def _hand_metric(self, h: np.ndarray | None, side: int) -> np.ndarray:
        """A hand's landmarks (21, 3) about its wrist in metres: image units scaled by the
        skeleton's wrist-to-knuckle lengths (index, middle, pinky)."""
        if h is None:
            return np.zeros((N_HAND, 3))
        seen = np.linalg.norm(h[[5, 9, 17]], axis=-1)
        return h * float(np.median(self.palm_len[side] / np.maximum(seen, 1e-9)))

    def _limb_table(self) -> dict[str, tuple[list[int], np.ndarray]]:
        return {name: ([BODY[lm] for lm in lms], np.array([J[j] for j in joints]))
                for name, (lms, joints) in LIMBS.items()}

    def _estimate_height(self, body: np.ndarray, ok: np.ndarray) -> None:
        if self.height_estimated or not all(ok[BODY[a]] for seg in SEGMENTS for a in seg[:2]):
            return
        ref = Skeleton.default(REFERENCE_HEIGHT)
        r = ref.rest_positions()
        ratios = [np.linalg.norm(body[BODY[b]] - body[BODY[a]]) / np.linalg.norm(ref.offsets[J[j]])
                  for a, b, j in SEGMENTS]
        ratios.append(np.linalg.norm(body[BODY["left_shoulder"]] - body[BODY["right_shoulder"]])
                      / np.linalg.norm(r[J["left_shoulder"]] - r[J["right_shoulder"]]))
        self._heights.append(REFERENCE_HEIGHT * float(np.median(ratios)))
        h = float(np.clip(np.median(self._heights), 1.0, 2.3))  # the running estimate until fixed
        if abs(h - self.skeleton.height) > 0.003:
            self.skeleton = Skeleton.default(h)
            self._set_rest()
        self.height_estimated = len(self._heights) >= self.config.height_frames

    def fit(self, t: float, body: np.ndarray | None, visibility: np.ndarray | None = None,
            hands: tuple[np.ndarray | None, np.ndarray | None] = (None, None),
            aspect: float = 4 / 3) -> np.ndarray | None:
        """One camera frame at time `t` [s]: body world landmarks (33, 3) in camera axes
        (None: nobody seen), their visibility (33,), each hand's landmarks (21, 3) image-
        normalised or None, the image's width / height."""
        c = self.config
        if body is None:
            self.reset()
            return None
        body = np.asarray(body, dtype=np.float64)
        if body.shape != (N_BODY, 3):
            raise MocapError(f"body landmarks of shape {body.shape}; expected ({N_BODY}, 3)")
        vis = np.ones(N_BODY) if visibility is None else np.asarray(visibility, dtype=np.float64)
        if vis.shape != (N_BODY,):
            raise MocapError(f"visibility of shape {vis.shape}; expected ({N_BODY},)")
        ok = np.isfinite(body).all(1) & np.isfinite(vis) & (vis >= c.visible)
        if not all(ok[BODY[n]] for n in TORSO):
            self.reset()
            return None
        dt = 1 / 30 if self._t is None else t - self._t
        if self._t is not None and not dt > 0:
            raise MocapError(f"landmark time {t} s is not after the last one ({self._t} s)")
        self._t = t
        world = np.where(np.isfinite(body), body, 0.0) @ CAMERA_TO_WORLD.T
        if self._body_prev is not None:  # occluded landmarks stay where they were last seen
            world = np.where(ok[:, None], world, self._body_prev)
        if self._f_body is not None:
            world = self._f_body(world, dt)
        self._body_prev = world
        self._estimate_height(world, ok)
        hand_pts: dict[str, np.ndarray] = {}
        for s, h in zip(SIDES, hands, strict=True):
            filt = self._f_hands[s]
            if h is None or not np.isfinite(np.asarray(h, dtype=np.float64)).all():
                if filt is not None:
                    filt.reset()
                continue
            h = np.asarray(h, dtype=np.float64)
            if h.shape != (N_HAND, 3):
                raise MocapError(f"{s} hand landmarks of shape {h.shape}; expected ({N_HAND}, 3)")
            metric = (h * [aspect, 1.0, aspect]) @ CAMERA_TO_WORLD.T  # image units, on x's scale
            metric = metric - metric[0]
            hand_pts[s] = filt(metric, dt) if filt is not None else metric
        G, P = self._globals(world, ok, hand_pts)
        local = np.empty((N_JOINTS, 3, 3))
        local[0] = G[0]
        local[1:] = np.swapaxes(G[_PARENTS], -1, -2) @ G[1:]
        pose = np.zeros((N_ROWS, 3))
        pose[:N_JOINTS] = matrix_to_axis_angle(local)
        self._occlusion(pose, ok, hand_pts, t)
        sole = min(P[_ANKLES, 1].min(), P[_FEET, 1].min()) - 0.015 * self.skeleton.scale
        pose[TRANSL_ROW, 1] = P[0, 1] - sole  # the lower foot on the floor
        return pose

    def _globals(self, w: np.ndarray, ok: np.ndarray, hands: dict) -> tuple[np.ndarray, np.ndarray]:
        """World rotations (55, 3, 3) and positions (55, 3) (hips' centre at the origin)."""
        c, off, d = self.config, self.off, self.dir
        G = np.empty((N_JOINTS, 3, 3))
        P = np.zeros((N_JOINTS, 3))
        L = BODY
        up = 0.5 * (w[L["left_shoulder"]] + w[L["right_shoulder"]]) - 0.5 * (w[L["left_hip"]] + w[L["right_hip"]])
        torso = triad(np.stack([self.rest_up, self.rest_up]), np.stack([self.rest_left, self.rest_shoulders]),
                      np.stack([up, up]), np.stack([w[L["left_hip"]] - w[L["right_hip"]],
                                                    w[L["left_shoulder"]] - w[L["right_shoulder"]]]))
        G[0] = torso[0]
        P[0] = 0.5 * (w[L["left_hip"]] + w[L["right_hip"]]) - G[0] @ self.hip_centre
        step = _power(G[0].T @ torso[1], 1 / 3)  # the spine shares the turn to the shoulders
        for j in _SPINE:
            p = PARENTS[j]
            G[j] = G[p] @ step
            P[j] = P[p] + G[p] @ off[j]
        g3 = G[J["spine3"]]
        # collars: the shoulder onto its landmark; hips hang from the pelvis
        P[_COLLARS] = P[J["spine3"]] + off[_COLLARS] @ g3.T
        G[_COLLARS] = smallest_rotations(d[_SHOULDERS] @ g3.T, w[[L["left_shoulder"], L["right_shoulder"]]] - P[_COLLARS]) @ g3
        P[_SHOULDERS] = P[_COLLARS] + np.einsum("nab,nb->na", G[_COLLARS], off[_SHOULDERS])
        P[_HIPS] = P[0] + off[_HIPS] @ G[0].T
        # the four limbs: upper bone along its landmarks, bent in the plane of the lower one
        parent = np.concatenate([G[_COLLARS], np.stack([G[0], G[0]])])
        a = w[_LM_LOWER] - w[_LM_UPPER]  # the bones point where their landmarks point
        lower = w[_LM_END] - w[_LM_LOWER]
        n = cross(unit(a), unit(lower))
        bent = (np.linalg.norm(n, axis=-1) > c.straight) & ok[_LM_END]  # a hidden end: no twist
        upper = smallest_rotations(np.einsum("nab,nb->na", parent, self.limb_a), a) @ parent
        if bent.any():
            upper[bent] = triad(self.limb_a[bent], self.limb_n[bent], a[bent], n[bent])
        G[_UPPER] = upper
        P[_LOWER] = P[_UPPER] + np.einsum("nab,nb->na", upper, off[_LOWER])
        G[_LOWER] = smallest_rotations(np.einsum("nab,nb->na", upper, d[_END]), lower) @ upper
        P[_END] = P[_LOWER] + np.einsum("nab,nb->na", G[_LOWER], off[_END])
        # frames: feet, hands, head
        dst1, dst2, rows = [], [], []
        for k, s in enumerate(SIDES):
            heel = w[L[f"{s}_heel"]]
            dst1.append(w[L[f"{s}_foot_index"]] - heel)
            dst2.append(w[L[f"{s}_ankle"]] - heel)
            rows.append(k)
        for k, s in enumerate(SIDES):
            h = hands.get(s)
            if h is not None:
                dst1.append(h[9] - h[0])
                dst2.append(h[5] - h[17])
                rows.append(2 + k)
            elif all(ok[L[f"{s}_{p}"]] for p in ("wrist", "index", "pinky")):
                idx, pky = w[L[f"{s}_index"]], w[L[f"{s}_pinky"]]
                dst1.append(0.5 * (idx + pky) - w[L[f"{s}_wrist"]])
                dst2.append(idx - pky)
                rows.append(4 + k)
        dst1.append(w[L["left_ear"]] - w[L["right_ear"]])
        dst2.append(w[L["nose"]] - 0.5 * (w[L["left_ear"]] + w[L["right_ear"]]))
        rows.append(6)
        R = triad(self.frame_src1[rows], self.frame_src2[rows], np.array(dst1), np.array(dst2))
        G[_ANKLES] = R[:2]
        G[_FEET] = R[:2]
        P[_FEET] = P[_ANKLES] + np.einsum("nab,nb->na", R[:2], off[_FEET])
        G[_WRISTS] = G[_ELBOWS]
        for k, row in enumerate(rows[2:-1], 2):
            G[_WRISTS[row % 2]] = R[k]
        head = R[-1]
        G[J["neck"]] = g3 @ _power(g3.T @ head, 0.5)
        G[[J["head"], J["jaw"], J["left_eye"], J["right_eye"]]] = head
        # fingers: from the wrist out, each bone swung from where the chain has reached to
        # its next landmark (the hand's landmarks scaled to the skeleton, placed at its wrist)
        wrist_of = np.repeat(G[_WRISTS], len(HAND_FINGERS), axis=0)  # (10, 3, 3)
        have = np.repeat([s in hands for s in SIDES], len(HAND_FINGERS))
        for k in range(3):
            G[_FINGER_JOINTS[k]] = wrist_of
        if have.any():
            pts = np.stack([self._hand_metric(hands.get(s), k) for k, s in enumerate(SIDES)])
            pts = pts + P[_WRISTS][:, None]
            side = np.repeat([0, 1], len(HAND_FINGERS))
            prev = wrist_of
            pos = P[_WRISTS][side] + np.einsum("nab,nb->na", wrist_of, self.finger_base)
            for k in range(3):
                target = pts[side, _FINGER_LM[k + 1]] - pos
                cur = smallest_rotations(np.einsum("nab,nb->na", prev, self.finger_dirs[k]), target) @ prev
                cur = np.where(have[:, None, None], cur, wrist_of)
                G[_FINGER_JOINTS[k]] = cur
                pos = pos + np.einsum("nab,nb->na", cur, self.finger_bones[k])
                prev = cur
        return G, P

    def _occlusion(self, pose: np.ndarray, ok: np.ndarray, hands: dict, t: float) -> None:
        """Limbs out of sight hold, then relax to rest (the rotation scaled towards zero);
        the others are remembered."""
        c = self.config
        seen = {name: (all(ok[i] for i in lms), joints) for name, (lms, joints) in self._limbs.items()}
        for k, s in enumerate(SIDES):
            arm = seen[f"{s}_forearm"][0]
            body_hand = all(ok[BODY[f"{s}_{p}"]] for p in ("wrist", "index", "pinky"))
            seen[f"{s}_wrist"] = (arm and (s in hands or body_hand), np.array([_WRISTS[k]]))
            fingers = np.array([_FINGER_JOINTS[n][k * 5 + f] for f in range(5) for n in range(3)])
            seen[f"{s}_hand"] = (arm and s in hands, fingers)
        for name, (visible, joints) in seen.items():
            if visible:
                self._seen[name] = t
                self._held[joints] = pose[joints]
            else:
                since = t - self._seen.get(name, t)
                relax = float(np.clip((since - c.hold_s) / c.relax_s, 0.0, 1.0))
                pose[joints] = self._held[joints] * (1.0 - relax)
