"""Camera landmarks -> SMPL-X rotations on the project's skeleton (numpy, per frame).

Bone directions give each joint's swing, neighbouring landmarks its twist:
- pelvis from the hip line and the torso's up (hips' centre -> shoulders' centre), at
  MediaPipe's origin (the world landmarks' origin is the hips' centre by definition), the
  top of the spine from the shoulder line and the same up, spine1..3 sharing the turn
  between them; the collars swing so the shoulders land on the shoulder landmarks;
- upper arms and thighs from the bone and the plane it makes with the next bone (the
  elbow and knee are hinges in that plane); nearly straight, the swing alone, with the
  twist from above; forearm and shin the hinge;
- the hand and fingers from the hand's landmarks (marrs.mocap.hand_fit: a rigid palm,
  fingers in their planes within anatomical limits), or the hand from the body's wrist,
  index and pinky points; a seen hand also places its wrist with those body points (the
  arm reaches it on the landmarks' own arm lengths, a median over the last frames); the
  feet from heel -> toe and heel -> ankle; the head from the ears and the nose, the neck
  taking half of its turn.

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
from marrs.mocap.align import cross, frames, smallest_rotations, unit
from marrs.mocap.hand_fit import HandFit, HandFitConfig
from marrs.mocap.landmarks import (
    BODY,
    CAMERA_TO_WORLD,
    FIXED,
    HAND_FINGERS,
    HEEL,
    N_BODY,
    N_HAND,
    TOE_TIP,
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
    # the body's wrist, index, pinky and thumb points (None: as the others)
    hand_points_filter: OneEuroConfig | None = field(
        default_factory=lambda: OneEuroConfig(min_cutoff=1.0, beta=40.0, d_cutoff=1.0))
    hands: HandFitConfig = field(default_factory=HandFitConfig)  # the hand landmarks' fit
    reach: bool = True  # an arm whose hand is seen reaches for the wrist the body's hand points give
    arm_frames: int = 90  # the last frames whose median landmark lengths the reaching arm takes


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
_HAND_LM = [BODY[f"{s}_{p}"] for s in SIDES for p in ("wrist", "index", "pinky", "thumb")]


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


def _src(first: np.ndarray, second: np.ndarray) -> np.ndarray:
    """The rest half of a triad (marrs.mocap.align.triad), computed once."""
    return np.swapaxes(frames(first, second), -1, -2)


class LandmarkFit:
    """Per frame: `fit(t, body, visibility, hands, aspect)` -> pose (56, 3) or None."""

    def __init__(self, config: FitConfig | None = None):
        self.config = config or FitConfig()
        self.skeleton = Skeleton.default(self.config.height or REFERENCE_HEIGHT)
        self._heights: list[float] = []
        self.height_estimated = self.config.height is not None
        self._hand_fit = HandFit(self.skeleton, self.config.hands)
        self._arm = np.full((2, 2), np.nan)  # per arm: its landmarks' upper arm, forearm [m]
        self._arm_seen = np.zeros((2, self.config.arm_frames, 2))  # ... the last frames' lengths
        self._arm_n = [0, 0]
        self._dt = 1 / 30
        self._set_rest()
        self._limbs = self._limb_table()
        self.reset()

    def reset(self) -> None:
        """Forget the past (the person was lost): filters, held limbs."""
        self._t: float | None = None
        f = self.config.filter
        self._f_body = OneEuroFilter(1 / 30, f) if f else None
        h = self.config.hand_points_filter
        self._f_hand_points = OneEuroFilter(1 / 30, h) if h else None
        self._hand_fit.reset()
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
        along_body = 0.5 * (r[[J[f"{s}_index1"] for s in SIDES]] + r[[J[f"{s}_pinky1"] for s in SIDES]]) - r[_WRISTS]
        across = r[[J[f"{s}_index1"] for s in SIDES]] - r[[J[f"{s}_pinky1"] for s in SIDES]]
        # rest pairs (first, second) of the frames: feet (2), hands from the body's points
        # (2), head (1)
        self.frame_src1 = np.concatenate([toe - heel, along_body, ears[None]])
        self.frame_src2 = np.concatenate([np.broadcast_to(-heel, (2, 3)), across, nose[None]])
        # the rest frames of the triads (transposed): torso, frames above, limbs
        self.torso_src = _src(np.stack([self.rest_up, self.rest_up]), np.stack([self.rest_left, self.rest_shoulders]))
        self.frame_src = _src(self.frame_src1, self.frame_src2)
        self.limb_src = _src(self.limb_a, self.limb_n)
        # the body's hand points in the wrist's frame (wrist, index and pinky knuckles)
        self.hand_points = np.stack([[np.zeros(3), sk.offsets[J[f"{s}_index1"]], sk.offsets[J[f"{s}_pinky1"]]]
                                     for s in SIDES])
        self._hand_fit.set_skeleton(sk)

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
        self._t, self._dt = t, dt
        world = np.where(np.isfinite(body), body, 0.0) @ CAMERA_TO_WORLD.T
        if self._body_prev is not None:  # occluded landmarks stay where they were last seen
            world = np.where(ok[:, None], world, self._body_prev)
        raw = world
        if self._f_body is not None:
            world = self._f_body(raw, dt)
        if self._f_hand_points is not None:  # the hands move fastest: a filter of their own
            world[_HAND_LM] = self._f_hand_points(raw[_HAND_LM], dt)
        self._body_prev = world
        self._estimate_height(world, ok)
        pts = np.zeros((2, N_HAND, 3))
        have = np.zeros(2, dtype=bool)
        for k, (s, h) in enumerate(zip(SIDES, hands, strict=True)):
            if h is None:
                continue
            h = np.asarray(h, dtype=np.float64)
            if h.shape != (N_HAND, 3):
                raise MocapError(f"{s} hand landmarks of shape {h.shape}; expected ({N_HAND}, 3)")
            if np.isfinite(h).all():
                metric = (h * [aspect, 1.0, aspect]) @ CAMERA_TO_WORLD.T  # image units, on x's scale
                pts[k] = metric - metric[0]
                have[k] = True
        hand_rot, finger_local, hand_local = self._hand_fit.fit(pts, have, dt)
        G, P = self._globals(world, ok, have, hand_rot, finger_local, hand_local)
        local = np.empty((N_JOINTS, 3, 3))
        local[0] = G[0]
        local[1:] = np.swapaxes(G[_PARENTS], -1, -2) @ G[1:]
        pose = np.zeros((N_ROWS, 3))
        pose[:N_JOINTS] = matrix_to_axis_angle(local)
        self._occlusion(pose, ok, have, t)
        sole = min(P[_ANKLES, 1].min(), P[_FEET, 1].min()) - 0.015 * self.skeleton.scale
        pose[TRANSL_ROW, 1] = P[0, 1] - sole  # the lower foot on the floor
        return pose

    def _globals(self, w: np.ndarray, ok: np.ndarray, have: np.ndarray, hand_rot: np.ndarray,
                 finger_local: np.ndarray, hand_local: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """World rotations (55, 3, 3) and positions (55, 3) (hips' centre at the origin)."""
        c, off, d = self.config, self.off, self.dir
        G = np.empty((N_JOINTS, 3, 3))
        P = np.zeros((N_JOINTS, 3))
        L = BODY
        up = 0.5 * (w[L["left_shoulder"]] + w[L["right_shoulder"]]) - 0.5 * (w[L["left_hip"]] + w[L["right_hip"]])
        torso = frames(np.stack([up, up]), np.stack([w[L["left_hip"]] - w[L["right_hip"]],
                                                     w[L["left_shoulder"]] - w[L["right_shoulder"]]])) @ self.torso_src
        G[0] = torso[0]
        P[0] = -G[0] @ self.hip_centre  # the hips' centre is MediaPipe's origin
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
        # frames: feet, hands (from the hand's landmarks, else the body's hand points), head
        dst1, dst2, rows = [], [], []
        for k, s in enumerate(SIDES):
            heel = w[L[f"{s}_heel"]]
            dst1.append(w[L[f"{s}_foot_index"]] - heel)
            dst2.append(w[L[f"{s}_ankle"]] - heel)
            rows.append(k)
        body_hand = [all(ok[L[f"{s}_{p}"]] for p in ("wrist", "index", "pinky")) for s in SIDES]
        for k, s in enumerate(SIDES):
            if not have[k] and body_hand[k]:
                idx, pky = w[L[f"{s}_index"]], w[L[f"{s}_pinky"]]
                dst1.append(0.5 * (idx + pky) - w[L[f"{s}_wrist"]])
                dst2.append(idx - pky)
                rows.append(2 + k)
        dst1.append(w[L["left_ear"]] - w[L["right_ear"]])
        dst2.append(w[L["nose"]] - 0.5 * (w[L["left_ear"]] + w[L["right_ear"]]))
        rows.append(4)
        R = frames(np.array(dst1), np.array(dst2)) @ self.frame_src[rows]
        hand = {row - 2: R[i] for i, row in enumerate(rows) if 2 <= row < 4}
        hand.update({k: hand_rot[k] for k in range(2) if have[k]})
        # the four limbs: upper bone along its landmarks, bent in the plane of the lower one
        parent = np.concatenate([G[_COLLARS], np.stack([G[0], G[0]])])
        a = w[_LM_LOWER] - w[_LM_UPPER]  # the bones point where their landmarks point
        lower = w[_LM_END] - w[_LM_LOWER]
        for k in np.flatnonzero(have) if c.reach else ():  # a seen hand: the arm reaches for it
            if ok[_LM_LOWER[k]] and ok[_LM_END[k]]:
                a[k], lower[k] = self._reach(k, P[_SHOULDERS[k]], self._wrist_target(k, w, ok, hand[k], hand_local[k]),
                                             w[_LM_LOWER[k]], a[k], lower[k])
        n = cross(unit(a), unit(lower))
        bent = (np.linalg.norm(n, axis=-1) > c.straight) & ok[_LM_END]  # a hidden end: no twist
        upper = smallest_rotations(np.einsum("nab,nb->na", parent, self.limb_a), a) @ parent
        if bent.any():
            upper[bent] = frames(a[bent], n[bent]) @ self.limb_src[bent]
        G[_UPPER] = upper
        P[_LOWER] = P[_UPPER] + np.einsum("nab,nb->na", upper, off[_LOWER])
        G[_LOWER] = smallest_rotations(np.einsum("nab,nb->na", upper, d[_END]), lower) @ upper
        P[_END] = P[_LOWER] + np.einsum("nab,nb->na", G[_LOWER], off[_END])
        G[_ANKLES] = R[:2]
        G[_FEET] = R[:2]
        P[_FEET] = P[_ANKLES] + np.einsum("nab,nb->na", R[:2], off[_FEET])
        G[_WRISTS] = G[_ELBOWS]
        for k, r in hand.items():
            G[_WRISTS[k]] = r
        head = R[-1]
        G[J["neck"]] = g3 @ _power(g3.T @ head, 0.5)
        G[[J["head"], J["jaw"], J["left_eye"], J["right_eye"]]] = head
        # fingers: the hand fit's local rotations down each chain; without a hand, at rest
        g = np.repeat(G[_WRISTS], len(HAND_FINGERS), axis=0)  # (10, 3, 3)
        chain = finger_local.reshape(10, 3, 3, 3)
        hand_seen = np.repeat(have, len(HAND_FINGERS))
        for k in range(3):
            if hand_seen.all():
                g = g @ chain[:, k]
            elif hand_seen.any():
                g = np.where(hand_seen[:, None, None], g @ chain[:, k], g)
            G[_FINGER_JOINTS[k]] = g
        return G, P

    def _wrist_target(self, k: int, w: np.ndarray, ok: np.ndarray, rot: np.ndarray, local: np.ndarray
                      ) -> np.ndarray:
        """Where the wrist is by the body's wrist, index, pinky and thumb points together:
        each seen one less its place in the hand's frame (`rot`; the thumb's knuckle where
        the hand's landmarks `local`, in that frame, put it)."""
        lms = [BODY[f"{SIDES[k]}_{p}"] for p in ("wrist", "index", "pinky", "thumb")]
        seen = ok[lms]
        if not seen.any():
            return w[lms[0]]
        place = np.concatenate([self.hand_points[k], local[2][None]])
        est = w[lms] - place @ rot.T
        return est[seen].mean(0)

    def _reach(self, k: int, shoulder: np.ndarray, wrist: np.ndarray, elbow: np.ndarray,
               upper: np.ndarray, lower: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Upper arm and forearm (bone vectors) of arm `k` from its shoulder landmark to
        `wrist`, the elbow on the side of its landmark, on the arm's landmark lengths
        (`upper`, `lower` this frame's bones) smoothed over time: the landmarks' own
        proportions, so the bones keep pointing where the landmarks do."""
        n = self._arm_n[k]
        self._arm_seen[k, n % len(self._arm_seen[k])] = (math.sqrt(float(upper @ upper)),
                                                       math.sqrt(float(lower @ lower)))
        self._arm_n[k] = n = n + 1
        if n <= 15 or n % 10 == 0:  # the median of the last frames' lengths, now and then
            self._arm[k] = np.median(self._arm_seen[k, :min(n, len(self._arm_seen[k]))], axis=0)
        l1, l2 = float(self._arm[k, 0]), float(self._arm[k, 1])
        dv = wrist - shoulder
        dist = math.sqrt(float(dv @ dv))
        if dist < 1e-6 or l1 < 1e-3 or l2 < 1e-3:
            return upper, lower
        axis = dv / dist
        dist = min(max(dist, abs(l1 - l2) + 1e-4), (l1 + l2) * (1.0 - 1e-4))
        x = (l1 * l1 - l2 * l2 + dist * dist) / (2.0 * dist)
        r = math.sqrt(max(l1 * l1 - x * x, 0.0))
        pole = (elbow - shoulder) - float((elbow - shoulder) @ axis) * axis
        pn = math.sqrt(float(pole @ pole))
        if pn < 1e-6:
            return upper, lower
        at = x * axis + r * pole / pn
        return at, dist * axis - at

    def _occlusion(self, pose: np.ndarray, ok: np.ndarray, have: np.ndarray, t: float) -> None:
        """Limbs out of sight hold, then relax to rest (the rotation scaled towards zero);
        the others are remembered."""
        c = self.config
        seen = {name: (all(ok[i] for i in lms), joints) for name, (lms, joints) in self._limbs.items()}
        for k, s in enumerate(SIDES):
            arm = seen[f"{s}_forearm"][0]
            body_hand = all(ok[BODY[f"{s}_{p}"]] for p in ("wrist", "index", "pinky"))
            seen[f"{s}_wrist"] = (arm and (bool(have[k]) or body_hand), np.array([_WRISTS[k]]))
            fingers = np.array([_FINGER_JOINTS[n][k * 5 + f] for f in range(5) for n in range(3)])
            seen[f"{s}_hand"] = (arm and bool(have[k]), fingers)
        for name, (visible, joints) in seen.items():
            if visible:
                self._seen[name] = t
                self._held[joints] = pose[joints]
            else:
                since = t - self._seen.get(name, t)
                relax = float(np.clip((since - c.hold_s) / c.relax_s, 0.0, 1.0))
                pose[joints] = self._held[joints] * (1.0 - relax)
