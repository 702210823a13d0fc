"""Gaussian diffusion over one token: the cosine schedule (Nichol & Dhariwal), forward
noising, timestep respacing, and the DDPM (paper Eq. 12) and DDIM sampling loops.

Everything runs on the device and dtype of the tensors it is given; randomness comes
only from the `torch.Generator` passed in.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import torch

from marrs.model.config import SAMPLERS
from marrs.model.errors import ConfigError

# (x_t, t (N,), k = index of t among the respaced steps) -> predicted noise
EpsFn = Callable[[torch.Tensor, torch.Tensor, int], torch.Tensor]


X0_CLIP = 6.0  # predicted tokens are clipped to +-X0_CLIP (token std is ~1)
# Sampling starts at the last training timestep whose noise-to-signal ratio
# sigma = sqrt((1 - ab) / ab) is at most SIGMA_MAX (EDM's sigma_max, Karras et al. 2022).
# The cosine schedule's final steps reach sigma ~ 2e4: x_t there is noise alone, and the
# x0 estimate (x_t - sqrt(1 - ab) eps) / sqrt(ab) divides the head's error by ~1e-4.
# Measured on the shipped nano (DDIM 10, 80 test windows): the streamed reactor's root
# 0.89 m from the real one when sampling from t = 999, 0.53 m from sigma <= 80.
SIGMA_MAX = 80.0


def cosine_alphas_cumprod(steps: int, s: float = 0.008, max_beta: float = 0.999) -> np.ndarray:
    """alpha-bar_t for t = 0..steps-1 (float64), betas clipped at max_beta."""
    f = lambda t: math.cos((t / steps + s) / (1 + s) * math.pi / 2) ** 2  # noqa: E731
    betas = np.array([min(1 - f(t + 1) / f(t), max_beta) for t in range(steps)])
    return np.cumprod(1.0 - betas)


class Schedule:
    def __init__(self, steps: int):
        self.steps = steps
        self.alphas_cumprod = cosine_alphas_cumprod(steps)  # (steps,)

    def q_sample(self, x0: torch.Tensor, t: torch.Tensor, noise: torch.Tensor) -> torch.Tensor:
        """x_t = sqrt(ab_t) x0 + sqrt(1 - ab_t) eps; t (N,) int."""
        ab = torch.as_tensor(self.alphas_cumprod, device=x0.device, dtype=x0.dtype)[t][:, None]
        return ab.sqrt() * x0 + (1 - ab).sqrt() * noise

    def respaced(self, n: int) -> tuple[np.ndarray, np.ndarray]:
        """n evenly spaced original timesteps (ascending) from 0 to the last one with
        sigma <= SIGMA_MAX, and their alpha-bars."""
        if not 1 <= n <= self.steps:
            raise ConfigError(f"diffusion steps {n} must be in 1..{self.steps}")
        ab = self.alphas_cumprod
        t_max = int(np.nonzero(ab >= 1.0 / (1.0 + SIGMA_MAX ** 2))[0].max())
        ts = np.unique(np.round(np.linspace(0, t_max, n)).astype(np.int64))
        return ts, self.alphas_cumprod[ts]


def sample(eps_fn: EpsFn, schedule: Schedule, shape: tuple[int, ...], *, method: str,
           steps: int, temperature: float, generator: torch.Generator | None,
           device: torch.device, dtype: torch.dtype) -> torch.Tensor:
    """Draw x_0 of `shape` from noise in `steps` respaced steps (`schedule.respaced`)."""
    if method not in SAMPLERS:
        raise ConfigError(f"sampler {method!r} is not one of: {', '.join(SAMPLERS)}")
    ts, ab = schedule.respaced(steps)
    ab_prev = np.concatenate([[1.0], ab[:-1]])
    noise = lambda: torch.randn(shape, generator=generator, device=device, dtype=dtype)  # noqa: E731
    x = noise()
    if method == "ddim":
        x = x * temperature
    for k in range(len(ts) - 1, -1, -1):
        t = torch.full((shape[0],), int(ts[k]), device=device, dtype=torch.long)
        eps = eps_fn(x, t, k)
        a, ap = float(ab[k]), float(ab_prev[k])
        x0 = (x - math.sqrt(1 - a) * eps) / math.sqrt(a)
        # At the noisiest steps sqrt(alpha-bar) is ~1e-4, so the head's small epsilon error
        # becomes a huge x0: clip it to the tokens' range (they are normalised to unit std)
        # and take the epsilon that matches the clipped x0, as DDPM's clip_denoised does.
        x0 = x0.clamp(-X0_CLIP, X0_CLIP)
        eps = (x - math.sqrt(a) * x0) / math.sqrt(1 - a)
        if method == "ddim":
            x = math.sqrt(ap) * x0 + math.sqrt(1 - ap) * eps
            continue
        beta = 1 - a / ap
        mean = (beta * math.sqrt(ap) / (1 - a)) * x0 + ((1 - ap) * math.sqrt(1 - beta) / (1 - a)) * x
        if k > 0:
            var = beta * (1 - ap) / (1 - a)  # posterior variance (the "fixed small" choice)
            x = mean + math.sqrt(var) * temperature * noise()
        else:
            x = mean
    return x
