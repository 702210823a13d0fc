"""Both stages in one run: the UD-VAE, then the generator on its tokens."""

from __future__ import annotations

from typing import Any

from marrs.train.config import TrainConfig
from marrs.train.dist import setup, teardown
from marrs.train.generator import train_generator
from marrs.train.vae import train_vae


def train_all(vae_cfg: TrainConfig, gen_cfg: TrainConfig, resume: bool = False) -> dict[str, Any]:
    env = setup(vae_cfg.device)
    try:
        out = {"vae": train_vae(vae_cfg, resume, env)}
        if env.world > 1:
            import torch.distributed as dist
            dist.barrier()  # rank 0 finishes writing the VAE checkpoint
        out["generator"] = train_generator(gen_cfg, resume, env)
        return out
    finally:
        teardown()
