"""Shared helpers of the model tests: a micro config, random weights, random motion."""

from __future__ import annotations

import numpy as np
import torch

from marrs.model import MARRS, ModelConfig
from marrs.model.config import GeneratorConfig, SamplingConfig, VAEConfig
from marrs.skeleton import N_ROWS


def micro_config(**gen) -> ModelConfig:
    v = VAEConfig(width=16, depth=2, latent=8)
    g = GeneratorConfig(token_dim=8, width=16, layers=2, heads=2, head_width=32, head_depth=2,
                        diffusion_steps=100, context_tokens=6, **gen)
    return ModelConfig(name="micro", vae=v, generator=g,
                       sampling=SamplingConfig(method="ddpm", steps=5, iterations=3), window=24)


def random_model(cfg: ModelConfig | None = None, seed: int = 0, dtype=torch.float64) -> MARRS:
    """A model with every weight randomised (zero-initialised layers would hide bugs)."""
    torch.manual_seed(seed)
    m = MARRS(cfg or micro_config()).to(dtype)
    g = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for p in m.parameters():
            p.add_(0.05 * torch.randn(p.shape, generator=g, dtype=p.dtype))
    return m.eval()


def random_motion(t: int, seed: int = 0, walk: float = 0.0) -> np.ndarray:
    """Smooth random poses (T, 56, 3): small rotations and a root near 0.9 m height that
    walks `walk` metres per frame along x."""
    rng = np.random.default_rng(seed)
    k = rng.normal(size=(8, N_ROWS, 3)) * 0.3
    ts = np.linspace(0, 1, t)[:, None, None, None]
    freq = np.arange(1, 9)[None, :, None, None]
    pose = (np.sin(2 * np.pi * freq * ts + k[None]) * 0.3).sum(1) / 3
    pose[:, -1] = [0.0, 0.9, 0.0] + pose[:, -1] * 0.1
    pose[:, -1, 0] += walk * np.arange(t)
    return pose.astype(np.float32)


def write_tiny_dataset(folder, clips: int = 8, frames: int = 40, seed: int = 0):
    """xsub.train.h5 / xsub.test.h5 / feature_stats.npz of random smooth clips."""
    from pathlib import Path

    from marrs.data.regennet import write_clips
    from marrs.data.stats import STATS_NAME, compute_stats

    folder = Path(folder)
    for split, off in (("train", 0), ("test", 1000)):
        data = {}
        for i in range(clips):
            a = random_motion(frames + i, seed + off + 2 * i)
            r = random_motion(frames + i, seed + off + 2 * i + 1)
            r[:, -1, 2] += 1.2  # the reactor stands in front of the actor
            data[f"S001C001P{i + off:03d}R001A{50 + i % 4:03d}"] = np.concatenate([a, r], -1)
        write_clips(folder / f"xsub.{split}.h5", data)
    compute_stats(folder / "xsub.train.h5").save(folder / STATS_NAME)
    return folder / "xsub.train.h5"
