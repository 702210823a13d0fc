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

from dataclasses import dataclass, field

import numpy as np

from marrs.filtering import OneEuroConfig, OneEuroFilter
from marrs.mocap.align import frames, smallest_rotations, unit
from marrs.mocap.landmarks import HAND_FINGERS, fingertip_offset
from marrs.skeleton import JOINT_INDEX, Skeleton

SIDES = ("left", "right")
FOUR = ("index", "middle", "ring", "pinky")
PALM = [0, 1, 5, 9, 13, 17]  # wrist, thumb CMC, the four MCPs: rigid in the wrist's frame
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


def _rz(angle: np.ndarray) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    m = np.zeros(angle.shape + (3, 3))
    m[..., 0, 0], m[..., 0, 1], m[..., 1, 0], m[..., 1, 1], m[..., 2, 2] = c, -s, s, c, 1.0
    return m


def _ry(angle: np.ndarray) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    m = np.zeros(angle.shape + (3, 3))
    m[..., 0, 0], m[..., 0, 2], m[..., 2, 0], m[..., 2, 2], m[..., 1, 1] = c, s, -s, c, 1.0
    return m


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
        self._order = [order.index(j) for j in range(5)]  # -> HAND_FINGERS' order

    def reset(self) -> None:
        c = self.config
        self._scale = np.full(2, np.nan)  # per hand: rest -> image units, smoothed
        self._f_rot = OneEuroFilter(1 / 30, c.rotation) if c.rotation else None
        self._f_shape = OneEuroFilter(1 / 30, c.shape) if c.shape else None
        self._had = np.zeros(2, dtype=bool)  # the hands seen last frame

    def _palm(self, pts: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Rotations (2, 3, 3), scales rest -> points (2,) and the points' palm centres."""
        b = pts[:, PALM]
        bc = b.mean(1, keepdims=True)
        h = np.swapaxes(self.palm_a, 1, 2) @ (b - bc)  # sum of a_i b_i^T
        u, s, vt = np.linalg.svd(h)
        d = np.sign(np.linalg.det(np.swapaxes(vt, 1, 2) @ np.swapaxes(u, 1, 2)))
        s[:, 2] *= d
        vt[:, 2] *= d[:, None]
        r = np.swapaxes(vt, 1, 2) @ np.swapaxes(u, 1, 2)
        return r, s.sum(-1) / self.palm_var, bc

    def fit(self, pts: np.ndarray, have: np.ndarray, dt: float):
        c = self.config
        if not have.any():
            self._had[:] = False
            return self._rest_rot, self._rest_fingers, np.zeros_like(pts)
        r_raw, scale, centre = self._palm(pts)
        bad = ~(np.isfinite(scale) & (scale > 0))
        scale[bad] = np.where(np.isnan(self._scale[bad]), 1.0, self._scale[bad])
        fresh = have & ~self._had  # a hand (back) in view starts its filters afresh
        old = np.where(fresh | np.isnan(self._scale), scale, self._scale)
        scale = old * (scale / old) ** (dt / (c.scale_s + dt)) if c.scale_s > 0 else scale  # log-smoothed
        self._scale = np.where(have, scale, self._scale)
        self._had = have.copy()
        local = (pts - centre) @ r_raw / scale[:, None, None] + self.palm_c
        rot = r_raw
        if self._f_rot is not None:
            self._f_rot.restart(r_raw, fresh)
            m = self._f_rot(r_raw, dt)
            rot = frames(m[..., 0], m[..., 1])
        if self._f_shape is not None:
            self._f_shape.restart(local, fresh)
            local = self._f_shape(local, dt)
        return rot, self._fingers(local), local

    def _fingers(self, q: np.ndarray) -> np.ndarray:
        """Local rotations (2, 5, 3, 3, 3) of each finger's three joints from landmarks in
        the wrist's frame."""
        out = np.empty((2, 5, 3, 3, 3))
        # the four fingers: the plane through the MCP (spread), then the flexions in it
        t = q.reshape(-1, 3)[self._lm_flat] - self.mcp[:, :, None]  # (2, 4, 3, 3)
        xz = t[..., ::2]
        m = np.swapaxes(xz, -1, -2) @ xz + self._prior
        major = 0.5 * np.arctan2(2 * m[..., 0, 1], m[..., 0, 0] - m[..., 1, 1])
        e1 = np.stack([np.cos(major), np.zeros_like(major), np.sin(major)], -1)
        e1 *= np.sign((e1 * self.d0).sum(-1, keepdims=True) + 1e-12)
        # the spread: the angle about y from the rest direction to e1 (R_y(psi) d0 = e1)
        psi = np.arctan2(self.d0[..., 2] * e1[..., 0] - self.d0[..., 0] * e1[..., 2], (self.d0 * e1).sum(-1))
        ry = _ry(np.clip(psi, -SPREAD_LIMIT, SPREAD_LIMIT))
        e1 = np.einsum("sfij,sfj->sfi", ry, self.d0)
        u, v = (t * e1[:, :, None]).sum(-1), (t * PALMAR).sum(-1)  # in-plane coordinates (2, 4, 3)
        theta = self._chain(u, v)
        flex = _rz(self.hinge_sign[..., None] * theta)  # rotation by theta about the hinge
        out[:, :4, 0] = ry @ flex[:, :, 0]
        out[:, :4, 1:] = flex[:, :, 1:]
        # the thumb, bone by bone
        tl = HAND_FINGERS["thumb"]
        prev = smallest_rotations(self.thumb_dirs[0], q[:, tl[1]] - self.thumb_base)
        out[:, 4, 0] = prev
        pos = self.thumb_base + np.einsum("sab,sb->sa", prev, self.thumb_bones[0])
        for k in (1, 2):
            cur = smallest_rotations(np.einsum("sab,sb->sa", prev, self.thumb_dirs[k]), q[:, tl[k + 1]] - pos) @ prev
            out[:, 4, k] = np.swapaxes(prev, 1, 2) @ cur
            if k == 1:
                pos = pos + np.einsum("sab,sb->sa", cur, self.thumb_bones[k])
            prev = cur
        return out[:, self._order]

    def _chain(self, u: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Joint flexions (2, 4, 3) of three-bone planar chains from the origin whose
        joint ends best meet (u, v) (2, 4, 3), within FLEX_LIMITS."""
        L = self.length
        lo, hi = FLEX_LIMITS[:, 0], FLEX_LIMITS[:, 1]
        # start: each bone towards its landmark from the last one
        du = np.diff(u, prepend=0.0, axis=-1)
        dv = np.diff(v, prepend=0.0, axis=-1)
        phi = np.arctan2(dv, du)
        theta = np.clip(np.diff(phi, prepend=0.0, axis=-1), lo, hi)
        tri = np.tril(np.ones((3, 3)))  # point k depends on joints j <= k
        for _ in range(self.config.iterations):
            phi = np.cumsum(theta, -1)
            cu, sv = L * np.cos(phi), L * np.sin(phi)
            pu, pv = np.cumsum(cu, -1), np.cumsum(sv, -1)
            ru, rv = pu - u, pv - v
            # d p_k / d theta_j = sum over bones i in j..k of L_i (-sin, cos)(phi_i)
            su = np.cumsum(-sv[..., ::-1], -1)[..., ::-1]  # sum over i >= j
            cv = np.cumsum(cu[..., ::-1], -1)[..., ::-1]
            # J[k, j] for k >= j: (tail sum from j) - (tail sum from k + 1)
            ju = (su[..., None, :] - np.concatenate([su[..., 1:], np.zeros(su.shape[:-1] + (1,))], -1)[..., :, None]) * tri
            jv = (cv[..., None, :] - np.concatenate([cv[..., 1:], np.zeros(cv.shape[:-1] + (1,))], -1)[..., :, None]) * tri
            jtj = np.swapaxes(ju, -1, -2) @ ju + np.swapaxes(jv, -1, -2) @ jv + 1e-6 * np.eye(3)
            jtr = np.einsum("...kj,...k->...j", ju, ru) + np.einsum("...kj,...k->...j", jv, rv)
            theta = np.clip(theta - np.linalg.solve(jtj, jtr[..., None])[..., 0], lo, hi)
        return theta
