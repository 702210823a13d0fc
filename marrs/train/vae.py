"""Stage 1: train the UD-VAE on both persons' windows; report reconstruction error [mm]."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import torch

from marrs.data.labels import test_path
from marrs.kinematics import forward_kinematics
from marrs.model import checkpoint
from marrs.model.config import VAE_LOSS_FIELDS, VAEConfig, model_config
from marrs.model.data import WindowDataset, to_person_batch
from marrs.model.model import MARRS
from marrs.model.poseloss import PoseLoss
from marrs.skeleton import BODY_JOINTS, HAND_JOINTS
from marrs.train.config import TrainConfig
from marrs.train.dist import DistEnv, setup
from marrs.train.loop import load_stats, train_stage


def build_model(cfg: TrainConfig, vae_losses: VAEConfig | None = None) -> MARRS:
    """The size's model with the run's ablation overrides; `vae_losses` (a trained VAE's
    config) supplies the VAE's loss weights, which do not change the network."""
    mc = model_config(cfg.size)
    changes: dict[str, Any] = {k: getattr(cfg, k) for k in ("aum", "causal", "head", "fuse", "condition")
                               if getattr(cfg, k) is not None}
    top: dict[str, Any] = {}
    if cfg.units is not None:
        top["units"] = cfg.units
        if cfg.units == "whole":
            changes["aum"] = "none"  # one unit: nothing to modulate
    if vae_losses is not None:
        top["vae"] = {k: getattr(vae_losses, k) for k in VAE_LOSS_FIELDS}
    elif cfg.pos_weight is not None:
        top["vae"] = {"pos_weight": cfg.pos_weight}
    if changes or top:
        mc = mc.replace(generator=changes, **top)
    torch.manual_seed(cfg.seed)  # init only; training randomness uses explicit generators
    return MARRS(mc)


def vae_loss(model: MARRS, device: torch.device | str = "cpu"):
    """The stage's batch loss: the VAE's own (Eq. 1 + velocity + KL) plus the joint-position
    term, which needs the feature statistics to leave feature space."""
    w, vel = model.cfg.vae.pos_weight, model.cfg.vae.vel_weight
    pose = PoseLoss(model.feature_stats(), device) if w else None

    def loss(vae, batch, gen):
        feats = to_person_batch(batch)
        out, total = vae(feats, gen)
        if pose is not None:
            total = total + w * pose(out.recon, feats, vel)
        return total
    return loss


PCA_WINDOWS = 512  # training windows (both persons) the linear paths' PCA start is fitted on


def pca_start(model: MARRS, cfg: TrainConfig, device: torch.device | str = "cpu") -> None:
    """Fit the VAE's linear paths to the principal components of training tokens (the same
    windows on every rank: the run's seed picks them)."""
    if not model.cfg.vae.linear_path:
        return
    ds = WindowDataset(cfg.data, model.feature_stats(), model.cfg.window, seed=cfg.seed)
    pick = np.random.default_rng([cfg.seed, 1]).choice(len(ds), min(len(ds), PCA_WINDOWS), replace=False)
    items = [ds[int(i)] for i in pick]
    feats = to_person_batch({k: torch.as_tensor(np.stack([it[k] for it in items]))
                             for k in items[0] if k != "label"})
    model.vae.init_linear_paths({u: v.to(device) for u, v in feats.items()})


def train_vae(cfg: TrainConfig, resume: bool = False, env: DistEnv | None = None) -> dict[str, Any]:
    env = env or setup(cfg.device)
    if cfg.threads:
        torch.set_num_threads(cfg.threads)
    model = build_model(cfg)
    model.set_feature_stats(load_stats(cfg.data))
    model.to(env.device)
    if not (resume and (Path(cfg.out) / "vae" / "last").exists()):
        pca_start(model, cfg, env.device)
    summary = train_stage(cfg, env, model, "vae", model.vae, vae_loss(model, env.device), resume)
    if env.main:
        best = Path(cfg.out) / "vae" / "best"
        trained, meta = checkpoint.load(best, device=env.device)
        err = recon_error_mm(trained, test_path(cfg.data) if test_path(cfg.data).exists() else cfg.data)
        meta["recon_mm"] = err
        checkpoint.save(best, trained, meta)
        summary["recon_mm"] = err
    return summary


@torch.no_grad()
def recon_error_mm(model: MARRS, path: str | Path, max_windows: int = 256) -> dict[str, float]:
    """Mean joint position error [mm] of VAE reconstructions through forward kinematics,
    body joints (25) and finger joints (30) apart, both persons, test windows from frame 0."""
    ds = WindowDataset(path, model.feature_stats(), model.cfg.window, random_crop=False)
    p = next(model.parameters())
    errs = {"body": [], "fingers": []}
    for i in range(min(len(ds), max_windows)):
        item = ds[i]
        for person in ("actor", "reactor"):
            feats = {u: torch.as_tensor(item[f"{person}_{u}"][None], device=p.device, dtype=p.dtype)
                     for u in ("body", "hands")}
            out, _ = model.vae(feats)
            anchor = np.zeros((1, 3))
            true = model.features_to_pose(feats, anchor)[0]
            rec = model.features_to_pose(out.recon, anchor)[0]
            d = np.linalg.norm(forward_kinematics(true).positions - forward_kinematics(rec).positions, axis=-1)
            errs["body"].append(d[:, list(BODY_JOINTS)].mean())
            errs["fingers"].append(d[:, list(HAND_JOINTS)].mean())
    return {k: round(float(np.mean(v)) * 1000.0, 2) for k, v in errs.items()}
