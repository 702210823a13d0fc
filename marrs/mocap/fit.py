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
  arm reaches it on the skeleton's arm lengths, so the fitted wrist lands on it); the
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
from marrs.mocap.align import axis_angles, cross, frames, smallest_rotations, unit
from marrs.mocap.align import sum_over as _sum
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
        default_factory=lambda: OneEuroConfig(min_cutoff=1.0, beta=20.0, d_cutoff=1.0))
    hands: HandFitConfig = field(default_factory=HandFitConfig)  # the hand landmarks' fit
    reach: bool = True  # an arm whose hand is seen reaches for the wrist the body's hand points give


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
_FINGER_JOINTS = [[J[f"{s}_{f}{n}"] for s in SIDES for f in HAND_FINGERS] for n in (1, 2, 3)]  # 3 x 10
_FINGER_LM = np.array([[idx[k] for _ in SIDES for idx in HAND_FINGERS.values()] for k in range(4)])
_PARENTS = np.array(PARENTS[1:])
_HAND_LM = [BODY[f"{s}_{p}"] for s in SIDES for p in ("wrist", "index", "pinky", "thumb")]
_TORSO = [BODY[n] for n in TORSO]
_TO_WORLD = np.diag(CAMERA_TO_WORLD)  # the camera-to-world matrix is diagonal: a sign per axis
assert np.array_equal(np.diag(_TO_WORLD), CAMERA_TO_WORLD)
_BODY_HAND_LM = np.array([[BODY[f"{s}_{p}"] for p in ("wrist", "index", "pinky")] for s in SIDES])
_LM_SHOULDERS = np.array([BODY[f"{s}_shoulder"] for s in SIDES])
_NECK = J["neck"]
_HEAD = [J["head"], J["jaw"], J["left_eye"], J["right_eye"]]
_SIDE_PER_FINGER = np.repeat(np.arange(2), len(HAND_FINGERS))
_LM_ELBOWS, _LM_WRISTS = np.array(_LM_LOWER[:2]), np.array(_LM_END[:2])


def _mix() -> tuple[np.ndarray, dict[str, list[int]]]:
    """The landmark differences a frame needs, as rows of one matrix over the 33 landmarks
    (so `_MIX @ landmarks` gives them all at once), and the rows of each group."""
    rows: list[tuple[tuple[float, str], ...]] = []
    groups: dict[str, list[int]] = {}

    def add(group: str, *terms: tuple[float, str]) -> None:
        groups.setdefault(group, []).append(len(rows))
        rows.append(terms)

    add("up", (0.5, "left_shoulder"), (0.5, "right_shoulder"), (-0.5, "left_hip"), (-0.5, "right_hip"))
    add("across", (1.0, "left_hip"), (-1.0, "right_hip"))
    add("across", (1.0, "left_shoulder"), (-1.0, "right_shoulder"))
    # the frames' first and second directions: feet, hands by the body's points, head
    for s in SIDES:
        add("frame1", (1.0, f"{s}_foot_index"), (-1.0, f"{s}_heel"))
    for s in SIDES:
        add("frame1", (0.5, f"{s}_index"), (0.5, f"{s}_pinky"), (-1.0, f"{s}_wrist"))
    add("frame1", (1.0, "left_ear"), (-1.0, "right_ear"))
    for s in SIDES:
        add("frame2", (1.0, f"{s}_ankle"), (-1.0, f"{s}_heel"))
    for s in SIDES:
        add("frame2", (1.0, f"{s}_index"), (-1.0, f"{s}_pinky"))
    add("frame2", (1.0, "nose"), (-0.5, "left_ear"), (-0.5, "right_ear"))
    names = {v: k for k, v in BODY.items()}
    for up, low, end in zip(_LM_UPPER, _LM_LOWER, _LM_END, strict=True):  # the limbs' two bones
        add("limb", (1.0, names[low]), (-1.0, names[up]))
        add("lower", (1.0, names[end]), (-1.0, names[low]))
    m = np.zeros((len(rows), N_BODY))
    for i, terms in enumerate(rows):
        for weight, name in terms:
            m[i, BODY[name]] += weight
    return m, groups


_MIX, _MIX_ROWS = _mix()
# the frames' first and second directions: the torso's two (pelvis, top of the spine: both
# about the up), then feet, hands by the body's points and head
_V_FRAME1 = [_MIX_ROWS["up"][0]] * 2 + _MIX_ROWS["frame1"]
_V_FRAME2 = _MIX_ROWS["across"] + _MIX_ROWS["frame2"]
_V_BONES = _MIX_ROWS["limb"] + _MIX_ROWS["lower"]


