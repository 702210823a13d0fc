"""Two non-learned references for the table.

- `MirrorActor`: the reactor is the actor's mirror image in a vertical plane halfway
  between the actor and where reactors stand on average in the training data (relative
  to the actor's frame-0 root and heading). Left and right swap, so a right-hand punch
  comes back as a left-hand punch. Online: frame t uses actor frame t (and frame 0).
- `NearestNeighbour`: the reactor of the training window whose actor is nearest to the
  query actor (whole-window descriptor: 6D rotations, hands included, and root path,
  every 5th frame, in the actor's frame-0 heading frame; PCA to 64 dims), moved into
  the query actor's frame. Offline (it sees the whole actor window). When conditioned
  on the training split it leaves the query's own clip out, else it would return the
  ground truth.
"""

from __future__ import annotations

import numpy as np
import torch

from marrs.eval.clipset import ClipSet, Windows
from marrs.eval.evaluator import axis_angle_to_6d
from marrs.rotations import axis_angle_to_matrix, matrix_to_axis_angle, rot_y
from marrs.skeleton import JOINT_NAMES, N_JOINTS, TRANSL_ROW

_SWAP = np.array([JOINT_NAMES.index(n.replace("left_", "@").replace("right_", "left_").replace("@", "right_"))
                  for n in JOINT_NAMES])  # left <-> right joint rows
_S = np.diag([-1.0, 1.0, 1.0])  # the body frame's left-right reflection (x = the subject's left)


def heading(pose0: np.ndarray) -> np.ndarray:
    """Yaw [rad] of the pelvis' forward (+z) axis about +y, from frame poses (B, 56, 3)."""
    f = axis_angle_to_matrix(pose0[:, 0]) @ np.array([0.0, 0.0, 1.0])
    return np.arctan2(f[:, 0], f[:, 2])


def rotate_about(pose: np.ndarray, yaw: np.ndarray, origin: np.ndarray, to: np.ndarray) -> np.ndarray:
    """Poses (B, T, 56, 3) turned by `yaw` (B,) about +y through `origin` (B, 3), then moved
    so that `origin` lands on `to` (B, 3)."""
    r = rot_y(yaw)  # (B, 3, 3)
    out = pose.astype(np.float64).copy()
    r0 = axis_angle_to_matrix(out[:, :, 0])  # (B, T, 3, 3)
    out[:, :, 0] = matrix_to_axis_angle(r[:, None] @ r0)
    rel = out[:, :, TRANSL_ROW] - origin[:, None]
    out[:, :, TRANSL_ROW] = np.einsum("bij,btj->bti", r, rel) + to[:, None]
    return out.astype(np.float32)


class MirrorActor:
    name = "Mirror actor"

    def __init__(self, train: ClipSet):
        first = train.frames[train.offsets[:-1]]  # (N, 56, 6) frame 0 of each clip
        a, r = first[..., 0:3], first[..., 3:6]
        yaw = heading(a)
        rel = np.einsum("bij,bj->bi", rot_y(-yaw), r[:, TRANSL_ROW] - a[:, TRANSL_ROW])
        self.offset = rel.mean(0) * np.array([1.0, 0.0, 1.0])  # (3,) horizontal, actor frame

    def describe(self) -> dict:
        return {"kind": "non-learned reference", "budget": "none (one mean offset from the train split)",
                "seed": "n/a (deterministic)", "setting": "online",
                "offset_m": [round(float(x), 3) for x in self.offset]}

    def react(self, w: Windows, split: str, seed: int) -> np.ndarray:
        a = w.actor.astype(np.float64)
        p0 = a[:, 0, TRANSL_ROW] * np.array([1.0, 0.0, 1.0])
        q = p0 + np.einsum("bij,j->bi", rot_y(heading(a[:, 0])), self.offset)
        n = (q - p0) / np.linalg.norm(q - p0, axis=-1, keepdims=True)  # (B, 3) plane normal
        mid = (p0 + q) / 2
        m = np.eye(3) - 2 * n[:, :, None] * n[:, None, :]  # (B, 3, 3) reflection
        out = np.empty_like(a)
        rows = np.r_[_SWAP, N_JOINTS]
        out[:] = a[:, :, rows]
        out[:, :, 1:N_JOINTS] *= np.array([1.0, -1.0, -1.0])  # local: S R S
        r0 = axis_angle_to_matrix(a[:, :, 0])
        out[:, :, 0] = matrix_to_axis_angle(m[:, None] @ r0 @ _S)  # global: M R S
        t = a[:, :, TRANSL_ROW]
        d = np.einsum("btj,bj->bt", t - mid[:, None], n)
        out[:, :, TRANSL_ROW] = t - 2 * d[..., None] * n[:, None]
        return out.astype(np.float32)


