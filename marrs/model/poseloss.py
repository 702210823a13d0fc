"""The UD-VAE's joint-position loss: reconstructed features -> joint positions through
forward kinematics on the reference skeleton, compared with the input's.

A per-channel loss on local 6D rotations treats a shoulder like a toe, although an error
there moves the whole arm; measured on nano (PCA start, 300 steps at lr 1e-3), the wrist
ends 24 mm off with this term and 37 mm without. Positions are
relative to the pelvis (the root translation has its own term): the body unit's 25 joints,
and the hands unit's 30 finger joints in their wrist's frame (the hands VAE never sees
the arm). Features arrive normalised; the statistics undo that.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F

from marrs.data.stats import FeatureStats
from marrs.rotations_torch import sixd_to_matrix
from marrs.skeleton import BODY_JOINTS, HAND_JOINTS, PARENTS, Skeleton

BETA = 0.01  # [m] SmoothL1: quadratic below 1 cm, L1 above


def _levels(joints: tuple[int, ...]) -> list[tuple[list[int], list[int]]]:
    """The unit's joints by depth below its root(s): per level the joints' slots in
    `joints` and their parents' positions within the previous level (-1: no parent in
    the unit, i.e. the pelvis or a finger's first joint on its wrist)."""
    slot = {j: k for k, j in enumerate(joints)}
    depth: dict[int, int] = {}
    for j in joints:  # parents come first in the tree's order
        depth[j] = depth[PARENTS[j]] + 1 if PARENTS[j] in slot else 0
    out: list[tuple[list[int], list[int]]] = []
    for d in range(max(depth.values()) + 1):
        level = [j for j in joints if depth[j] == d]
        prev = [j for j in joints if depth[j] == d - 1]
        out.append(([slot[j] for j in level], [prev.index(PARENTS[j]) if d else -1 for j in level]))
    return out


class PoseLoss:
    def __init__(self, stats: FeatureStats, device: torch.device | str = "cpu"):
        def t(x):
            return torch.as_tensor(x, dtype=torch.float32, device=device)

        self.mean = {u: t(m) for u, m in stats.mean.items()}
        self.std = {u: t(s) for u, s in stats.std.items()}
        offsets = Skeleton.default().offsets  # (55, 3)
        self.joints = {"body": BODY_JOINTS, "hands": HAND_JOINTS}
        self.levels = {u: _levels(j) for u, j in self.joints.items()}
        # Per level: the joints' rest offsets (root level: the pelvis at 0, first finger
        # joints at their offset from the wrist), and where each slot ends up.
        self.offsets = {u: [t(offsets[[self.joints[u][k] for k in slots]]) for slots, _ in lv]
                        for u, lv in self.levels.items()}
        if self.levels["body"][0][0] != [0]:
            raise AssertionError("the body unit's root must be the pelvis alone")
        self.offsets["body"][0] = self.offsets["body"][0] * 0.0
        self.order = {u: torch.as_tensor([k for slots, _ in lv for k in slots]).argsort().to(device)
                      for u, lv in self.levels.items()}

    def positions(self, unit: str, x: torch.Tensor) -> torch.Tensor:
        """Normalised features (B, T, D) -> joint positions (B, T, J, 3) [m] relative to
        the unit's root (pelvis for body, each wrist for hands), in the unit's joint
        order; forward kinematics one tree level at a time."""
        raw = x * self.std[unit] + self.mean[unit]
        n = len(self.joints[unit])
        local = sixd_to_matrix(raw[..., :n * 6].reshape(raw.shape[:-1] + (n, 6)))
        rots, poss = [], []
        for (slots, parents), off in zip(self.levels[unit], self.offsets[unit], strict=True):
            loc = local[..., slots, :, :]
            if parents[0] < 0:  # roots: the pelvis, or first finger joints in the wrist frame
                rot, pos = loc, off.expand(loc.shape[:-1])
            else:
                pr, pp = rots[-1][..., parents, :, :], poss[-1][..., parents, :]
                rot = pr @ loc
                pos = pp + (pr @ off[..., None])[..., 0]
            rots.append(rot)
            poss.append(pos)
        return torch.cat(poss, -2)[..., self.order[unit], :]

    def __call__(self, recon: dict[str, torch.Tensor], target: dict[str, torch.Tensor],
                 vel_weight: float) -> torch.Tensor:
        """SmoothL1 on joint positions plus `vel_weight` x on their frame differences, over
        the data's units (body, hands)."""
        total = recon["body"].new_zeros(())
        for u in ("body", "hands"):
            p = self.positions(u, recon[u])
            with torch.no_grad():
                q = self.positions(u, target[u])
            total = total + F.smooth_l1_loss(p, q, beta=BETA) / BETA
            if vel_weight:
                total = total + vel_weight * F.smooth_l1_loss(p[:, 1:] - p[:, :-1], q[:, 1:] - q[:, :-1],
                                                              beta=BETA) / BETA
        return total
