"""Stage 2: train the generator on the frozen UD-VAE's tokens (posterior means,
normalised per latent dimension with statistics measured on the training windows)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import torch

from marrs.model import checkpoint
from marrs.model.config import UNITS
from marrs.model.data import WindowDataset
from marrs.model.errors import CheckpointError
from marrs.model.model import MARRS
from marrs.model.vae import to_units
from marrs.train.config import TrainConfig
from marrs.train.dist import DistEnv, setup
from marrs.train.loop import load_stats, train_stage
from marrs.train.vae import build_model


def vae_checkpoint(cfg: TrainConfig) -> Path:
    for kind in ("best", "last"):
        p = Path(cfg.out) / "vae" / kind
        if p.exists():
            return p
    raise CheckpointError(f"{cfg.out}/vae: no VAE checkpoint; run `reactor train vae --out {cfg.out}` first")


def check_stats(model: MARRS, data: str) -> None:
    """Refuse a VAE trained on data whose feature statistics differ from these."""
    have, want = model.feature_stats(), load_stats(data)
    for u in UNITS:
        for k in ("mean", "std"):
            a, b = getattr(have, k)[u], getattr(want, k)[u]
            worst = int(np.argmax(np.abs(a - b)))
            if abs(a[worst] - b[worst]) > 1e-4 * (1 + abs(b[worst])):
                raise CheckpointError(
                    f"the VAE was trained on other data: {u} feature {k} [{worst}] is {a[worst]:.5g} "
                    f"in the checkpoint and {b[worst]:.5g} in {data}'s statistics")


@torch.no_grad()
def latent_stats(model: MARRS, data: str, window: int, n: int = 512
                 ) -> tuple[dict[str, torch.Tensor], dict[str, torch.Tensor]]:
    """Per-dimension mean and std of the VAE posterior means over the first n clips'
    windows (fixed crops), both persons; the same on every rank."""
    ds = WindowDataset(data, model.feature_stats(), window, seed=0)
    p = next(model.parameters())
    acc = {u: [] for u in model.units}
    idx = list(range(min(n, len(ds))))
    for s in range(0, len(idx), 64):
        items = [ds[(i, 0)] for i in idx[s:s + 64]]
        feats = to_units({u: torch.as_tensor(np.stack([it[f"{q}_{u}"] for it in items
                                                       for q in ("actor", "reactor")]),
                                             device=p.device, dtype=p.dtype) for u in UNITS},
                         model.units)
        for u in model.units:
            mu, _ = model.vae.encode(u, feats[u])
            acc[u].append(mu.reshape(-1, mu.shape[-1]))
    mean = {u: torch.cat(acc[u]).mean(0) for u in model.units}
    std = {u: torch.cat(acc[u]).std(0).clamp_min(1e-3) for u in model.units}
    return mean, std


def make_generator_loss(model: MARRS):
    def loss(gen_module, batch, g):
        with torch.no_grad():
            actor = model.encode({u: batch[f"actor_{u}"] for u in UNITS})
            reactor = model.encode({u: batch[f"reactor_{u}"] for u in UNITS})
        _, total = gen_module(actor, reactor, None, g)
        return total
    return loss


def train_generator(cfg: TrainConfig, resume: bool = False, env: DistEnv | None = None
                    ) -> dict[str, Any]:
    env = env or setup(cfg.device)
    if cfg.threads:
        torch.set_num_threads(cfg.threads)
    vae_path = vae_checkpoint(cfg)
    trained, vae_meta = checkpoint.load(vae_path, device=env.device)
    model = build_model(cfg, vae_losses=trained.cfg.vae)
    vae_part = checkpoint.config_diff(trained.cfg.vae.__dict__, model.cfg.vae.__dict__)
    if vae_part:
        raise CheckpointError(f"{vae_path}: VAE config mismatch with size {cfg.size!r}: " + "; ".join(vae_part))
    model.vae.load_state_dict(trained.vae.state_dict())
    model.set_feature_stats(trained.feature_stats())
    check_stats(model, cfg.data)
    model.to(env.device)
    model.vae.eval()
    model.set_latent_stats(*latent_stats(model, cfg.data, model.cfg.window))
    meta = {"vae": {"checkpoint": str(vae_path), "step": vae_meta.get("step"),
                    "val_loss": vae_meta.get("val_loss"), "recon_mm": vae_meta.get("recon_mm")}}
    return train_stage(cfg, env, model, "generator", model.generator, make_generator_loss(model),
                       resume, meta)
