"""The streaming form of the UD-VAE (`marrs.model.vae`): every unit's encoder and decoder
in lockstep, chunk by chunk.

At streaming sizes (4 frames, one token) the VAE costs per-op overhead, not arithmetic,
so its weights are rearranged once per stream (`StackedVAE`) to need few ops:
- the units (body, hands) have the same layers but for the feature widths: their convs
  run as one batched matmul over a leading unit axis G, the narrower unit's features
  zero-padded to the wider's (153 -> 180 channels, zero weights: the same sums);
- tensors stay channels-last, (G, B, T, C), and each causal conv is its cached left
  context, the new steps, and one matmul over the gathered taps;
- the latent normalisation is folded into the encoder's output and the decoder's input
  layers (the decoder's caches start at the normalised zero, -mean / std, so a stream's
  first tokens see the same zero padding as the whole clip).
The streaming tests hold the result to the whole-clip computation (float tolerance: the
folded weights round differently).
"""

from __future__ import annotations

import torch
import torch.nn.functional as F

from marrs.model.conv import Conv1d, ResNet1D, StreamState
from marrs.model.vae import from_units, to_units


class _Conv:
    """G same-shaped causal Conv1d's on channels-last chunks (G, B, T, C); `cin`/`cout`
    zero-pad each unit's input/output channels to a common width; `pad` (G, C) is the
    value of the steps before a stream's first (zero unless an input normalisation was
    folded in)."""

    def __init__(self, convs: list[Conv1d], cin: int | None = None, cout: int | None = None,
                 in_scale: torch.Tensor | None = None, in_shift: torch.Tensor | None = None):
        c0 = convs[0]
        if not c0.causal:
            raise RuntimeError("a non-causal conv cannot be evaluated chunk by chunk")
        self.k, self.d, self.s, self.left = c0.kernel_size[0], c0.dilation[0], c0.stride[0], c0.left
        ws, bs = [], []
        for i, c in enumerate(convs):
            w, b = c.weight, c.bias  # (O, C, k), (O,)
            if in_scale is not None:  # conv(x * scale + shift) = conv'(x) + c'
                b = b + (w * in_shift[i][None, :, None]).sum((1, 2))
                w = w * in_scale[i][None, :, None]
            w = F.pad(w, (0, 0, 0, (cin or w.shape[1]) - w.shape[1], 0, (cout or w.shape[0]) - w.shape[0]))
            b = F.pad(b, (0, (cout or b.shape[0]) - b.shape[0]))
            ws.append(w.permute(1, 2, 0).reshape(-1, w.shape[0]))  # row c * k + j = tap j of channel c
            bs.append(b[None])
        self.w, self.b = torch.stack(ws).contiguous(), torch.stack(bs)
        cin_all = self.w.shape[1] // self.k
        self.pad = (torch.zeros(len(convs), cin_all, dtype=self.w.dtype, device=self.w.device)
                    if in_scale is None else F.pad(-in_shift / in_scale, (0, cin_all - in_shift.shape[1])))

    def __call__(self, x: torch.Tensor, state: StreamState) -> torch.Tensor:
        g, b, t, c = x.shape
        if t % self.s:
            raise RuntimeError(f"chunk of {t} steps is not a multiple of stride {self.s}")
        if self.left:
            cache = state.get(self)
            if cache is None:
                cache = self.pad[:, None, None].expand(g, b, self.left, c)
            x = torch.cat([cache, x], 2)
            state[self] = x[:, :, x.shape[2] - self.left:]
        if self.k > 1:
            x = x.unfold(2, (self.k - 1) * self.d + 1, self.s)[..., ::self.d]  # (G, B, T', C, k)
        n = x.shape[2]
        return torch.baddbmm(self.b, x.reshape(g, b * n, -1), self.w).view(g, b, n, -1)


class _ResNet:
    def __init__(self, stacks: list[ResNet1D]):
        self.blocks = [(_Conv([s.blocks[i].conv1 for s in stacks]), _Conv([s.blocks[i].conv2 for s in stacks]))
                       for i in range(len(stacks[0].blocks))]

    def __call__(self, x: torch.Tensor, state: StreamState) -> torch.Tensor:
        for conv1, conv2 in self.blocks:
            x = x + conv2(F.relu(conv1(F.relu(x), state)), state)
        return x


def _stack_linear(weights: list[torch.Tensor], biases: list[torch.Tensor]) -> tuple[torch.Tensor, torch.Tensor]:
    """(out, in) weights -> (G, in, out), biases -> (G, 1, out)."""
    return torch.stack([w.t() for w in weights]).contiguous(), torch.stack(biases)[:, None]


