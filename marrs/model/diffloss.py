"""The per-unit diffusion head (MAR's DiffLoss, paper Eq. 11): a small adaLN residual MLP
that predicts the noise in a token given the timestep and the transformer's output z.

    c = MLP(sinusoid(t)) + Linear(z)
    h = Linear(x_t);  depth x [h += gate * MLP(LN(h) * (1 + scale) + shift)];  eps = Final(h, c)
adaLN modulations and the final layer start at zero. Training repeats each token's z
`batch_mul` times with independent (t, noise) draws: only this cheap MLP runs k times.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import nn

from marrs.model.diffusion import Schedule, sample


def timestep_embedding(t: torch.Tensor, dim: int, max_period: float = 10000.0) -> torch.Tensor:
    half = dim // 2
    freqs = torch.exp(-math.log(max_period) * torch.arange(half, device=t.device) / half)
    args = t.float()[:, None] * freqs[None]
    return torch.cat([torch.cos(args), torch.sin(args)], -1)


def modulate(x: torch.Tensor, shift: torch.Tensor, scale: torch.Tensor) -> torch.Tensor:
    return x * (1 + scale) + shift


class ResBlock(nn.Module):
    def __init__(self, width: int):
        super().__init__()
        self.norm = nn.LayerNorm(width, eps=1e-6)
        self.mlp = nn.Sequential(nn.Linear(width, width), nn.SiLU(), nn.Linear(width, width))
        self.ada = nn.Sequential(nn.SiLU(), nn.Linear(width, 3 * width))

    def forward(self, h: torch.Tensor, c: torch.Tensor) -> torch.Tensor:
        return self.modulated(h, self.ada(c).chunk(3, -1))

    def modulated(self, h: torch.Tensor, mod: tuple[torch.Tensor, ...]) -> torch.Tensor:
        shift, scale, gate = mod
        return h + gate * self.mlp(modulate(self.norm(h), shift, scale))


class FinalLayer(nn.Module):
    def __init__(self, width: int, out: int):
        super().__init__()
        self.norm = nn.LayerNorm(width, elementwise_affine=False, eps=1e-6)
        self.ada = nn.Sequential(nn.SiLU(), nn.Linear(width, 2 * width))
        self.linear = nn.Linear(width, out)

    def forward(self, h: torch.Tensor, c: torch.Tensor) -> torch.Tensor:
        return self.modulated(h, self.ada(c).chunk(2, -1))

    def modulated(self, h: torch.Tensor, mod: tuple[torch.Tensor, ...]) -> torch.Tensor:
        shift, scale = mod
        return self.linear(modulate(self.norm(h), shift, scale))


class DiffusionHead(nn.Module):
    def __init__(self, token_dim: int, cond_dim: int, width: int, depth: int, steps: int,
                 freq_dim: int = 256):
        super().__init__()
        self.token_dim, self.freq_dim = token_dim, freq_dim
        self.time_embed = nn.Sequential(nn.Linear(freq_dim, width), nn.SiLU(), nn.Linear(width, width))
        self.cond_embed = nn.Linear(cond_dim, width)
        self.input_proj = nn.Linear(token_dim, width)
        self.blocks = nn.ModuleList(ResBlock(width) for _ in range(depth))
        self.final = FinalLayer(width, token_dim)
        self.schedule = Schedule(steps)
        self._init()

    def _init(self) -> None:
        for m in self.modules():
            if isinstance(m, nn.Linear):
                nn.init.xavier_uniform_(m.weight)
                nn.init.zeros_(m.bias)
        for m in self.time_embed:
            if isinstance(m, nn.Linear):
                nn.init.normal_(m.weight, std=0.02)
        for b in self.blocks:
            nn.init.zeros_(b.ada[-1].weight)
            nn.init.zeros_(b.ada[-1].bias)
        for m in (self.final.ada[-1], self.final.linear):
            nn.init.zeros_(m.weight)
            nn.init.zeros_(m.bias)

    def condition(self, t: torch.Tensor, z: torch.Tensor) -> torch.Tensor:
        return self.time_embed(timestep_embedding(t, self.freq_dim).to(z.dtype)) + self.cond_embed(z)

    def forward(self, x_t: torch.Tensor, t: torch.Tensor, z: torch.Tensor) -> torch.Tensor:
        """Predicted noise (N, d) for noisy tokens x_t (N, d) at timesteps t (N,)."""
        c = self.condition(t, z)
        h = self.input_proj(x_t)
        for b in self.blocks:
            h = b(h, c)
        return self.final(h, c)

    def loss(self, target: torch.Tensor, z: torch.Tensor, batch_mul: int,
             generator: torch.Generator | None) -> torch.Tensor:
        """Mean epsilon-MSE over tokens (N, d) given conditions z (N, c)."""
        target = target.repeat(batch_mul, 1)
        z = z.repeat(batch_mul, 1)
        n = target.shape[0]
        t = torch.randint(0, self.schedule.steps, (n,), generator=generator, device=z.device)
        noise = torch.randn(target.shape, generator=generator, device=z.device, dtype=z.dtype)
        x_t = self.schedule.q_sample(target, t, noise)
        return F.mse_loss(self(x_t, t, z), noise)

    def sample(self, z: torch.Tensor, *, method: str, steps: int, temperature: float,
               generator: torch.Generator | None) -> torch.Tensor:
        """Tokens (N, d) for conditions z (N, c).

        The condition of every step depends on (t, z) only, so the adaLN modulations of all
        steps are computed up front in a few batched matmuls; the loop runs the rest."""
        ts, _ = self.schedule.respaced(steps)
        t = torch.as_tensor(ts, device=z.device)
        c = self.time_embed(timestep_embedding(t, self.freq_dim).to(z.dtype))[:, None] \
            + self.cond_embed(z)[None]  # (S, N, w)
        mods = [b.ada(c).chunk(3, -1) for b in self.blocks]
        fmod = self.final.ada(c).chunk(2, -1)

        def eps(x: torch.Tensor, _t: torch.Tensor, k: int) -> torch.Tensor:
            h = self.input_proj(x)
            for b, m in zip(self.blocks, mods, strict=True):
                h = b.modulated(h, tuple(part[k] for part in m))
            return self.final.modulated(h, tuple(part[k] for part in fmod))

        return sample(eps, self.schedule, (z.shape[0], self.token_dim), method=method, steps=steps,
                      temperature=temperature, generator=generator, device=z.device, dtype=z.dtype)


def _stack_linear(layers: list[nn.Linear]) -> tuple[torch.Tensor, torch.Tensor]:
    """Weights (G, in, out) and biases (G, 1, out) of G same-shaped Linears."""
    return (torch.stack([m.weight.t() for m in layers]), torch.stack([m.bias for m in layers])[:, None])


def _stacked_weights(heads: list[DiffusionHead]) -> dict:
    """The heads' weights stacked per layer, cached on the first head until any weight
    changes (the key holds every parameter's storage address and in-place version)."""
    key = tuple((id(h), p.data_ptr(), p._version) for h in heads for p in h.parameters())
    hit = getattr(heads[0], "_grouped_weights", None)
    if hit is not None and hit["key"] == key:
        return hit
    n = len(heads[0].blocks)
    with torch.no_grad():
        w = {"key": key,
             "ada": [_stack_linear([h.blocks[i].ada[-1] for h in heads]) for i in range(n)],
             "final_ada": _stack_linear([h.final.ada[-1] for h in heads]),
             "in": _stack_linear([h.input_proj for h in heads]),
             "mlp": [(_stack_linear([h.blocks[i].mlp[0] for h in heads]),
                      _stack_linear([h.blocks[i].mlp[2] for h in heads])) for i in range(n)],
             "out": _stack_linear([h.final.linear for h in heads]),
             "norm_w": [torch.stack([h.blocks[i].norm.weight for h in heads])[:, None] for i in range(n)],
             "norm_b": [torch.stack([h.blocks[i].norm.bias for h in heads])[:, None] for i in range(n)]}
    heads[0]._grouped_weights = w
    return w


def sample_grouped(heads: list[DiffusionHead], zs: list[torch.Tensor], *, method: str, steps: int,
                   temperature: float, generator: torch.Generator | None) -> list[torch.Tensor]:
    """Sample G same-shaped heads in lockstep (one batched matmul per layer for all of
    them, half the kernel launches of one head after the other): tokens (N, d) per head
    for conditions zs[g] (N, c). Noise is drawn as one (G, N, d) tensor per step."""
    g0 = heads[0]
    w = _stacked_weights(heads)
    ts, _ = g0.schedule.respaced(steps)
    t = torch.as_tensor(ts, device=zs[0].device)
    temb = timestep_embedding(t, g0.freq_dim).to(zs[0].dtype)  # (S, f)
    c = torch.stack([h.time_embed(temb)[:, None] + h.cond_embed(z)[None] for h, z in zip(heads, zs, strict=True)])
    silu_c = F.silu(c)  # (G, S, N, w)

    def ada(wb: tuple[torch.Tensor, torch.Tensor], parts: int) -> tuple[torch.Tensor, ...]:
        g, s, n, k = silu_c.shape
        out = torch.baddbmm(wb[1], silu_c.reshape(g, s * n, k), wb[0]).reshape(g, s, n, -1)
        return out.chunk(parts, -1)

    # Everything that depends on (step, condition) alone, per step: the blocks' LN affine
    # folded into their adaLN modulation, LN(h) * w * (1 + scale) + (b * (1 + scale) + shift),
    # so each block is one addcmul, two matmuls and one gated addcmul per sampling step.
    blocks = []
    for (shift, scale, gate), nw, nb in zip((ada(wb, 3) for wb in w["ada"]), w["norm_w"], w["norm_b"],
                                            strict=True):
        one_scale = 1 + scale
        mul, add = nw[:, None] * one_scale, torch.addcmul(shift, nb[:, None], one_scale)
        blocks.append(list(zip(mul.unbind(1), add.unbind(1), gate.unbind(1), strict=True)))
    f_shift, f_scale = ada(w["final_ada"], 2)
    final = list(zip((1 + f_scale).unbind(1), f_shift.unbind(1), strict=True))
    w_in, mlp, w_out = w["in"], w["mlp"], w["out"]
    eps_ln = g0.blocks[0].norm.eps if g0.blocks else 1e-6

    def eps(x: torch.Tensor, _t: torch.Tensor, k: int) -> torch.Tensor:
        h = torch.baddbmm(w_in[1], x, w_in[0])  # (G, N, w)
        for per_step, ((w1, b1), (w2, b2)) in zip(blocks, mlp, strict=True):
            mul, add, gate = per_step[k]
            u = torch.addcmul(add, F.layer_norm(h, h.shape[-1:], eps=eps_ln), mul)
            u = torch.baddbmm(b2, F.silu(torch.baddbmm(b1, u, w1)), w2)
            h = torch.addcmul(h, gate, u)
        mul, add = final[k]
        u = torch.addcmul(add, F.layer_norm(h, h.shape[-1:], eps=1e-6), mul)
        return torch.baddbmm(w_out[1], u, w_out[0])

    x = sample(eps, g0.schedule, (len(heads), zs[0].shape[0], g0.token_dim), method=method,
               steps=steps, temperature=temperature, generator=generator, device=zs[0].device,
               dtype=zs[0].dtype)
    return list(x.unbind(0))
