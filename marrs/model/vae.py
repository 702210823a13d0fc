"""UD-VAE: one 1D-ResNet variational autoencoder per unit (body, hands), shared by actor
and reactor (T2M-GPT family, r = 2**down_t frames per token).

Encoder: Conv(k3) -> ReLU -> down_t x [Conv(k4, s2) + ResNet1D] -> Conv(k3) -> Linear to
(mu, logvar). Decoder: Conv(k3) -> ReLU -> down_t x [ResNet1D + nearest x2 + Conv(k3)]
-> Conv(k3) -> ReLU -> Conv(k3). With causal convs token i depends on frames <= r*i + r-1
and frames r*i..r*i+r-1 on tokens <= i, so both run chunk by chunk (`StreamState`).
Features in and out are normalised (FeatureStats); shapes are (B, T, D) and (B, L, d).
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

    def forward(self, x: torch.Tensor, state: StreamState | None = None
                ) -> tuple[torch.Tensor, torch.Tensor]:
        h = F.relu(self.conv_in(x.transpose(1, 2), state))  # (B, w, T)
        for down, res in zip(self.down, self.res, strict=True):
            h = res(down(h, state), state)
        h = self.conv_out(h, state).transpose(1, 2)  # (B, L, w)
        mu, logvar = self.to_gauss(h).chunk(2, -1)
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

    def forward(self, z: torch.Tensor, state: StreamState | None = None) -> torch.Tensor:
        h = F.relu(self.conv_in(z.transpose(1, 2), state))  # (B, w, L)
        for res, up in zip(self.res, self.up, strict=True):
            h = up(F.interpolate(res(h, state), scale_factor=2, mode="nearest"), state)
        h = self.conv_out(F.relu(self.conv_mid(h, state)), state)
        return h.transpose(1, 2)  # (B, T, D)


class UnitVAE(nn.Module):
    def __init__(self, dim: int, cfg: VAEConfig):
        super().__init__()
        self.encoder = Encoder(dim, cfg)
        self.decoder = Decoder(dim, cfg)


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
