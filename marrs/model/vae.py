"""UD-VAE: one 1D-ResNet variational autoencoder per unit (body, hands), shared by actor
and reactor (T2M-GPT family, r = 2**down_t frames per token).

Encoder: Conv(k3) -> ReLU -> down_t x [Conv(k4, s2) + ResNet1D] -> Conv(k3) -> Linear to
(mu, logvar). Decoder: Conv(k3) -> ReLU -> down_t x [ResNet1D + nearest x2 + Conv(k3)]
-> Conv(k3) -> ReLU -> Conv(k3). With causal convs token i depends on frames <= r*i + r-1
and frames r*i..r*i+r-1 on tokens <= i, so both run chunk by chunk (`StreamState`).
Features in and out are normalised (FeatureStats); shapes are (B, T, D) and (B, L, d).
With `linear_path` each unit also has a token-wise linear encoder (the r frames of a token
-> mu) and decoder (a token -> its r frames) beside the convs, started at PCA.
"""

from __future__ import annotations

from typing import NamedTuple

import torch
import torch.nn.functional as F
from torch import nn

from marrs.model.config import UNITS, VAEConfig
from marrs.model.conv import Conv1d, ResNet1D, StreamState


class Encoder(nn.Module):
    def __init__(self, in_dim: int, cfg: VAEConfig):
        super().__init__()
        w, c = cfg.width, cfg.causal
        self.conv_in = Conv1d(in_dim, w, 3, causal=c)
        self.down = nn.ModuleList(Conv1d(w, w, 4, stride=2, causal=c) for _ in range(cfg.down_t))
        self.res = nn.ModuleList(ResNet1D(w, cfg.depth, cfg.dilation_growth, c)
                                 for _ in range(cfg.down_t))
        self.conv_out = Conv1d(w, w, 3, causal=c)
        self.to_gauss = nn.Linear(w, 2 * cfg.latent)
        self.r = cfg.frames_per_token
        # token-wise linear path: mu += A [frames ri .. ri+r-1] (causal at any setting)
        self.linear = nn.Linear(self.r * in_dim, cfg.latent) if cfg.linear_path else None

    def forward(self, x: torch.Tensor, state: StreamState | None = None
                ) -> tuple[torch.Tensor, torch.Tensor]:
        h = F.relu(self.conv_in(x.transpose(1, 2), state))  # (B, w, T)
        for down, res in zip(self.down, self.res, strict=True):
            h = res(down(h, state), state)
        h = self.conv_out(h, state).transpose(1, 2)  # (B, L, w)
        mu, logvar = self.to_gauss(h).chunk(2, -1)
        if self.linear is not None:
            b, t, d = x.shape
            mu = mu + self.linear(x.reshape(b, t // self.r, self.r * d))
        return mu, logvar.clamp(-30.0, 20.0)


class Decoder(nn.Module):
    def __init__(self, out_dim: int, cfg: VAEConfig):
        super().__init__()
        w, c = cfg.width, cfg.causal
        self.conv_in = Conv1d(cfg.latent, w, 3, causal=c)
        self.res = nn.ModuleList(ResNet1D(w, cfg.depth, cfg.dilation_growth, c)
                                 for _ in range(cfg.down_t))
        self.up = nn.ModuleList(Conv1d(w, w, 3, causal=c) for _ in range(cfg.down_t))
        self.conv_mid = Conv1d(w, w, 3, causal=c)
        self.conv_out = Conv1d(w, out_dim, 3, causal=c)
        self.r = cfg.frames_per_token
        # token-wise linear path: frames ri .. ri+r-1 += B z_i
        self.linear = nn.Linear(cfg.latent, self.r * out_dim) if cfg.linear_path else None

    def forward(self, z: torch.Tensor, state: StreamState | None = None) -> torch.Tensor:
        h = F.relu(self.conv_in(z.transpose(1, 2), state))  # (B, w, L)
        for res, up in zip(self.res, self.up, strict=True):
            h = up(F.interpolate(res(h, state), scale_factor=2, mode="nearest"), state)
        h = self.conv_out(F.relu(self.conv_mid(h, state)), state).transpose(1, 2)  # (B, T, D)
        if self.linear is not None:
            b, n, _ = z.shape
            h = h + self.linear(z).reshape(b, n * self.r, -1)
        return h


class UnitVAE(nn.Module):
    def __init__(self, dim: int, cfg: VAEConfig):
        super().__init__()
        self.encoder = Encoder(dim, cfg)
        self.decoder = Decoder(dim, cfg)

    @torch.no_grad()
    def init_linear_path(self, x: torch.Tensor) -> None:
        """Start the linear paths at the principal components of the tokens' frames in `x`
        (B, T, D), and the conv paths' outputs at zero: the VAE begins as PCA (measured on
        nano's body unit: wrist error 44 mm at step 0, where 300 steps of the plain VAE
        reach 198 mm) and training adds what is not linear."""
        enc, dec = self.encoder, self.decoder
        r, d = enc.r, x.shape[-1]
        tok = x.reshape(-1, r * d).double()
        mean = tok.mean(0)
        _, _, vt = torch.linalg.svd(tok - mean, full_matrices=False)
        k = enc.linear.out_features
        p = vt[:k]  # (k, r*d): orthonormal rows
        if p.shape[0] < k:  # fewer samples than latent dims: pad with zero rows
            p = torch.cat([p, p.new_zeros(k - p.shape[0], r * d)])
        enc.linear.weight.copy_(p)
        enc.linear.bias.copy_(-(p @ mean))
        dec.linear.weight.copy_(p.T)
        dec.linear.bias.copy_(mean)
        enc.to_gauss.weight[:k].zero_()  # mu's conv part starts at 0; logvar's does not
        enc.to_gauss.bias[:k].zero_()
        dec.conv_out.weight.zero_()
        dec.conv_out.bias.zero_()


class VAEOutput(NamedTuple):
    recon: dict[str, torch.Tensor]  # unit -> (B, T, D)
    mu: dict[str, torch.Tensor]  # unit -> (B, L, d)
    logvar: dict[str, torch.Tensor]


class UDVAE(nn.Module):
    """One VAE per unit (body and hands; or one whole-body unit for the "w.o. Unit
    Division" ablation). `forward(features, generator)` -> (VAEOutput, loss)."""

    def __init__(self, cfg: VAEConfig, units: tuple[str, ...] = UNITS):
        super().__init__()
        self.cfg = cfg
        self.units = nn.ModuleDict({u: UnitVAE(cfg.unit_dim(u), cfg) for u in units})

    def encode(self, unit: str, x: torch.Tensor, state: StreamState | None = None
               ) -> tuple[torch.Tensor, torch.Tensor]:
        return self.units[unit].encoder(x, state)

    def decode(self, unit: str, z: torch.Tensor, state: StreamState | None = None) -> torch.Tensor:
        return self.units[unit].decoder(z, state)

    def init_linear_paths(self, feats: dict[str, torch.Tensor]) -> None:
        """PCA start of every unit's linear paths from the data's unit features (B, T, D)."""
        if not self.cfg.linear_path:
            return
        for u, x in to_units(feats, tuple(self.units)).items():
            self.units[u].init_linear_path(x)

    def forward(self, feats: dict[str, torch.Tensor], generator: torch.Generator | None = None
                ) -> tuple[VAEOutput, torch.Tensor | None]:
        """Reconstruct a batch (actor and reactor stacked on the batch axis) of the data's
        unit features (body, hands); `recon` is in the same units, mu/logvar per VAE unit.

        With a generator the latent is sampled (training) and the loss returned; without
        one the posterior mean is decoded and the loss is None.
        """
        recon, mus, logvars = {}, {}, {}
        loss = None
        feats = to_units(feats, tuple(self.units))
        for u in self.units:
            x = feats[u]
            mu, logvar = self.encode(u, x)
            z = mu
            if generator is not None:
                eps = torch.randn(mu.shape, generator=generator, device=mu.device, dtype=mu.dtype)
                z = mu + eps * torch.exp(0.5 * logvar)
            recon[u] = self.decode(u, z)
            mus[u], logvars[u] = mu, logvar
            if generator is not None:
                part = unit_loss(recon[u], x, mu, logvar, self.cfg, transl=u in ("body", "whole"))
                loss = part if loss is None else loss + part
        return VAEOutput(from_units(recon, self.cfg), mus, logvars), loss


def to_units(feats: dict[str, torch.Tensor], units: tuple[str, ...]) -> dict[str, torch.Tensor]:
    """The data's body and hands features (..., D) -> the model's units."""
    if units == ("whole",):
        return {"whole": torch.cat([feats["body"], feats["hands"]], -1)}
    return {u: feats[u] for u in units}


def from_units(feats: dict[str, torch.Tensor], cfg: VAEConfig) -> dict[str, torch.Tensor]:
    """The inverse of `to_units`."""
    if "whole" in feats:
        body, hands = feats["whole"].split([cfg.body_dim, cfg.hands_dim], -1)
        return {"body": body, "hands": hands}
    return dict(feats)


def unit_loss(recon: torch.Tensor, x: torch.Tensor, mu: torch.Tensor, logvar: torch.Tensor,
              cfg: VAEConfig, transl: bool = False) -> torch.Tensor:
    """Paper Eq. 1 (SmoothL1, both persons are in the batch) + velocity + small KL; with
    `transl` the body features' last 3 channels (root translation) count `transl_weight`
    times more."""
    root = slice(cfg.body_dim - 3, cfg.body_dim)

    def term(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
        out = F.smooth_l1_loss(a, b)
        if transl and cfg.transl_weight:
            out = out + cfg.transl_weight * F.smooth_l1_loss(a[..., root], b[..., root])
        return out

    rec = term(recon, x)
    vel = term(recon[:, 1:] - recon[:, :-1], x[:, 1:] - x[:, :-1])
    kl = 0.5 * (mu.pow(2) + logvar.exp() - 1.0 - logvar).sum(-1).mean()
    return rec + cfg.vel_weight * vel + cfg.kl_weight * kl


def encoder_history_frames(cfg: VAEConfig) -> int:
    """How many frames before a token's first frame its (causal) value depends on."""
    dil = 2 * sum(cfg.dilation_growth ** k for k in range(cfg.depth))  # k3 convs in a ResNet1D
    e = -2  # conv_out, in tokens relative to token 0
    for _ in range(cfg.down_t):
        e = 2 * (e - dil) - 2  # ResNet1D, then the k4 stride-2 conv (left pad 2)
    return -(e - 2)  # conv_in


def decoder_history_tokens(cfg: VAEConfig) -> int:
    """How many tokens before token i the decoded frames r*i..r*i+r-1 depend on."""
    dil = 2 * sum(cfg.dilation_growth ** k for k in range(cfg.depth))
    e = -4  # conv_out and conv_mid, in frames relative to frame r*i
    for _ in range(cfg.down_t):
        e = (e - 2) // 2 - dil  # the k3 conv after upsampling, the upsampling, the ResNet1D
    return -(e - 2)  # conv_in
