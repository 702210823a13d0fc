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

from marrs import rotations_torch as RT
from marrs.data.features import UNIT_DIMS
from marrs.data.stats import FeatureStats
from marrs.model.config import UNITS, ModelConfig
from marrs.model.conv import StreamState
from marrs.model.errors import ConfigError
from marrs.model.generator import Generator
from marrs.model.vae import UDVAE, from_units, to_units
from marrs.model.vae_stream import StackedVAE
from marrs.model.weights_cache import cached
from marrs.skeleton import BODY_JOINTS, HAND_JOINTS, TRANSL_ROW

# The features' rotations are the body's joints, then the hands': rows 0..54 in order.
if BODY_JOINTS + HAND_JOINTS != tuple(range(TRANSL_ROW)):
    raise ImportError("marrs.skeleton's units no longer list the rotation rows in order")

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

    def pose_features(self, pose: np.ndarray, anchor: np.ndarray) -> dict[str, np.ndarray]:
        """Poses (..., T, 56, 3) -> normalised unit features (..., T, D) float32."""
        f = self.pose_features_t(torch.as_tensor(pose), torch.as_tensor(anchor))
        return {u: x.float().cpu().numpy() for u, x in f.items()}

    def features_to_pose(self, feats: Feats, anchor: np.ndarray) -> np.ndarray:
        """Normalised features (B, T, D) -> poses (B, T, 56, 3) float32 (numpy)."""
        return self.features_to_pose_t(feats, torch.as_tensor(anchor)).cpu().numpy()

    def pose_features_t(self, pose: torch.Tensor, anchor: torch.Tensor) -> Feats:
        """`pose_features` on tensors: poses (..., T, 56, 3), anchors (..., 3) -> normalised
        unit features (..., T, D) in the model's dtype and device. The torch twin of
        `marrs.data.features.to_features` (float64, rounded to float32 as the data files
        are) and the normalisation: what streams and whole clips use, so that a captured
        token step (`marrs.model.capture`) holds it too."""
        ref = self.feat_mean_body
        p = pose.to(ref.device, torch.float64)
        rot6 = RT.axis_angle_to_6d(p[..., :TRANSL_ROW, :])  # (..., T, 55, 6)
        lead = p.shape[:-2]
        transl = p[..., TRANSL_ROW, :] - anchor.to(ref.device, torch.float64)[..., None, :]
        f = {"body": torch.cat([rot6[..., : len(BODY_JOINTS), :].reshape(lead + (-1,)), transl], -1),
             "hands": rot6[..., len(BODY_JOINTS):, :].reshape(lead + (-1,))}
        dtype = next(self.parameters()).dtype
        return {u: ((f[u].float().to(ref.dtype) - getattr(self, f"feat_mean_{u}")) / getattr(self, f"feat_std_{u}"))
                .float().to(dtype) for u in UNITS}

    def features_to_pose_t(self, feats: Feats, anchor: torch.Tensor) -> torch.Tensor:
        """`features_to_pose` on tensors: normalised features (..., T, D), anchors (..., 3)
        -> poses (..., T, 56, 3) float32 (the twin of `marrs.data.features.from_features`)."""
        x = {u: feats[u].double() * getattr(self, f"feat_std_{u}").double() + getattr(self, f"feat_mean_{u}").double()
             for u in UNITS}
        body, hands = x["body"], x["hands"]
        lead = body.shape[:-1]
        rot6 = torch.cat([body[..., :-3].reshape(lead + (-1, 6)), hands.reshape(lead + (-1, 6))], -2)
        root = body[..., -3:] + anchor.to(body.device, torch.float64)[..., None, :]
        return torch.cat([RT.sixd_to_axis_angle(rot6), root[..., None, :]], -2).float()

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