class StackedVAE:
    """Every unit's causal encoder and decoder as one, for streams; inference only (the
    weights are detached copies, taken at construction). `encode`/`decode` take and give
    the model's normalised tokens, like `MARRS.encode`/`MARRS.decode` with a StreamState."""

    def __init__(self, model):
        cfg, units = model.cfg.vae, model.units
        self.units, self.vcfg, self.r = units, cfg, cfg.frames_per_token
        self.dims = [cfg.unit_dim(u) for u in units]
        dim = self.width = max(self.dims)
        enc = [model.vae.units[u].encoder for u in units]
        dec = [model.vae.units[u].decoder for u in units]
        lat = cfg.latent
        with torch.no_grad():
            mean = torch.stack([getattr(model, f"latent_mean_{u}") for u in units])  # (G, d)
            std = torch.stack([getattr(model, f"latent_std_{u}") for u in units])
            self.e_in = _Conv([e.conv_in for e in enc], cin=dim)
            self.e_down = [_Conv([e.down[i] for e in enc]) for i in range(cfg.down_t)]
            self.e_res = [_ResNet([e.res[i] for e in enc]) for i in range(cfg.down_t)]
            self.e_out = _Conv([e.conv_out for e in enc])
            # mu = to_gauss(h)[:d] (+ linear(frames)); tokens = (mu - mean) / std
            mw = [e.to_gauss.weight[:lat] / s[:, None] for e, s in zip(enc, std, strict=True)]
            mb = [(e.to_gauss.bias[:lat] + (e.linear.bias if e.linear is not None else 0) - m) / s
                  for e, m, s in zip(enc, mean, std, strict=True)]
            self.e_mu = _stack_linear(mw, mb)
            self.e_lin = None
            if cfg.linear_path:  # (d, r * D_u) -> (d, r * D), padded per frame
                lw = [F.pad((e.linear.weight / s[:, None]).view(lat, self.r, -1), (0, dim - d)).view(lat, -1)
                      for e, s, d in zip(enc, std, self.dims, strict=True)]
                self.e_lin = torch.stack([w.t() for w in lw]).contiguous()
            # decoder input z * std + mean
            self.d_in = _Conv([d.conv_in for d in dec], in_scale=std, in_shift=mean)
            self.d_res = [_ResNet([d.res[i] for d in dec]) for i in range(cfg.down_t)]
            self.d_up = [_Conv([d.up[i] for d in dec]) for i in range(cfg.down_t)]
            self.d_mid = _Conv([d.conv_mid for d in dec])
            self.d_out = _Conv([d.conv_out for d in dec], cout=dim)
            self.d_lin = None
            if cfg.linear_path:  # frames r i .. r i + r-1 += B (z_i * std + mean)
                lw = [d.linear.weight.view(self.r, du, lat) * s for d, du, s in zip(dec, self.dims, std, strict=True)]
                lb = [d.linear.bias + d.linear.weight @ m for d, m in zip(dec, mean, strict=True)]
                lw = [F.pad(w, (0, 0, 0, dim - w.shape[1])).reshape(-1, lat) for w in lw]
                lb = [F.pad(b.view(self.r, -1), (0, dim - b.numel() // self.r)).reshape(-1) for b in lb]
                self.d_lin = _stack_linear(lw, lb)

    def encode(self, feats: dict[str, torch.Tensor], state: StreamState) -> dict[str, torch.Tensor]:
        """The data's normalised body and hands features (B, T, D), T a multiple of r ->
        tokens (B, T / r, d) per model unit."""
        xs = to_units(feats, self.units)
        x = torch.stack([F.pad(xs[u], (0, self.width - xs[u].shape[-1])) for u in self.units])  # (G, B, T, D)
        h = F.relu(self.e_in(x, state))
        for down, res in zip(self.e_down, self.e_res, strict=True):
            h = res(down(h, state), state)
        h = self.e_out(h, state)
        g, b, n, w = h.shape
        mu = torch.baddbmm(self.e_mu[1], h.reshape(g, b * n, w), self.e_mu[0])
        if self.e_lin is not None:
            mu = torch.baddbmm(mu, x.reshape(g, b * n, -1), self.e_lin)
        return dict(zip(self.units, mu.view(g, b, n, -1).unbind(0), strict=True))

    def decode(self, tokens: dict[str, torch.Tensor], state: StreamState) -> dict[str, torch.Tensor]:
        """Tokens (B, L, d) per model unit -> the data's normalised body and hands features
        (B, L * r, D)."""
        z = torch.stack([tokens[u] for u in self.units])  # (G, B, L, d)
        h = F.relu(self.d_in(z, state))
        for res, up in zip(self.d_res, self.d_up, strict=True):
            h = res(h, state)
            g, b, n, c = h.shape
            h = up(h[:, :, :, None].expand(g, b, n, 2, c).reshape(g, b, 2 * n, c), state)  # nearest x2
        h = self.d_out(F.relu(self.d_mid(h, state)), state)  # (G, B, T, D)
        g, b, t, dim = h.shape
        if self.d_lin is not None:
            n = z.shape[2]
            h = torch.baddbmm(h.view(g, b * n, self.r * dim), z.reshape(g, b * n, -1), self.d_lin[0])
            h = h.add_(self.d_lin[1]).view(g, b, t, dim)
        out = {u: x[..., :du] for u, x, du in zip(self.units, h.unbind(0), self.dims, strict=True)}
        return from_units(out, self.vcfg)
