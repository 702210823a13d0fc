"""Stage 2: train the generator on the frozen UD-VAE's tokens (posterior means,
normalised per latent dimension with statistics measured on the training windows)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import torch

from marrs.data.stats import STATS_NAME, FeatureStats
from marrs.model import checkpoint
from marrs.model.config import UNITS
from marrs.model.data import StreamWindows, WindowDataset, session_count
from marrs.model.errors import CheckpointError
from marrs.model.model import MARRS
from marrs.model.vae import to_units
from marrs.train.config import TrainConfig
from marrs.train.dist import DistEnv, setup
from marrs.train.loop import load_stats, train_stage
from marrs.train.vae import build_model


def vae_checkpoint(cfg: TrainConfig) -> Path:
    """cfg.vae when given (a VAE run's checkpoint, or shipped weights such as
    marrs/weights/nano: their UD-VAE is taken), else OUT/vae/best, else OUT/vae/last."""
    if cfg.vae:
        p = Path(cfg.vae)
        if not (p / checkpoint.CONFIG).exists() and not p.with_name(p.name + ".old").exists():
            raise CheckpointError(f"{p}: no checkpoint here (--vae takes a checkpoint folder such as "
                                  f"runs/NAME/vae/best or marrs/weights/nano)")
        return p
    for kind in ("best", "last"):
        p = Path(cfg.out) / "vae" / kind
        if p.exists():
            return p
    raise CheckpointError(f"{cfg.out}/vae: no VAE checkpoint; run `reactor train vae --out {cfg.out}` first")


STATS_RTOL = 1e-3  # float16 keeps 11 significant bits (relative rounding <= 4.9e-4)


def check_stats(model: MARRS, data: str, sessions: tuple[str, ...] = ()) -> None:
    """Refuse a VAE trained on data whose feature statistics differ from the clips' (the
    statistics file beside `data`). Session files are normalised with the same (the VAE's)
    statistics; one whose folder holds a statistics file of its own must match them too
    (else it belongs to other data). They are compared to float16 precision: shipped
    weights store them so."""
    _same_stats(model.feature_stats(), load_stats(data), data)
    for s in sessions:
        if Path(s).with_name(STATS_NAME).exists():
            _same_stats(model.feature_stats(), load_stats(s), s)


def _same_stats(have: FeatureStats, want: FeatureStats, data: str) -> None:
    for u in UNITS:
        for k in ("mean", "std"):
            a, b = getattr(have, k)[u], getattr(want, k)[u]
            excess = np.abs(a - b) - STATS_RTOL * (1 + np.abs(b))
            worst = int(np.argmax(excess))
            if excess[worst] > 0:
                raise CheckpointError(
                    f"the VAE was trained on other data: {u} feature {k} [{worst}] is {a[worst]:.5g} "
                    f"in the checkpoint and {b[worst]:.5g} in {data}'s statistics")


def stats_windows(model: MARRS, data: str, window: int, n: int = 512, sessions: tuple[str, ...] = (),
                  share: float | None = None) -> list[dict[str, np.ndarray]]:
    """The windows latent_stats measures (seed 0, epoch 0, the same on every rank): the first
    clips' and, with sessions, windows spread evenly over the sessions, in the proportion
    the training epoch has them (so the generator's token scale is the mixture's)."""
    clips = WindowDataset(data, model.feature_stats(), window, seed=0)
    if not sessions:
        return [clips[(i, 0)] for i in range(min(n, len(clips)))]
    streams = StreamWindows(list(sessions), model.feature_stats(), window, seed=0,
                            count=session_count(share, len(clips)))
    n_s = min(len(streams), max(1, round(n * len(streams) / (len(streams) + len(clips)))))
    n_c = min(len(clips), n - n_s)
    return ([clips[(i, 0)] for i in range(n_c)]
            + [streams[(int(i), 0)] for i in np.linspace(0, len(streams) - 1, n_s).round().astype(int)])


@torch.no_grad()
def latent_stats(model: MARRS, items: list[dict[str, np.ndarray]]
                 ) -> tuple[dict[str, torch.Tensor], dict[str, torch.Tensor]]:
    """Per-dimension mean and std of the VAE posterior means over these windows
    (`stats_windows`), both persons."""
    p = next(model.parameters())
    acc = {u: [] for u in model.units}
    for s in range(0, len(items), 64):
        chunk = items[s:s + 64]
        feats = to_units({u: torch.as_tensor(np.stack([it[f"{q}_{u}"] for it in chunk
                                                       for q in ("actor", "reactor")]),
                                             device=p.device, dtype=p.dtype) for u in UNITS},
                         model.units)
        for u in model.units:
            mu, _ = model.vae.encode(u, feats[u])
            acc[u].append(mu.reshape(-1, mu.shape[-1]))
    mean = {u: torch.cat(acc[u]).mean(0) for u in model.units}
    std = {u: torch.cat(acc[u]).std(0).clamp_min(1e-3) for u in model.units}
    return mean, std


def vae_record(path: Path, meta: dict[str, Any]) -> dict[str, Any]:
    """What the generator's checkpoint keeps of the VAE it was trained on: its training
    summary, or the record a shipped model's checkpoint kept of its own VAE."""
    if meta.get("stage") != "vae" and isinstance(meta.get("vae"), dict):
        return {**meta["vae"], "taken_from": str(path)}
    t = meta.get("train") or {}
    return {"checkpoint": str(path), "step": meta.get("step"), "val_loss": meta.get("val_loss"),
            "recon_mm": meta.get("recon_mm"), "train_loss": meta.get("train_loss"),
            "wall_s": meta.get("wall_s"), "train": {k: t.get(k) for k in ("batch", "lr", "data")}}


def start_from(model: MARRS, path: Path, device: torch.device) -> dict[str, Any]:
    """Fine-tuning: the generator weights and the latent statistics (its token scale) of the
    generator checkpoint at `path`, whose UD-VAE must be the model's; returns its record."""
    if not (path / checkpoint.CONFIG).exists() and not path.with_name(path.name + ".old").exists():
        raise CheckpointError(f"{path}: no checkpoint here (--init takes a generator checkpoint such "
                              f"as runs/NAME/generator/best or marrs/weights/nano)")
    init, meta = checkpoint.load(path, device=device)
    if meta.get("stage") == "vae":
        raise CheckpointError(f"{path}: a VAE checkpoint; --init takes a trained generator")
    diff = checkpoint.config_diff(init.cfg.generator.__dict__, model.cfg.generator.__dict__)
    if diff:
        raise CheckpointError(f"{path}: generator config differs from this run's: " + "; ".join(diff))
    have, theirs = model.vae.state_dict(), init.vae.state_dict()
    if any(not torch.equal(have[k], theirs[k].to(have[k].dtype)) for k in have):
        raise CheckpointError(f"{path}: its generator was trained on another UD-VAE than --vae's; "
                              f"leave --vae out to take its own")
    model.generator.load_state_dict(init.generator.state_dict())
    model.set_latent_stats({u: getattr(init, f"latent_mean_{u}") for u in model.units},
                           {u: getattr(init, f"latent_std_{u}") for u in model.units})
    t = meta.get("train") or {}
    return {"checkpoint": str(path), "step": meta.get("step"), "wall_s": meta.get("wall_s"),
            "val_loss": meta.get("val_loss"), "train": {k: t.get(k) for k in ("steps", "lr", "data")}}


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
    vae_path = vae_checkpoint(cfg) if cfg.vae or not cfg.init else Path(cfg.init)
    trained, vae_meta = checkpoint.load(vae_path, device=env.device)
    model = build_model(cfg, vae_losses=trained.cfg.vae)
    vae_part = checkpoint.config_diff(trained.cfg.vae.__dict__, model.cfg.vae.__dict__)
    if vae_part:
        raise CheckpointError(f"{vae_path}: VAE config mismatch with size {cfg.size!r}: " + "; ".join(vae_part))
    model.vae.load_state_dict(trained.vae.state_dict())
    model.set_feature_stats(trained.feature_stats())
    check_stats(model, cfg.data, cfg.sessions)
    model.set_feature_stats(load_stats(cfg.data))  # the file's exact ones (shipped weights round them)
    model.to(env.device)
    model.vae.eval()
    meta = {"vae": vae_record(vae_path, vae_meta)}
    if cfg.init:
        meta["init"] = start_from(model, Path(cfg.init), env.device)
    else:
        model.set_latent_stats(*latent_stats(model, stats_windows(
            model, cfg.data, model.cfg.window, sessions=cfg.sessions, share=cfg.session_share)))
    return train_stage(cfg, env, model, "generator", model.generator, make_generator_loss(model),
                       resume, meta)
