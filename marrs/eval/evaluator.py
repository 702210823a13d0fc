"""The recognition evaluator: an ST-GCN over the two-person SMPL-X graph.

Input: both persons of a window, per joint the 6D rotation and per person one node with
the root translation relative to the actor's frame-0 root (zero-padded to 6 channels),
as ReGenNet feeds its evaluator. Output: class logits and the 256-d pooled feature that
FID, diversity and multimodality are computed on.

    poses (B, T, 56, 3) x 2 --pair_input--> (B, 6, T, 112) --data BN--> ST-GCN blocks
      --mean over time and nodes--> feature (B, 256) --linear--> logits (B, classes)

It is a compact ST-GCN (five blocks, 32..256 channels, time strided 60 -> 8 frames) so
that the 20 x 1000-sample protocol runs on two CPU cores; see docs/results.md.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
from torch import nn

from marrs.eval.errors import LayoutError
from marrs.eval.graph import N_NODES, joint_adjacency, part_adjacency, part_pooling
from marrs.skeleton import N_JOINTS, N_ROWS, TRANSL_ROW

FORMAT_VERSION = 1
IN_CHANNELS = 6


@dataclass(frozen=True)
class EvaluatorConfig:
    labels: tuple[int, ...]  # dataset labels (from clip keys) in class-index order
    class_names: tuple[str, ...] = ()
    window: int = 60  # frames per input window (ReGenNet: 60 NTU, 150 Chi3D)
    channels: tuple[int, ...] = (16, 32, 64, 128, 256)  # per block; the last is the feature
    strides: tuple[int, ...] = (2, 1, 2, 2, 1)  # temporal stride per block
    frame_pool: int = 2  # frames averaged before the first block (30 -> 15 fps)
    joint_blocks: int = 1  # blocks on the 112-joint graph; the rest run on the 16 parts
    kernel: int = 5  # temporal kernel [frames]
    dropout: float = 0.1
    data: str = ""  # what it was trained on
    format_version: int = FORMAT_VERSION

    def __post_init__(self) -> None:
        object.__setattr__(self, "labels", tuple(int(x) for x in self.labels))
        object.__setattr__(self, "class_names", tuple(self.class_names))
        object.__setattr__(self, "channels", tuple(self.channels))
        object.__setattr__(self, "strides", tuple(self.strides))
        if len(self.channels) != len(self.strides):
            raise ValueError(f"channels {self.channels} and strides {self.strides} differ in length")
        if len(set(self.labels)) != len(self.labels) or len(self.labels) < 2:
            raise ValueError(f"labels must be >= 2 distinct classes, got {self.labels}")
        if not 1 <= self.joint_blocks <= len(self.channels):
            raise ValueError(f"joint_blocks {self.joint_blocks} must be in 1..{len(self.channels)}")
        if self.kernel % 2 == 0:
            raise ValueError(f"temporal kernel must be odd, got {self.kernel}")

    @property
    def feature_dim(self) -> int:
        return self.channels[-1]

    @property
    def n_classes(self) -> int:
        return len(self.labels)

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @staticmethod
    def from_dict(d: dict[str, Any]) -> EvaluatorConfig:
        names = {f.name for f in dataclasses.fields(EvaluatorConfig)}
        unknown = sorted(set(d) - names)
        if unknown:
            raise ValueError(f"unknown evaluator config field(s) {unknown}; fields are {sorted(names)}")
        return EvaluatorConfig(**d)


def check_pair(actor: np.ndarray, reactor: np.ndarray, window: int | None) -> tuple[np.ndarray, np.ndarray]:
    """Both persons as (B, T, 56, 3); the error says what was wrong and what was expected."""
    out = []
    for name, x in (("actor", actor), ("reactor", reactor)):
        x = np.asarray(x)
        if x.ndim == 3:
            x = x[None]
        if x.ndim != 4 or x.shape[-2:] != (N_ROWS, 3):
            hint = (" (a stacked clip [T, 56, 6]? split it into actor [..., 0:3] and reactor [..., 3:6])"
                    if x.shape[-2:] == (N_ROWS, 6) else "")
            raise LayoutError(f"{name}: shape {tuple(np.shape(x))}; the evaluator expects (B, T, {N_ROWS}, 3) "
                              f"or (T, {N_ROWS}, 3): 55 SMPL-X axis-angle rows + root translation [m]{hint}")
        if window is not None and x.shape[1] != window:
            raise LayoutError(f"{name}: {x.shape[1]} frames; this evaluator was trained on windows of "
                              f"{window} frames (crop or pad with marrs.data.window.crop_or_pad)")
        if not np.isfinite(x).all():
            b, t = np.argwhere(~np.isfinite(x))[0][:2]
            raise LayoutError(f"{name}: non-finite value in sample {b}, frame {t}")
        out.append(x)
    if out[0].shape != out[1].shape:
        raise LayoutError(f"actor {out[0].shape} and reactor {out[1].shape} differ in shape")
    return out[0], out[1]


def axis_angle_to_6d(aa: torch.Tensor) -> torch.Tensor:
    """(..., 3) -> (..., 6), the matrix's first two rows, element-wise (no 3x3 products:
    this runs on 6.6M rotations per 1000 windows)."""
    x, y, z = aa.unbind(-1)
    t2 = x * x + y * y + z * z
    small = t2 < 1e-8
    t = torch.sqrt(torch.where(small, torch.ones_like(t2), t2))
    a = torch.where(small, 1.0 - t2 / 6.0, torch.sin(t) / t)  # sin(t)/t
    b = torch.where(small, 0.5 - t2 / 24.0, (1.0 - torch.cos(t)) / (t * t))  # (1-cos t)/t^2
    # R = I + a K + b (v v^T - t^2 I), K the cross-product matrix of v
    return torch.stack([1 + b * (x * x - t2), b * x * y - a * z, b * x * z + a * y,
                        b * x * y + a * z, 1 + b * (y * y - t2), b * y * z - a * x], -1)


def pair_input(actor: np.ndarray, reactor: np.ndarray, window: int | None = None) -> torch.Tensor:
    """Poses of both persons -> evaluator input (B, 6, T, 112) float32 (torch, on the CPU)."""
    actor, reactor = check_pair(actor, reactor, window)
    x = torch.as_tensor(np.stack([actor, reactor], 2), dtype=torch.float32)  # (B, T, 2, 56, 3)
    rot6 = axis_angle_to_6d(x[..., :N_JOINTS, :])  # (B, T, 2, 55, 6)
    tr = x[..., TRANSL_ROW, :] - x[:, :1, 0:1, TRANSL_ROW, :]  # relative to the actor's frame-0 root
    tr = torch.cat([tr, torch.zeros_like(tr)], -1)[..., None, :]  # (B, T, 2, 1, 6)
    v = torch.cat([rot6, tr], 3).flatten(2, 3)  # (B, T, 112, 6): actor nodes, then reactor's
    return v.permute(0, 3, 1, 2).contiguous()


class GraphConv(nn.Module):
    """Aggregate each partition's neighbours (a learnable importance per edge, as in
    ST-GCN), then mix channels 1x1. Aggregating first is the cheaper order when channels
    grow; one dense matmul over the node axis beats sparse gathers on CPU at these sizes."""

    def __init__(self, c_in: int, c_out: int, a: torch.Tensor):
        super().__init__()
        self.k, self.v = a.shape[0], a.shape[1]
        self.register_buffer("a", a.permute(1, 0, 2).reshape(self.v, self.k * self.v))  # (V, K*V)
        self.importance = nn.Parameter(torch.ones_like(self.a))
        self.mix = nn.Conv2d(self.k * c_in, c_out, 1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:  # (N, C, T, V)
        n, c, t, v = x.shape
        y = x @ (self.a * self.importance)  # (N, C, T, K*V)
        y = y.view(n, c, t, self.k, v).permute(0, 3, 1, 2, 4).reshape(n, self.k * c, t, v)
        return self.mix(y)


class Block(nn.Module):
    """ST-GCN unit: graph conv -> BN, ReLU -> temporal conv (strided) -> BN, + residual."""

    def __init__(self, c_in: int, c_out: int, stride: int, kernel: int, dropout: float, a: torch.Tensor):
        super().__init__()
        self.gcn = GraphConv(c_in, c_out, a)
        self.tcn = nn.Sequential(
            nn.BatchNorm2d(c_out), nn.ReLU(inplace=True),
            nn.Conv2d(c_out, c_out, (kernel, 1), (stride, 1), (kernel // 2, 0)),
            nn.BatchNorm2d(c_out), nn.Dropout(dropout))
        if c_in == c_out and stride == 1:
            self.res = nn.Identity()
        else:
            self.res = nn.Sequential(nn.Conv2d(c_in, c_out, 1, (stride, 1)), nn.BatchNorm2d(c_out))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return torch.relu(self.tcn(self.gcn(x)) + self.res(x))


class Evaluator(nn.Module):
    def __init__(self, cfg: EvaluatorConfig):
        super().__init__()
        self.cfg = cfg
        fine, coarse = torch.as_tensor(joint_adjacency()), torch.as_tensor(part_adjacency())
        self.register_buffer("pool", torch.as_tensor(part_pooling()))  # (112, 16)
        self.data_bn = nn.BatchNorm1d(IN_CHANNELS * N_NODES)
        blocks, c = [], IN_CHANNELS
        for i, (c_out, s) in enumerate(zip(cfg.channels, cfg.strides, strict=True)):
            a = fine if i < cfg.joint_blocks else coarse
            blocks.append(Block(c, c_out, s, cfg.kernel, cfg.dropout if i else 0.0, a))
            c = c_out
        self.blocks = nn.ModuleList(blocks)
        self.fc = nn.Linear(c, cfg.n_classes)

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Input (B, 6, T, 112) -> (logits (B, classes), pooled feature (B, 256))."""
        if x.ndim != 4 or x.shape[1] != IN_CHANNELS or x.shape[3] != N_NODES:
            raise LayoutError(f"evaluator input has shape {tuple(x.shape)}; expected (B, {IN_CHANNELS}, T, "
                              f"{N_NODES}) as made by marrs.eval.evaluator.pair_input")
        n, c, t, v = x.shape
        x = self.data_bn(x.permute(0, 3, 1, 2).reshape(n, v * c, t))
        x = x.reshape(n, v, c, t).permute(0, 2, 3, 1)
        if self.cfg.frame_pool > 1:
            x = nn.functional.avg_pool2d(x, (self.cfg.frame_pool, 1), ceil_mode=True)
        for i, b in enumerate(self.blocks):
            if i == self.cfg.joint_blocks:
                x = x @ self.pool  # (N, C, T, 112) -> (N, C, T, 16): joints -> parts
            x = b(x)
        feat = x.mean(dim=(2, 3))  # (B, 256)
        return self.fc(feat), feat

    @torch.no_grad()
    def embed(self, actor: np.ndarray, reactor: np.ndarray, batch: int = 250
              ) -> tuple[np.ndarray, np.ndarray]:
        """Pooled features (B, 256) float64 and predicted dataset labels (B,) of pose pairs."""
        actor, reactor = check_pair(actor, reactor, self.cfg.window)
        was = self.training
        self.eval()
        p = next(self.parameters())
        feats, preds = [], []
        labels = torch.as_tensor(self.cfg.labels)
        for s in range(0, len(actor), batch):
            x = pair_input(actor[s:s + batch], reactor[s:s + batch]).to(p.device)
            logits, f = self(x)
            feats.append(f.cpu().numpy().astype(np.float64))
            preds.append(labels[logits.argmax(-1).cpu()].numpy())
        self.train(was)
        return np.concatenate(feats), np.concatenate(preds)


def default_config(labels: list[int], class_names: list[str], window: int, data: str = "",
                   **kw: Any) -> EvaluatorConfig:
    return EvaluatorConfig(labels=tuple(labels), class_names=tuple(class_names), window=window,
                           data=data, **kw)

