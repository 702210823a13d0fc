"""A hand's 21 landmarks -> the wrist's world rotation and the finger joints' local
rotations on the project's skeleton (numpy, both hands at once).

- The palm is rigid: the wrist and the five finger bases (thumb CMC, the four MCPs) are
  fixed in the wrist's frame, so the wrist's rotation and the hand's image-to-metre scale
  are a best-fit similarity (Umeyama) of the landmarks onto the hand's model: the palm's
  six at weight 1, the fingers' fifteen where last frame's fit put them at
  `finger_weight` (they reach further from the wrist than the palm, so they steady its
  turn; a hand just back in view takes its palm alone), and the body's wrist, index,
  pinky and thumb points (metric, on last frame's scale) at `body_weight`. The scale
  (which changes only with the hand's distance from the camera) is smoothed over time;
  the rotation is One-Euro filtered.
- The landmarks are then taken into the wrist's frame as that filtered rotation turns
  it, where they move only as the fingers do, and filtered there (fingers move slower
  than the hand turns).
- The four fingers: the MCP joint swings (spread, about the palm's normal) and flexes,
  the PIP and DIP joints are hinges, so a finger lies in one plane through its MCP: the
  spread is that plane's best fit (its in-palm direction, pulled towards rest when the
  finger's points lie too near the MCP to say), the three flexions a least-squares fit of
  the chain (the skeleton's bone lengths) to the PIP, DIP and tip landmarks (Gauss-Newton,
  within anatomical limits).
- The thumb bone by bone: each joint the smallest swing from where its chain has reached
  to its next landmark.
- The fitted hand's 21 points in the wrist's frame (`_model`) go back with the
  rotations: they place the wrist against the body's hand points (marrs.mocap.fit).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from marrs.filtering import OneEuroConfig, OneEuroFilter
from marrs.mocap.align import frames, smallest_rotations, solve3, unit
from marrs.mocap.landmarks import HAND_FINGERS, fingertip_offset
from marrs.skeleton import JOINT_INDEX, Skeleton

SIDES = ("left", "right")
FOUR = ("index", "middle", "ring", "pinky")
PALM = [0, 1, 5, 9, 13, 17]  # wrist, thumb CMC, the four MCPs: rigid in the wrist's frame
_ANCHORS = np.array([0, 5, 17, 2])  # the hand landmarks the body's wrist, index, pinky and thumb points are
PALMAR = np.array([0.0, -1.0, 0.0])  # the way fingers flex at rest (the palm faces -y)
# Anatomical ranges [rad]: spread (abduction) at the MCP, flexion at MCP, PIP, DIP
# (a little hyperextension allowed).
SPREAD_LIMIT = 0.45
FLEX_LIMITS = np.array([[-0.5, 1.65], [-0.1, 1.95], [-0.2, 1.6]])


@dataclass(frozen=True)
class HandFitConfig:
    scale_s: float = 0.2  # [s] time constant of the image-to-metre scale's smoothing
    spread_prior: float = 0.04  # [m] pull of the rest direction in the finger-plane fit
    iterations: int = 2  # Gauss-Newton steps of the finger chains (from the bone-by-bone start)
    finger_weight: float = 0.1  # weight of the fingers' points (last frame's fit) in the palm's, the palm's 1
    body_weight: float = 0.15  # weight of the body's hand points [per m^2 against the hand's per image unit^2]
    rotation: OneEuroConfig | None = field(
        default_factory=lambda: OneEuroConfig(min_cutoff=2.0, beta=0.5, d_cutoff=1.0))
    shape: OneEuroConfig | None = field(
        default_factory=lambda: OneEuroConfig(min_cutoff=1.0, beta=0.5, d_cutoff=1.0))


# Planar three-bone chains as row vectors times these: differences along the chain, sums
# from its root, and the Jacobian's spans (bones j..k, flattened [i, (k, j)]).
_I3 = np.eye(3)
_DIFF = np.eye(3) - np.eye(3, k=1)  # x @ _DIFF: x_k - x_{k-1}
_CUMSUM = np.triu(np.ones((3, 3)))  # x @ _CUMSUM: the sum over i <= k
_SPANS = np.array([[[float(j <= i <= k) for j in range(3)] for k in range(3)] for i in range(3)]).reshape(3, 9)


class HandFit:
    """`fit(points, have, dt, anchors, anchor_seen)`: points (2, 21, 3) each hand's
    landmarks about its wrist in world axes (any common unit: image units), have (2,)
    which hands were seen, optionally the body's wrist, index, pinky and thumb points
    (2, 4, 3) [m, world axes] and which of them are seen (2, 4) -> (wrist rotations
    (2, 3, 3), finger local rotations (2, 5, 3, 3, 3) in HAND_FINGERS' order, the fitted
    hand's landmarks in the wrist's frame [m] (2, 21, 3))."""

    def __init__(self, skeleton: Skeleton, config: HandFitConfig | None = None):
        self.config = config or HandFitConfig()
        self.set_skeleton(skeleton)
        self.reset()

    def set_skeleton(self, sk: Skeleton) -> None:
        off = sk.offsets
        names = list(HAND_FINGERS)
        # the four fingers, (2, 4, ...): MCP position, bone lengths, rest direction, hinge
        self.mcp = np.stack([off[[JOINT_INDEX[f"{s}_{f}1"] for f in FOUR]] for s in SIDES])
        seg = [np.stack([off[[JOINT_INDEX[f"{s}_{f}{n}"] for f in FOUR]] for s in SIDES]) for n in (2, 3)]
        tip = np.stack([[fingertip_offset(s, f, sk) for f in FOUR] for s in SIDES])
        self.length = np.stack([np.linalg.norm(b, axis=-1) for b in (*seg, tip)], -1)  # (2, 4, 3)
        self.d0 = unit(seg[0])
        self._d0_angle = np.arctan2(self.d0[..., 2], self.d0[..., 0])  # its direction from x towards z
        self._mcp_row = np.array([1.0, 0.0, 0.0])  # the spread turns the MCP alone
        self.hinge_sign = np.sign(np.cross(self.d0, PALMAR)[..., 2])  # flexion is about -+z
        self.lm = np.array([[HAND_FINGERS[f][1:] for f in FOUR]] * 2)  # (2, 4, 3) PIP, DIP, tip
        self._lm_flat = self.lm + 21 * np.arange(2)[:, None, None]  # into both hands' (42, 3)
        d0xz = self.d0[..., ::2]
        self._prior = self.config.spread_prior ** 2 * d0xz[..., :, None] * d0xz[..., None, :]
        # the thumb: its base and bones in its own frames
        self.thumb_base = np.stack([off[JOINT_INDEX[f"{s}_thumb1"]] for s in SIDES])
        self.thumb_bones = [np.stack([off[JOINT_INDEX[f"{s}_thumb{n}"]] for s in SIDES]) for n in (2, 3)]
        self.thumb_bones.append(np.stack([fingertip_offset(s, "thumb", sk) for s in SIDES]))
        self.thumb_dirs = [unit(b) for b in self.thumb_bones]
        self._rest_rot = np.broadcast_to(np.eye(3), (2, 3, 3))
        self._rest_fingers = np.broadcast_to(np.eye(3), (2, 5, 3, 3, 3))
        order = [names.index(f) for f in FOUR] + [names.index("thumb")]  # _fingers' rows
        self._order = np.array([order.index(j) for j in range(5)])  # -> HAND_FINGERS' order
        # each finger's chain (HAND_FINGERS' order): its base in the wrist's frame, then its
        # bones in their joints' frames, for the hand's model points (_model)
        self._base = np.stack([[off[JOINT_INDEX[f"{s}_{f}1"]] for f in HAND_FINGERS] for s in SIDES])
        self._bones = [np.stack([[off[JOINT_INDEX[f"{s}_{f}{n}"]] for f in HAND_FINGERS] for s in SIDES])[..., None]
                       for n in (2, 3)]
        self._bones.append(np.stack([[fingertip_offset(s, f, sk) for f in HAND_FINGERS] for s in SIDES])[..., None])
        self._rest_model = self._model(self._rest_fingers)
        w = np.full(21, self.config.finger_weight)
        w[PALM] = 1.0
        fresh = np.where(np.isin(np.arange(21), PALM), 1.0, 0.0)  # a hand just back in view: its palm alone
        self._weights = np.stack([w / w.sum(), fresh / fresh.sum()])[..., None]  # (2: followed, fresh; 21, 1)

    def reset(self) -> None:
        c = self.config
        self._scale = [math.nan, math.nan]  # per hand: rest -> image units, smoothed
        self._f_rot = OneEuroFilter(1 / 30, c.rotation) if c.rotation else None
        self._f_shape = OneEuroFilter(1 / 30, c.shape) if c.shape else None
        self._had = [False, False]  # the hands seen last frame
        self._last_model = self._rest_model.copy()  # the hands' model points last fitted

    def _model(self, fingers: np.ndarray) -> np.ndarray:
        """The hand's 21 landmarks (2, 21, 3) in the wrist's frame [m] for finger local
        rotations (2, 5, 3, 3, 3) in HAND_FINGERS' order."""
        g = fingers[:, :, 0]
        p2 = self._base + (g @ self._bones[0])[..., 0]
        g = g @ fingers[:, :, 1]
        p3 = p2 + (g @ self._bones[1])[..., 0]
        tip = p3 + ((g @ fingers[:, :, 2]) @ self._bones[2])[..., 0]
        m = np.zeros((2, 21, 3))
        m[:, 1::4], m[:, 2::4], m[:, 3::4], m[:, 4::4] = self._base, p2, p3, tip
        return m

    def _palm(self, pts: np.ndarray, w: np.ndarray, anchors: np.ndarray | None = None,
              aw: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The best-fit similarity (Umeyama, weights w (2, 21, 1) summing to 1) of the hand's model points
        onto `pts`: rotations (2, 3, 3), scales model -> points (2,), the points' and the
        model's weighted centres (2, 1, 3). `anchors` (2, 4, 3): the body's wrist, index,
        pinky and thumb points [m] (ANCHORS of the model), weights aw (2, 4), join the
        rotation's fit (each set about its own centre, the hand's on last frame's scale)."""
        m = self._last_model
        mc, pc = np.add.reduce(w * m, 1, keepdims=True), np.add.reduce(w * pts, 1, keepdims=True)
        a = w * (m - mc)
        h = a.swapaxes(1, 2) @ (pts - pc)  # sum of w_i a_i b_i^T
        if anchors is not None:
            ma = m.take(_ANCHORS, 1)
            n = np.maximum(np.add.reduce(aw, 1), 1e-12)[:, None, None]
            wa = aw[..., None]
            qa = anchors - np.add.reduce(wa * anchors, 1, keepdims=True) / n
            ha = (wa * (ma - np.add.reduce(wa * ma, 1, keepdims=True) / n)).swapaxes(1, 2) @ qa
            hand = h / np.array(self._scale)[:, None, None]
            h = np.where((n > 1e-12), hand + ha, h)  # a hand without anchors: its own points alone
        u, s, vt = np.linalg.svd(h)
        d = np.sign(np.linalg.det(vt.swapaxes(1, 2) @ u.swapaxes(1, 2)))
        vt[:, 2] *= d[:, None]
        r = vt.swapaxes(1, 2) @ u.swapaxes(1, 2)
        # the scale that best takes the model, so turned, onto the points
        scale = np.add.reduce((a @ r.swapaxes(1, 2)) * (pts - pc), (1, 2)) / np.add.reduce(a * (m - mc), (1, 2))
        return r, scale, pc, mc

    def fit(self, pts: np.ndarray, have: np.ndarray, dt: float, anchors: np.ndarray | None = None,
            anchor_seen: np.ndarray | None = None):
        c = self.config
        if not have.any():
            self._had = [False, False]
            return self._rest_rot, self._rest_fingers, np.zeros_like(pts)
        seen = have.tolist()
        fresh = [h and not was for h, was in zip(seen, self._had, strict=True)]  # back in view: filters afresh
        if any(fresh):
            self._last_model[fresh] = self._rest_model[fresh]
        aw = None
        if anchors is not None and c.body_weight > 0:  # the body's hand points join the rotation's fit
            aw = c.body_weight * anchor_seen * (have & ~np.array(fresh))[:, None]  # not a hand just back
            if not np.count_nonzero(aw):
                aw = None
        r_raw, scale, centre, model_c = self._palm(pts, self._weights.take(np.array(fresh, dtype=np.intp), 0),
                                                   None if aw is None else anchors, aw)
        scales = []
        for k, x in enumerate(scale.tolist()):  # the image-to-metre scale, log-smoothed
            prev = self._scale[k]
            if not (math.isfinite(x) and x > 0):
                x = 1.0 if math.isnan(prev) else prev
            old = x if fresh[k] or math.isnan(prev) else prev
            if c.scale_s > 0:
                x = old * (x / old) ** (dt / (c.scale_s + dt))
            if seen[k]:
                self._scale[k] = x
            scales.append(x)
        self._had = seen
        rot = r_raw
        restart = any(fresh)
        if self._f_rot is not None:
            if restart:
                self._f_rot.restart(r_raw, fresh)
            m = self._f_rot(r_raw, dt)
            rot = frames(m[..., 0], m[..., 1])
        # into the wrist's frame as the output turns it: the fingers then fit the points where they are seen
        local = (pts - centre) @ rot / np.array(scales)[:, None, None] + model_c
        if self._f_shape is not None:
            if restart:
                self._f_shape.restart(local, fresh)
            local = self._f_shape(local, dt)
        fingers = self._fingers(local)
        model = self._model(fingers)  # the fitted hand: the wrist's placement, the next frame's palm fit
        self._last_model = model
        if not all(seen):  # a hand out of view: its fingers at rest
            fingers = np.where(have[:, None, None, None, None], fingers, _I3)
        return rot, fingers, model

    def _fingers(self, q: np.ndarray) -> np.ndarray:
        """Local rotations (2, 5, 3, 3, 3) of each finger's three joints from landmarks in
        the wrist's frame."""
        out = np.empty((2, 5, 3, 3, 3))
        # the four fingers: the plane through the MCP (spread), then the flexions in it
        t = q.reshape(-1, 3).take(self._lm_flat, 0) - self.mcp[:, :, None]  # (2, 4, 3, 3)
        xz = t[..., ::2]
        m = xz.swapaxes(-1, -2) @ xz + self._prior
        # the plane's in-palm direction is at `major` from x towards z; the spread is the
        # turn about y from the rest direction's (R_y(psi) d0 = e1), within a quarter turn
        major = 0.5 * np.arctan2(2.0 * m[..., 0, 1], m[..., 0, 0] - m[..., 1, 1])
        psi = np.minimum(np.maximum((self._d0_angle - major + 0.5 * np.pi) % np.pi - 0.5 * np.pi, -SPREAD_LIMIT),
                         SPREAD_LIMIT)
        # in-plane coordinates (2, 4, 3): along e1 = R_y(psi) d0, and palmar (-y)
        cs, sn = np.cos(psi), np.sin(psi)
        e1x = cs * self.d0[..., 0] + sn * self.d0[..., 2]
        e1z = cs * self.d0[..., 2] - sn * self.d0[..., 0]
        u = t[..., 0] * e1x[..., None] + t[..., 1] * self.d0[..., 1:2] + t[..., 2] * e1z[..., None]
        theta = self._chain(u, -t[..., 1])
        # R_y(psi) R_z(phi) at the MCP (psi = 0 at the PIP and DIP), phi the signed flexion
        phi = self.hinge_sign[..., None] * theta
        cp, sp = np.cos(phi), np.sin(phi)
        c0, s0 = cs[..., None] * self._mcp_row, sn[..., None] * self._mcp_row
        c0 += 1.0 - self._mcp_row  # cos 0 at the PIP and DIP
        f = out[:, :4]
        f[..., 0, 0], f[..., 0, 1], f[..., 0, 2] = c0 * cp, -c0 * sp, s0
        f[..., 1, 0], f[..., 1, 1], f[..., 1, 2] = sp, cp, 0.0
        f[..., 2, 0], f[..., 2, 1], f[..., 2, 2] = -s0 * cp, s0 * sp, c0
        # the thumb, bone by bone
        tl = HAND_FINGERS["thumb"]
        prev = smallest_rotations(self.thumb_dirs[0], q[:, tl[1]] - self.thumb_base)
        out[:, 4, 0] = prev
        pos = self.thumb_base + (prev @ self.thumb_bones[0][..., None])[..., 0]
        for k in (1, 2):
            cur = smallest_rotations((prev @ self.thumb_dirs[k][..., None])[..., 0], q[:, tl[k + 1]] - pos) @ prev
            out[:, 4, k] = prev.swapaxes(1, 2) @ cur
            if k == 1:
                pos = pos + (cur @ self.thumb_bones[k][..., None])[..., 0]
            prev = cur
        return out.take(self._order, 1)

    def _chain(self, u: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Joint flexions (2, 4, 3) of three-bone planar chains from the origin whose
        joint ends best meet (u, v) (2, 4, 3), within FLEX_LIMITS. In complex numbers:
        joint k is at sum over bones i <= k of L_i exp(i phi_i), phi_i = sum over j <= i of
        theta_j, so d p_k / d theta_j = i sum over bones j <= i <= k of L_i exp(i phi_i)."""
        lo, hi = FLEX_LIMITS[:, 0], FLEX_LIMITS[:, 1]
        target = u + 1j * v
        # start: each bone towards its landmark from the last one
        d = target @ _DIFF
        theta = np.minimum(np.maximum(np.arctan2(d.imag, d.real) @ _DIFF, lo), hi)
        for _ in range(self.config.iterations):
            z = self.length * np.exp(1j * (theta @ _CUMSUM))  # the bones
            jac = 1j * (z @ _SPANS).reshape(z.shape[:-1] + (3, 3))  # [k, j]
            jh = jac.swapaxes(-1, -2).conj()
            jtj = (jh @ jac).real + 1e-6 * _I3
            jtr = (jh @ (z @ _CUMSUM - target)[..., None]).real[..., 0]
            theta = np.minimum(np.maximum(theta - solve3(jtj, jtr), lo), hi)
        return theta
