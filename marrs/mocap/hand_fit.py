"""A hand's 21 landmarks -> the wrist's world rotation and the finger joints' local
rotations on the project's skeleton (numpy, both hands at once).

- The palm is rigid: the wrist and the five finger bases (thumb CMC, the four MCPs) are
  fixed in the wrist's frame, so the wrist's rotation and the hand's image-to-metre scale
  are the best-fit similarity (Umeyama) of those six landmarks onto the skeleton's rest
  palm. The scale (which changes only with the hand's distance from the camera) is
  smoothed over time; the rotation is One-Euro filtered.
- The landmarks are then taken into the wrist's frame, where they move only as the
  fingers do, and filtered there (fingers move slower than the hand turns).
- The four fingers: the MCP joint swings (spread, about the palm's normal) and flexes,
  the PIP and DIP joints are hinges, so a finger lies in one plane through its MCP: the
  spread is that plane's best fit (its in-palm direction, pulled towards rest when the
  finger's points lie too near the MCP to say), the three flexions a least-squares fit of
  the chain (the skeleton's bone lengths) to the PIP, DIP and tip landmarks (Gauss-Newton,
  within anatomical limits).
- The thumb bone by bone: each joint the smallest swing from where its chain has reached
  to its next landmark.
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
_PALM = np.array(PALM)
PALMAR = np.array([0.0, -1.0, 0.0])  # the way fingers flex at rest (the palm faces -y)
# Anatomical ranges [rad]: spread (abduction) at the MCP, flexion at MCP, PIP, DIP
# (a little hyperextension allowed).
SPREAD_LIMIT = 0.45
FLEX_LIMITS = np.array([[-0.5, 1.65], [-0.1, 1.95], [-0.2, 1.6]])


@dataclass(frozen=True)
class HandFitConfig:
    scale_s: float = 0.2  # [s] time constant of the image-to-metre scale's smoothing
    spread_prior: float = 0.04  # [m] pull of the rest direction in the finger-plane fit
    iterations: int = 1  # Gauss-Newton steps of the finger chains (from the bone-by-bone start)
    rotation: OneEuroConfig | None = field(
        default_factory=lambda: OneEuroConfig(min_cutoff=2.0, beta=0.5, d_cutoff=1.0))
    shape: OneEuroConfig | None = field(
        default_factory=lambda: OneEuroConfig(min_cutoff=1.5, beta=0.5, d_cutoff=1.0))


# Planar three-bone chains as row vectors times these: differences along the chain, sums
# from its root, and the Jacobian's spans (bones j..k, flattened [i, (k, j)]).
_I3 = np.eye(3)
_DIFF = np.eye(3) - np.eye(3, k=1)  # x @ _DIFF: x_k - x_{k-1}
_CUMSUM = np.triu(np.ones((3, 3)))  # x @ _CUMSUM: the sum over i <= k
_SPANS = np.array([[[float(j <= i <= k) for j in range(3)] for k in range(3)] for i in range(3)]).reshape(3, 9)


class HandFit:
    """`fit(points, have, dt)`: points (2, 21, 3) each hand's landmarks about its wrist in
    world axes (any common unit: image units), have (2,) which hands were seen ->
    (wrist rotations (2, 3, 3), finger local rotations (2, 5, 3, 3, 3) in HAND_FINGERS'
    order, landmarks in the wrist's frame [m] (2, 21, 3))."""

    def __init__(self, skeleton: Skeleton, config: HandFitConfig | None = None):
        self.config = config or HandFitConfig()
        self.set_skeleton(skeleton)
        self.reset()

    def set_skeleton(self, sk: Skeleton) -> None:
        off = sk.offsets
        names = list(HAND_FINGERS)
        self.palm = np.stack([np.concatenate([np.zeros((1, 3)), off[[JOINT_INDEX[f"{s}_{f}1"] for f in
                                                                       ("thumb", "index", "middle", "ring", "pinky")]]])
                              for s in SIDES])  # (2, 6, 3) in PALM's order
        self.palm_c = self.palm.mean(1, keepdims=True)
        self.palm_a = self.palm - self.palm_c
        self.palm_var = (self.palm_a ** 2).sum((1, 2))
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

    def reset(self) -> None:
        c = self.config
        self._scale = [math.nan, math.nan]  # per hand: rest -> image units, smoothed
        self._f_rot = OneEuroFilter(1 / 30, c.rotation) if c.rotation else None
        self._f_shape = OneEuroFilter(1 / 30, c.shape) if c.shape else None
        self._had = [False, False]  # the hands seen last frame

    def _palm(self, pts: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Rotations (2, 3, 3), scales rest -> points (2,) and the points' palm centres."""
        b = pts.take(_PALM, 1)
        bc = np.add.reduce(b, 1, keepdims=True) / len(PALM)
        h = self.palm_a.swapaxes(1, 2) @ (b - bc)  # sum of a_i b_i^T
        u, s, vt = np.linalg.svd(h)
        d = np.sign(np.linalg.det(vt.swapaxes(1, 2) @ u.swapaxes(1, 2)))
        s[:, 2] *= d
        vt[:, 2] *= d[:, None]
        r = vt.swapaxes(1, 2) @ u.swapaxes(1, 2)
        return r, np.add.reduce(s, -1) / self.palm_var, bc

    def fit(self, pts: np.ndarray, have: np.ndarray, dt: float):
        c = self.config
        if not have.any():
            self._had = [False, False]
            return self._rest_rot, self._rest_fingers, np.zeros_like(pts)
        r_raw, scale, centre = self._palm(pts)
        seen = have.tolist()
        fresh = [h and not was for h, was in zip(seen, self._had, strict=True)]  # back in view: filters afresh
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
        local = (pts - centre) @ r_raw / np.array(scales)[:, None, None] + self.palm_c
        rot = r_raw
        restart = any(fresh)
        if self._f_rot is not None:
            if restart:
                self._f_rot.restart(r_raw, fresh)
            m = self._f_rot(r_raw, dt)
            rot = frames(m[..., 0], m[..., 1])
        if self._f_shape is not None:
            if restart:
                self._f_shape.restart(local, fresh)
            local = self._f_shape(local, dt)
        fingers = self._fingers(local)
        if not all(seen):  # a hand out of view: its fingers at rest
            fingers = np.where(have[:, None, None, None, None], fingers, _I3)
        return rot, fingers, local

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
