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

from marrs.model.diffusion import Schedule, advance, initial_noise, steps_of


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
        """Tokens (N, d) for conditions z (N, c)."""
        return GroupedSampler([self], method, steps, temperature)(z[None], generator)[0]


def _stack_linear(layers: list[nn.Linear]) -> tuple[torch.Tensor, torch.Tensor]:
    """Weights (G, in, out) and biases (G, 1, out) of G same-shaped Linears."""
    return (torch.stack([m.weight.t() for m in layers]), torch.stack([m.bias for m in layers])[:, None])


class GroupedSampler:
    """G same-shaped heads sampled in lockstep with a fixed (method, steps, temperature);
    inference only (the weights are detached copies, taken at construction).

    At streaming sizes (one token per head) a token costs per-op overhead, not arithmetic,
    so everything that depends on the weights and the step alone is computed here, once:
    - the timestep embeddings through each head's time MLP, per step;
    - every adaLN modulation of every block and of the final layer as ONE linear map of
      SiLU(c), with the blocks' LN affine folded in: LN(h) w (1 + scale) + b (1 + scale)
      + shift = LN(h) * mul + add, mul and add linear in SiLU(c);
    - the final linear folded into the x0 estimate: x0 = x / sqrt(ab) - sqrt(1 - ab) / sqrt(ab)
      (u W + b) is one baddbmm and one add per step.
    Per call: three ops for all modulations of all steps, then per step one matmul in,
    six ops per block, and five for the final layer and the update (`diffusion.advance`)."""

    def __init__(self, heads: list[DiffusionHead], method: str, steps: int, temperature: float):
        h0 = heads[0]
        self.method, self.temperature = method, temperature
        self.plan = steps_of(h0.schedule, method, steps, temperature)
        self.depth, self.token_dim = len(h0.blocks), h0.token_dim
        self.ln_eps = h0.blocks[0].norm.eps if h0.blocks else 1e-6
        with torch.no_grad():
            p = next(h0.parameters())
            t = torch.tensor([s.t for s in self.plan], device=p.device)
            temb = timestep_embedding(t, h0.freq_dim).to(p.dtype)
            self.time = torch.stack([h.time_embed(temb) for h in heads])[:, :, None]  # (G, S, 1, w)
            self.cond = _stack_linear([h.cond_embed for h in heads])
            ws, bs = [], []  # per block: mul, add, gate; final: mul, add
            for i in range(self.depth):
                wa, ba = _stack_linear([h.blocks[i].ada[-1] for h in heads])  # (G, w, 3w), (G, 1, 3w)
                nw = torch.stack([h.blocks[i].norm.weight for h in heads])[:, None]  # (G, 1, w)
                nb = torch.stack([h.blocks[i].norm.bias for h in heads])[:, None]
                (w_sh, w_sc, w_g), (b_sh, b_sc, b_g) = wa.chunk(3, -1), ba.chunk(3, -1)
                ws += [w_sc * nw, w_sc * nb + w_sh, w_g]
                bs += [(1 + b_sc) * nw, (1 + b_sc) * nb + b_sh, b_g]
            wf, bf = _stack_linear([h.final.ada[-1] for h in heads])
            (w_sh, w_sc), (b_sh, b_sc) = wf.chunk(2, -1), bf.chunk(2, -1)
            ws += [w_sc, w_sh]
            bs += [1 + b_sc, b_sh]
            self.parts = len(ws)
            self.mod = (torch.cat(ws, -1).contiguous(), torch.cat(bs, -1).contiguous())
            self.w_in = _stack_linear([h.input_proj for h in heads])
            self.mlp = [(_stack_linear([h.blocks[i].mlp[0] for h in heads]),
                         _stack_linear([h.blocks[i].mlp[2] for h in heads])) for i in range(self.depth)]
            self.w_out, b_out = _stack_linear([h.final.linear for h in heads])
            self.x0_bias = [s.x0_eps * b_out for s in self.plan]  # (G, 1, d) per step

    def noise(self, generator: torch.Generator | None, n: int, device: torch.device,
              dtype: torch.dtype) -> list[torch.Tensor]:
        """The N(0, 1) draws of one call for n conditions per head, in the order the
        sampling loop would draw them: the initial noise, then each noisy step's."""
        shape = (len(self.time), n, self.token_dim)
        return [torch.randn(shape, generator=generator, device=device, dtype=dtype) for _ in range(self.n_draws)]

    @property
    def n_draws(self) -> int:
        """The tensors `noise()` gives: the initial noise and one per noisy step."""
        return 1 + sum(1 for s in self.plan if s.noise)

    def __call__(self, z: torch.Tensor, generator: torch.Generator | None,
                 noise: list[torch.Tensor] | None = None) -> torch.Tensor:
        """Tokens (G, N, d) for conditions z (G, N, c); the noise (`noise()`) is drawn
        from `generator` unless given."""
        g, n, _ = z.shape
        if noise is None:
            noise = self.noise(generator, n, z.device, z.dtype)
        steps, width = len(self.plan), self.time.shape[-1]
        c = F.silu(self.time + torch.baddbmm(self.cond[1], z, self.cond[0])[:, None])  # (G, S, N, w)
        mods = torch.baddbmm(self.mod[1], c.view(g, steps * n, width), self.mod[0])
        mods = mods.view(g, steps, n, self.parts, width).permute(1, 3, 0, 2, 4).contiguous()
        per_step = [m.unbind(0) for m in mods.unbind(0)]  # [step][part] -> (G, N, w)
        x = initial_noise(noise[0], self.method, self.temperature)
        step_noise = iter(noise[1:])
        w_in, mlp, ln = self.w_in, self.mlp, (width,)
        for s, m, x0_bias in zip(self.plan, per_step, self.x0_bias, strict=True):
            h = torch.baddbmm(w_in[1], x, w_in[0])
            for i, ((w1, b1), (w2, b2)) in enumerate(mlp):
                u = torch.addcmul(m[3 * i + 1], F.layer_norm(h, ln, eps=self.ln_eps), m[3 * i])
                u = torch.baddbmm(b2, F.silu(torch.baddbmm(b1, u, w1), inplace=True), w2)
                h = torch.addcmul(h, m[3 * i + 2], u)
            u = torch.addcmul(m[-1], F.layer_norm(h, ln, eps=1e-6), m[-2])
            x0 = torch.baddbmm(x, u, self.w_out, beta=s.x0_x, alpha=s.x0_eps).add_(x0_bias)
            x = advance(x, x0, s, generator, next(step_noise) if s.noise else None)
        return x


def sample_grouped(heads: list[DiffusionHead], zs: list[torch.Tensor], *, method: str, steps: int,
                   temperature: float, generator: torch.Generator | None) -> list[torch.Tensor]:
    """Sample G same-shaped heads in lockstep (`GroupedSampler`): tokens (N, d) per head
    for conditions zs[g] (N, c). Noise is drawn as one (G, N, d) tensor per step."""
    return list(GroupedSampler(heads, method, steps, temperature)(torch.stack(zs), generator).unbind(0))