def _descriptor(actor: np.ndarray, step: int) -> np.ndarray:
    """Actor windows (B, T, 56, 3) -> (B, D): every `step`-th frame, in the frame-0
    heading frame of the actor, 6D rotations of all joints and the root path."""
    yaw = heading(actor[:, 0])
    p0 = actor[:, 0, TRANSL_ROW] * np.array([1.0, 0.0, 1.0])
    canon = rotate_about(actor[:, ::step], -yaw, p0, np.zeros_like(p0))
    rot6 = axis_angle_to_6d(torch.as_tensor(canon[:, :, :N_JOINTS], dtype=torch.float32)).numpy()
    return np.concatenate([rot6.reshape(len(actor), -1), canon[:, :, TRANSL_ROW].reshape(len(actor), -1)], 1)


class NearestNeighbour:
    name = "NN retrieval"

    def __init__(self, train: ClipSet, window: int, stride: int = 10, step: int = 5, dims: int = 64,
                 seed: int = 0, chunk: int = 2000):
        self.train, self.window, self.step = train, window, step
        idx, starts = [], []
        for i, t in enumerate(train.lengths):
            s = np.arange(0, max(t - window, 0) + 1, stride)
            idx.append(np.full(len(s), i))
            starts.append(s)
        self.idx, self.start = np.concatenate(idx), np.concatenate(starts)
        desc = np.concatenate([_descriptor(train.windows(self.idx[c:c + chunk], self.start[c:c + chunk],
                                                         window).actor, step)
                               for c in range(0, len(self.idx), chunk)])
        self.mean, self.std = desc.mean(0), desc.std(0) + 1e-3
        z = (desc - self.mean) / self.std
        rng = np.random.default_rng(seed)
        fit = torch.as_tensor(z[rng.choice(len(z), size=min(len(z), 3000), replace=False)], dtype=torch.float32)
        g = torch.Generator().manual_seed(seed)
        with torch.random.fork_rng():  # pca_lowrank draws from torch's global generator
            torch.manual_seed(int(torch.randint(0, 2**31, (1,), generator=g)))
            _, _, v = torch.pca_lowrank(fit, q=min(dims, *fit.shape), center=True, niter=2)
        self.basis = v.float()  # (D, dims); products in torch: numpy's BLAS threads thrash a shared CPU
        self.db = torch.as_tensor(z, dtype=torch.float32) @ self.basis  # (M, dims)
        self.db_sq = (self.db ** 2).sum(1)

    def describe(self) -> dict:
        return {"kind": "non-learned reference", "budget": f"none ({len(self.db)} train windows indexed)",
                "seed": "n/a (deterministic)", "setting": "offline (whole actor window)"}

    def query(self, actor: np.ndarray, exclude: np.ndarray | None = None) -> np.ndarray:
        """Index into the database of the nearest window per query actor (B, T, 56, 3)."""
        z = (_descriptor(actor, self.step) - self.mean) / self.std
        q = torch.as_tensor(z, dtype=torch.float32) @ self.basis
        d = (self.db_sq[None] - 2 * q @ self.db.T).numpy()  # (B, M), up to the constant |q|^2
        if exclude is not None:
            d[self.idx[None] == np.asarray(exclude)[:, None]] = np.inf
        return d.argmin(1)

    def react(self, w: Windows, split: str, seed: int) -> np.ndarray:
        hit = self.query(w.actor, exclude=w.index if split == "train" else None)
        src = self.train.windows(self.idx[hit], self.start[hit], self.window)
        yaw_q, yaw_s = heading(w.actor[:, 0]), heading(src.actor[:, 0])
        p_q = w.actor[:, 0, TRANSL_ROW] * np.array([1.0, 0.0, 1.0])
        p_s = src.actor[:, 0, TRANSL_ROW] * np.array([1.0, 0.0, 1.0])
        return rotate_about(src.reactor, yaw_q - yaw_s, p_s, p_q)
