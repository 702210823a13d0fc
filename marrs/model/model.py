"""MARRS as one module: the UD-VAE, the generator, and the two normalisations that sit
between poses and tokens (feature statistics of the data, latent statistics of the VAE),
kept as buffers so a checkpoint is self-contained.

    pose (T, 56, 3) --features/normalise--> (T, D) per unit --encoder--> mu (L, d)
      --(mu - latent_mean) / latent_std--> tokens the generator models
"""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

from marrs.data.features import UNIT_DIMS, from_features, to_features
from marrs.data.stats import FeatureStats
from marrs.model.config import UNITS, ModelConfig
from marrs.model.conv import StreamState
from marrs.model.errors import ConfigError
from marrs.model.generator import Generator
from marrs.model.vae import UDVAE, from_units, to_units
from marrs.model.vae_stream import StackedVAE
from marrs.model.weights_cache import cached

Feats = dict[str, torch.Tensor]  # unit -> (B, T, D) normalised features


class MARRS(nn.Module):
    def __init__(self, cfg: ModelConfig):
        super().__init__()
        for u in UNITS:
            if cfg.vae.unit_dim(u) != UNIT_DIMS[u]:
                raise ConfigError(f"config's {u} feature width {cfg.vae.unit_dim(u)} does not match "
                                  f"the data features' {UNIT_DIMS[u]}")
        self.cfg = cfg
        self.units = cfg.unit_names  # the model's units; the data's are always UNITS
        self.vae = UDVAE(cfg.vae, self.units)
        self.generator = Generator(cfg.generator, self.units)
        for u in UNITS:
            self.register_buffer(f"feat_mean_{u}", torch.zeros(UNIT_DIMS[u]))
            self.register_buffer(f"feat_std_{u}", torch.ones(UNIT_DIMS[u]))
        for u in self.units:
            self.register_buffer(f"latent_mean_{u}", torch.zeros(cfg.vae.latent))
            self.register_buffer(f"latent_std_{u}", torch.ones(cfg.vae.latent))

    @property
    def r(self) -> int:
        return self.cfg.frames_per_token

    # -- normalisations --------------------------------------------------------------------
    def set_feature_stats(self, stats: FeatureStats) -> None:
        for u in UNITS:
            getattr(self, f"feat_mean_{u}").copy_(torch.as_tensor(stats.mean[u]))
            getattr(self, f"feat_std_{u}").copy_(torch.as_tensor(stats.std[u]))

    def feature_stats(self) -> FeatureStats:
        return FeatureStats({u: getattr(self, f"feat_mean_{u}").cpu().numpy() for u in UNITS},
                            {u: getattr(self, f"feat_std_{u}").cpu().numpy() for u in UNITS})

    def set_latent_stats(self, mean: dict[str, torch.Tensor], std: dict[str, torch.Tensor]) -> None:
        for u in self.units:
            getattr(self, f"latent_mean_{u}").copy_(mean[u])
            getattr(self, f"latent_std_{u}").copy_(std[u])

    def normalise_features(self, unit: str, x: np.ndarray) -> np.ndarray:
        m, s = (getattr(self, f"feat_{k}_{unit}").cpu().numpy() for k in ("mean", "std"))
        return (x - m) / s

    def pose_features(self, pose: np.ndarray, anchor: np.ndarray) -> dict[str, np.ndarray]:
        """Poses (..., T, 56, 3) -> normalised unit features (..., T, D) float32."""
        f = to_features(pose, anchor)
        return {u: self.normalise_features(u, getattr(f, u)).astype(np.float32) for u in UNITS}

    def features_to_pose(self, feats: Feats, anchor: np.ndarray) -> np.ndarray:
        """Normalised features (B, T, D) -> poses (B, T, 56, 3) float32 (numpy)."""
        out = {}
        for u in UNITS:
            x = feats[u].detach().double()
            m = getattr(self, f"feat_mean_{u}").double()
            s = getattr(self, f"feat_std_{u}").double()
            out[u] = (x * s + m).cpu().numpy()
        return from_features(out["body"], out["hands"], anchor)

    # -- tokens ----------------------------------------------------------------------------
    def encode(self, feats: Feats, state: StreamState | None = None) -> dict[str, torch.Tensor]:
        """Normalised body and hands features (B, T, D) -> generator tokens (B, T/r, d)
        (posterior means) per model unit."""
        feats, out = to_units(feats, self.units), {}
        for u in self.units:
            mu, _ = self.vae.encode(u, feats[u], state)
            out[u] = (mu - getattr(self, f"latent_mean_{u}")) / getattr(self, f"latent_std_{u}")
        return out

    def decode(self, tokens: dict[str, torch.Tensor], state: StreamState | None = None) -> Feats:
        """Generator tokens (B, L, d) per model unit -> normalised body and hands features
        (B, L*r, D)."""
        return from_units({u: self.vae.decode(u, tokens[u] * getattr(self, f"latent_std_{u}")
                                              + getattr(self, f"latent_mean_{u}"), state)
                           for u in self.units}, self.cfg.vae)


def stacked_vae(model: MARRS) -> StackedVAE:
    """The model's causal VAE as one stacked module (`vae_stream`), built once per weights."""
    stats = [getattr(model, f"latent_{k}_{u}") for u in model.units for k in ("mean", "std")]
    return cached(model, "vae", [model.vae, *stats], lambda: StackedVAE(model))


def count_parameters(module: nn.Module) -> int:
    return sum(p.numel() for p in module.parameters())
