"""Gaussian diffusion over one token: the cosine schedule (Nichol & Dhariwal), forward
noising, timestep respacing, and the DDPM (paper Eq. 12) and DDIM sampling loops.

Everything runs on the device and dtype of the tensors it is given; randomness comes
only from the `torch.Generator` passed in.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import NamedTuple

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


class Step(NamedTuple):
    """One respaced sampling step, as constants: x0 = clip(x0_x * x + x0_eps * eps) and
    then x <- keep_x * x + keep_x0 * x0 (+ noise * N(0, 1))."""

    k: int  # index among the respaced steps (sampling runs k = n-1 .. 0)
    t: int  # the original timestep
    x0_x: float  # 1 / sqrt(ab)
    x0_eps: float  # -sqrt(1 - ab) / sqrt(ab)
    keep_x: float
    keep_x0: float
    noise: float  # DDPM: posterior std * temperature (0 at the last step); DDIM: 0


def steps_of(schedule: Schedule, method: str, steps: int, temperature: float) -> list[Step]:
    """The constants of every sampling step, in sampling order (noisiest first).

    Both samplers predict x0 from eps, clip it to +-X0_CLIP and take the eps matching the
    clipped x0, as DDPM's clip_denoised does: at the noisiest steps sqrt(alpha-bar) is
    ~1e-4, so the head's small epsilon error becomes a huge x0. The update is then linear
    in (x, x0): DDIM (eta 0) x' = sqrt(ab') x0 + sqrt(1 - ab') eps, DDPM the posterior mean
    plus the posterior ("fixed small") std times temperature times noise."""
    if method not in SAMPLERS:
        raise ConfigError(f"sampler {method!r} is not one of: {', '.join(SAMPLERS)}")
    ts, ab = schedule.respaced(steps)
    ab_prev = np.concatenate([[1.0], ab[:-1]])
    out = []
    for k in range(len(ts) - 1, -1, -1):
        a, ap = float(ab[k]), float(ab_prev[k])
        if method == "ddim":  # x' = sqrt(ap) x0 + sqrt(1 - ap) (x - sqrt(a) x0) / sqrt(1 - a)
            keep_x = math.sqrt(1 - ap) / math.sqrt(1 - a)
            keep_x0, noise = math.sqrt(ap) - keep_x * math.sqrt(a), 0.0
        else:
            beta = 1 - a / ap
            keep_x0 = beta * math.sqrt(ap) / (1 - a)
            keep_x = (1 - ap) * math.sqrt(1 - beta) / (1 - a)
            noise = math.sqrt(beta * (1 - ap) / (1 - a)) * temperature if k > 0 else 0.0
        out.append(Step(k, int(ts[k]), 1 / math.sqrt(a), -math.sqrt(1 - a) / math.sqrt(a),
                        keep_x, keep_x0, noise))
    return out


def initial_noise(noise: torch.Tensor, method: str, temperature: float) -> torch.Tensor:
    """x at the noisiest step from an N(0, 1) draw: temperature scales it for DDIM (DDPM:
    the step noise)."""
    return noise * temperature if method == "ddim" else noise


def advance(x: torch.Tensor, x0: torch.Tensor, s: Step, generator: torch.Generator | None,
            noise: torch.Tensor | None = None) -> torch.Tensor:
    """x at the next step from x and the (unclipped) x0 estimate; clips x0 in place. The
    step's N(0, 1) noise (where it has any) is drawn from `generator` unless given."""
    x0.clamp_(-X0_CLIP, X0_CLIP)
    x = torch.add(x.mul(s.keep_x), x0, alpha=s.keep_x0)
    if s.noise:
        if noise is None:
            noise = torch.randn(x.shape, generator=generator, device=x.device, dtype=x.dtype)
        x.add_(noise, alpha=s.noise)
    return x


def sample(eps_fn: EpsFn, schedule: Schedule, shape: tuple[int, ...], *, method: str,
           steps: int, temperature: float, generator: torch.Generator | None,
           device: torch.device, dtype: torch.dtype) -> torch.Tensor:
    """Draw x_0 of `shape` from noise in `steps` respaced steps (`schedule.respaced`)."""
    plan = steps_of(schedule, method, steps, temperature)
    x = initial_noise(torch.randn(shape, generator=generator, device=device, dtype=dtype), method, temperature)
    for s in plan:
        eps = eps_fn(x, torch.full((shape[0],), s.t, device=device, dtype=torch.long), s.k)
        x = advance(x, torch.add(x.mul(s.x0_x), eps, alpha=s.x0_eps), s, generator)
    return x