def _occlusion_limbs() -> list[tuple[str, list[int], list[int]]]:
    """Every limb the occlusion rule holds: its name, landmarks (LIMBS' own; the wrists'
    and hands' visibility is worked out per frame), joints."""
    out = [(name, [BODY[lm] for lm in lms], [J[j] for j in joints]) for name, (lms, joints) in LIMBS.items()]
    out += [(f"{s}_wrist", [], [J[f"{s}_wrist"]]) for s in SIDES]
    out += [(f"{s}_hand", [], [J[f"{s}_{f}{n}"] for f in HAND_FINGERS for n in (1, 2, 3)]) for s in SIDES]
    return out


_OCCLUSION_LIMBS = _occlusion_limbs()
_LIMB_LM = np.array([lms + lms[-1:] * (3 - len(lms)) for _, lms, _ in _OCCLUSION_LIMBS[:len(LIMBS)]])
_FOREARMS = [list(LIMBS).index(f"{s}_forearm") for s in SIDES]
_OCC_JOINTS = np.array([j for _, _, joints in _OCCLUSION_LIMBS for j in joints])
_OCC_LIMB = np.array([i for i, (_, _, joints) in enumerate(_OCCLUSION_LIMBS) for _ in joints])
# as index arrays: numpy converts a list on every use, which costs more than the work on a few rows
(_SPINE, _COLLARS, _SHOULDERS, _HIPS, _UPPER, _LOWER, _ANKLES, _FEET, _WRISTS, _FINGER_JOINTS, _HAND_LM,
 _LM_END, _HEAD, _V_FRAME1, _V_FRAME2, _V_BONES) = (
    np.array(x) for x in (_SPINE, _COLLARS, _SHOULDERS, _HIPS, _UPPER, _LOWER, _ANKLES, _FEET, _WRISTS,
                          _FINGER_JOINTS, _HAND_LM, _LM_END, _HEAD, _V_FRAME1, _V_FRAME2, _V_BONES))
_SOLE = np.concatenate([_ANKLES, _FEET])  # the rows whose lowest sets the floor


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


