"""Training masks for the reactor's tokens (True = masked, predicted, in the loss).

Two kinds, mixed per sample:
- MAR's: a mask ratio from a truncated normal (mean 1, std `mask_std`, clipped to
  [mask_min, 1]) and a random order deciding which tokens are masked;
- a known prefix with every later token masked: under causal attention its first masked
  token is exactly what streaming inference sees (the past known, the next one masked).
"""

from __future__ import annotations

import math

import torch

from marrs.model.config import GeneratorConfig


def mask_ratios(n: int, cfg: GeneratorConfig, generator: torch.Generator | None,
                device: torch.device) -> torch.Tensor:
    """(n,) ratios in [mask_min, 1]: 1 - |N(0, std)| truncated, by inverse CDF."""
    s = cfg.mask_std * math.sqrt(2.0)
    top = math.erf((1.0 - cfg.mask_min) / s)
    u = torch.rand(n, generator=generator, device=device) * top
    return 1.0 - s * torch.erfinv(u)


def training_mask(b: int, length: int, cfg: GeneratorConfig, generator: torch.Generator | None,
                  device: torch.device) -> torch.Tensor:
    """(B, L) bool; every row masks at least one token."""
    ratio = mask_ratios(b, cfg, generator, device)
    n_mask = torch.ceil(ratio * length).clamp(1, length)
    rank = torch.rand(b, length, generator=generator, device=device).argsort(1).argsort(1)
    mar = rank < n_mask[:, None]
    k = torch.randint(0, length, (b,), generator=generator, device=device)
    prefix = torch.arange(length, device=device)[None] >= k[:, None]
    use_prefix = torch.rand(b, generator=generator, device=device) < cfg.prefix_prob
    return torch.where(use_prefix[:, None], prefix, mar)
