"""Stage 1: train the UD-VAE on both persons' windows; report reconstruction error [mm]."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import torch

from marrs.data.labels import test_path
from marrs.kinematics import forward_kinematics
from marrs.model import checkpoint
from marrs.model.config import model_config
from marrs.model.data import WindowDataset, to_person_batch
from marrs.model.model import MARRS
from marrs.skeleton import BODY_JOINTS, HAND_JOINTS
from marrs.train.config import TrainConfig
from marrs.train.dist import DistEnv, setup
from marrs.train.loop import load_stats, train_stage


def build_model(cfg: TrainConfig) -> MARRS:
    mc = model_config(cfg.size)
    changes: dict[str, Any] = {k: getattr(cfg, k) for k in ("aum", "causal", "head", "fuse")
                               if getattr(cfg, k) is not None}
    top: dict[str, Any] = {}
    if cfg.units is not None:
        top["units"] = cfg.units
        if cfg.units == "whole":
            changes["aum"] = "none"  # one unit: nothing to modulate
    if changes or top:
        mc = mc.replace(generator=changes, **top)
    torch.manual_seed(cfg.seed)  # init only; training randomness uses explicit generators
    return MARRS(mc)


def vae_loss(vae, batch, gen):
    _, loss = vae(to_person_batch(batch), gen)
    return loss


def train_vae(cfg: TrainConfig, resume: bool = False, env: DistEnv | None = None) -> dict[str, Any]:
    env = env or setup(cfg.device)
    if cfg.threads:
        torch.set_num_threads(cfg.threads)
    model = build_model(cfg)
    model.set_feature_stats(load_stats(cfg.data))
    model.to(env.device)
    summary = train_stage(cfg, env, model, "vae", model.vae, vae_loss, resume)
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
