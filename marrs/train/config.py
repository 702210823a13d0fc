"""The training config of one stage: a frozen dataclass, saved with every checkpoint."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

STAGES = ("vae", "generator")


@dataclass(frozen=True)
class TrainConfig:
    data: str  # the training HDF5 (ReGenNet layout); its test file is found by 'train' -> 'test'
    out: str  # the run folder; stage checkpoints go to OUT/<stage>/{last,best}
    size: str = "nano"
    steps: int = 2000
    batch: int = 64  # per process
    lr: float = 2e-4
    warmup: int = 1000  # linear warm-up [steps]
    beta1: float = 0.5
    beta2: float = 0.99
    weight_decay: float = 0.0
    grad_clip: float = 1.0
    ema: float = 0.999  # EMA decay per step
    log_every: int = 10
    val_every: int = 200
    val_batches: int = 4
    ckpt_every: int = 200
    seed: int = 0
    threads: int | None = None  # torch intra-op threads; None = torch's default
    workers: int = 0  # DataLoader worker processes
    device: str = "auto"  # auto = cuda when available
    aum: str | None = None  # generator ablations: override the size's AUM mode
    causal: bool | None = None  # override online (True) / offline (False)
    head: str | None = None  # generator ablation: "l2" instead of the diffusion head
    fuse: str | None = None  # generator ablation: "concat" instead of ACF
    condition: str | None = None  # generator: "past" = anticipation (actor tokens < t)
    units: str | None = None  # ablation: "whole" = no unit division (VAE and generator)
    pos_weight: float | None = None  # VAE: override the joint-position loss weight (0 = off)
    sessions: tuple[str, ...] = ()  # long recordings (sessions) trained on beside the clips
    session_share: float | None = None  # their share of an epoch's windows; None = natural count
    vae: str | None = None  # generator: the UD-VAE checkpoint (default: OUT/vae/best, else last)
    init: str | None = None  # generator: start from this checkpoint's generator (fine-tuning)

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    def replace(self, **kw) -> TrainConfig:
        return dataclasses.replace(self, **kw)