def _row_config(base: OneEuroConfig, special: OneEuroConfig, rows: list[int]) -> OneEuroConfig:
    """One filter's settings per landmark row (33, 1): `special`'s on `rows`, `base`'s on
    the others (the filter works element-wise, so this is two filters in one)."""
    def col(name: str) -> np.ndarray:
        v = np.full((N_BODY, 1), float(getattr(base, name)))
        v[rows] = getattr(special, name)
        return v

    return OneEuroConfig(min_cutoff=col("min_cutoff"), beta=col("beta"), d_cutoff=col("d_cutoff"), order=base.order)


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
        self._dt = 1 / 30
        self._set_rest()
        self.reset()

    def reset(self) -> None:
        """Forget the past (the person was lost): filters, held limbs."""
        self._t: float | None = None
        f, h = self.config.filter, self.config.hand_points_filter
        if f and h and f.order == h.order:  # one filter, the hand points' rows on their own settings
            f, h = _row_config(f, h, _HAND_LM), None
        self._f_body = OneEuroFilter(1 / 30, f) if f else None
        self._f_hand_points = OneEuroFilter(1 / 30, h) if h else None
        self._hand_fit.reset()
        self._body_prev: np.ndarray | None = None
        self._held = np.zeros((N_JOINTS, 3))  # last seen local rotations (axis-angle)
        self._seen = np.full(len(_OCCLUSION_LIMBS), np.nan)  # per limb: the last time it was seen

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
        self.frame_src = _src(np.concatenate([[self.rest_up, self.rest_up], self.frame_src1]),
                              np.concatenate([[self.rest_left, self.rest_shoulders], self.frame_src2]))
        self.limb_src = _src(self.limb_a, self.limb_n)
        # the body's hand points in the wrist's frame (wrist, index and pinky knuckles)
        # the body's hand points in the wrist's frame (wrist, index and pinky knuckles; the
        # thumb's, row 3, is where each frame's hand landmarks put it)
        self.hand_points = np.stack([[np.zeros(3), sk.offsets[J[f"{s}_index1"]], sk.offsets[J[f"{s}_pinky1"]],
                                      np.zeros(3)] for s in SIDES])
        self._hand_fit.set_skeleton(sk)
        self._arm_lengths = [np.linalg.norm(sk.offsets[[J[f"{s}_{j}"] for s in SIDES]], axis=-1)
                             for j in ("elbow", "wrist")]  # upper arms, forearms (2,) each [m]
        col = (lambda a, rows: a[rows, :, None])  # noqa: E731
        self._r = {"spine": col(sk.offsets, _SPINE), "collars": sk.offsets[_COLLARS],
                   "shoulder_dirs": self.dir[_SHOULDERS], "shoulders": col(sk.offsets, _SHOULDERS),
                   "hips": sk.offsets[_HIPS], "lower": col(sk.offsets, _LOWER),
                   "end_dirs": col(self.dir, _END), "ankles": col(sk.offsets, _ANKLES),
                   "feet": col(sk.offsets, _FEET)}  # the rest skeleton's pieces _globals takes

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
        finite = np.isfinite(body)
        ok = finite.all(1) & np.isfinite(vis) & (vis >= c.visible)
        if not (ok[_TORSO[0]] and ok[_TORSO[1]]):
            self.reset()
            return None
        dt = 1 / 30 if self._t is None else t - self._t
        if self._t is not None and not dt > 0:
            raise MocapError(f"landmark time {t} s is not after the last one ({self._t} s)")
        self._t, self._dt = t, dt
        world = np.where(finite, body, 0.0) * _TO_WORLD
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
                metric = h * (_TO_WORLD * [aspect, 1.0, aspect])  # image units, on x's scale
                pts[k] = metric - metric[0]
                have[k] = True
        hand_rot, finger_local, hand_local = self._hand_fit.fit(
            pts, have, dt, world.take(_HAND_LM, 0).reshape(2, 4, 3), ok.take(_HAND_LM).reshape(2, 4))
        G, P = self._globals(world, ok, have, hand_rot, finger_local, hand_local)
        local = np.empty((N_JOINTS, 3, 3))
        local[0] = G[0]
        local[1:] = G.take(_PARENTS, 0).swapaxes(-1, -2) @ G[1:]
        pose = np.zeros((N_ROWS, 3))
        pose[:N_JOINTS] = axis_angles(local)
        self._occlusion(pose, ok, have, t)
        sole = P[:, 1].take(_SOLE).min() - 0.015 * self.skeleton.scale
        pose[TRANSL_ROW, 1] = P[0, 1] - sole  # the lower foot on the floor
        return pose

    def _globals(self, w: np.ndarray, ok: np.ndarray, have: np.ndarray, hand_rot: np.ndarray,
                 finger_local: np.ndarray, hand_local: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """World rotations (55, 3, 3) and positions (55, 3) (hips' centre at the origin).

        Written for numpy's cost per call: index arrays through `take`, the rest
        skeleton's pieces cut once per skeleton (`_set_rest`), each group of joints in one
        product."""
        c, r = self.config, self._r
        G = np.empty((N_JOINTS, 3, 3))
        P = np.zeros((N_JOINTS, 3))
        V = _MIX @ w  # every landmark difference the frame needs, in one product (_MIX's rows)
        F = frames(V.take(_V_FRAME1, 0), V.take(_V_FRAME2, 0)) @ self.frame_src  # pelvis, spine top; feet, hands, head
        g0 = G[0] = F[0]
        p0 = P[0] = -g0 @ self.hip_centre  # the hips' centre is MediaPipe's origin
        step = _power(g0.T @ F[1], 1 / 3)  # the spine shares the turn to the shoulders
        step2 = step @ step
        spine = g0 @ np.stack([step, step2, step2 @ step])
        G[_SPINE] = spine
        ps = p0 + np.cumsum((np.stack([g0, spine[0], spine[1]]) @ r["spine"])[..., 0], 0)
        P[_SPINE] = ps
        g3 = spine[2]
        # collars: the shoulder onto its landmark; hips hang from the pelvis
        pc = ps[2] + r["collars"] @ g3.T
        gc = smallest_rotations(r["shoulder_dirs"] @ g3.T, w.take(_LM_SHOULDERS, 0) - pc) @ g3
        P[_COLLARS], G[_COLLARS] = pc, gc
        P[_SHOULDERS] = pc + (gc @ r["shoulders"])[..., 0]
        P[_HIPS] = p0 + r["hips"] @ g0.T
        # the four limbs: upper bone along its landmarks, bent in the plane of the lower one
        parent = np.stack([gc[0], gc[1], g0, g0])
        bones = V.take(_V_BONES, 0)  # the four limbs' upper, then lower bones: where their landmarks point
        a, lower = bones[:4], bones[4:]
        if c.reach and np.count_nonzero(have):  # a seen hand: the arm reaches for it
            targets = self._wrist_targets(w, ok, hand_rot, hand_local)
            upper_arm, forearm, fine = self._reach(P.take(_SHOULDERS, 0), targets, w.take(_LM_ELBOWS, 0))
            use = (have & ok.take(_LM_ELBOWS) & ok.take(_LM_WRISTS) & fine)[:, None]
            np.copyto(a[:2], upper_arm, where=use)
            np.copyto(lower[:2], forearm, where=use)
        ub = unit(bones)
        n = cross(ub[:4], ub[4:])
        bent = (_sum(n * n, -1) > c.straight * c.straight) & ok.take(_LM_END)  # a hidden end: no twist
        upper = smallest_rotations((parent @ self.limb_a[:, :, None])[..., 0], a) @ parent
        if np.count_nonzero(bent):
            np.copyto(upper, frames(a, n) @ self.limb_src, where=bent[:, None, None])
        G[_UPPER] = upper
        pl = P.take(_UPPER, 0) + (upper @ r["lower"])[..., 0]
        gl = smallest_rotations((upper @ r["end_dirs"])[..., 0], lower) @ upper
        P[_LOWER], G[_LOWER] = pl, gl
        pa = pl[2:] + (gl[2:] @ r["ankles"])[..., 0]
        feet = F[2:4]
        G[_ANKLES] = feet
        G[_FEET] = feet
        pf = pa + (feet @ r["feet"])[..., 0]
        P[_ANKLES], P[_FEET] = pa, pf
        # the wrists: the hand's landmarks' rotation, else the body's hand points', else the forearm
        wrists = gl[:2].copy()
        np.copyto(wrists, F[4:6], where=ok.take(_BODY_HAND_LM).all(1)[:, None, None])
        np.copyto(wrists, hand_rot, where=have[:, None, None])
        G[_WRISTS] = wrists
        head = F[6]
        G[_NECK] = g3 @ _power(g3.T @ head, 0.5)
        G[_HEAD] = head
        # fingers: the hand fit's local rotations down each chain (identities for a hand unseen)
        g = wrists.take(_SIDE_PER_FINGER, 0)  # (10, 3, 3)
        chain = finger_local.reshape(10, 3, 3, 3)
        for k in range(3):
            g = g @ chain[:, k]
            G[_FINGER_JOINTS[k]] = g
        return G, P

    def _wrist_targets(self, w: np.ndarray, ok: np.ndarray, rot: np.ndarray, local: np.ndarray) -> np.ndarray:
        """Where each wrist (2, 3) is by the body's wrist, index, pinky and thumb points
        together: each seen one less its place in the hand's frame (`rot`; the thumb's
        knuckle where the hand's landmarks `local`, in that frame, put it)."""
        self.hand_points[:, 3] = local[:, 2]
        est = w.take(_HAND_LM, 0).reshape(2, 4, 3) - self.hand_points @ rot.swapaxes(1, 2)
        seen = ok.take(_HAND_LM).reshape(2, 4, 1)
        n = _sum(seen, 1)
        return np.where(n > 0, _sum(est * seen, 1) / np.maximum(n, 1), w.take(_LM_WRISTS, 0))

    def _reach(self, shoulder: np.ndarray, wrist: np.ndarray, elbow: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Upper arms and forearms (bone vectors, (2, 3) each) from the fit's shoulders to
        the `wrist` targets on the skeleton's own arm lengths (so the fitted wrist lands on
        its target where the arm reaches), each elbow on the side of its landmark; and the
        rows where that is defined (a target off the shoulder, an elbow off the line)."""
        l1, l2 = self._arm_lengths
        dv = wrist - shoulder
        dist = np.sqrt(_sum(dv * dv, -1))
        axis = dv / np.maximum(dist, 1e-12)[:, None]
        reach = np.minimum(np.maximum(dist, np.abs(l1 - l2) + 1e-4), (l1 + l2) * (1.0 - 1e-4))
        x = (l1 * l1 - l2 * l2 + reach * reach) / (2.0 * reach)  # the elbow along the axis ...
        r = np.sqrt(np.maximum(l1 * l1 - x * x, 0.0))  # ... and off it
        e = elbow - shoulder
        pole = e - _sum(e * axis, -1)[:, None] * axis
        pn = np.sqrt(_sum(pole * pole, -1))
        upper = x[:, None] * axis + (r / np.maximum(pn, 1e-12))[:, None] * pole
        return upper, reach[:, None] * axis - upper, (dist > 1e-6) & (pn > 1e-6)

    def _occlusion(self, pose: np.ndarray, ok: np.ndarray, have: np.ndarray, t: float) -> None:
        """Limbs out of sight hold, then relax to rest (the rotation scaled towards zero);
        the others are remembered (_OCCLUSION_LIMBS: the limbs, their joints)."""
        c = self.config
        limbs = ok[_LIMB_LM].all(1)  # LIMBS' own landmarks, then each side's wrist and hand
        forearm = limbs[_FOREARMS]
        visible = np.concatenate([limbs, forearm & (have | ok[_BODY_HAND_LM].all(1)), forearm & have])
        self._seen[visible] = t
        since = t - np.where(np.isnan(self._seen), t, self._seen)
        relax = np.minimum(np.maximum((since - c.hold_s) / c.relax_s, 0.0), 1.0)[_OCC_LIMB]
        vis = visible[_OCC_LIMB][:, None]
        now = pose[_OCC_JOINTS]
        held = np.where(vis, now, self._held[_OCC_JOINTS])
        self._held[_OCC_JOINTS] = held
        pose[_OCC_JOINTS] = np.where(vis, now, held * (1.0 - relax[:, None]))
