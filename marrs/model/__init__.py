"""MARRS: the UD-VAE tokenizer, the masked autoregressive generator (ACF, AUM, per-unit
diffusion heads), offline and streaming sampling, checkpoints. Imports torch."""

from marrs.model.config import (
           SIZES,
           GeneratorConfig,
           ModelConfig,
           SamplingConfig,
           VAEConfig,
           model_config,
)
from marrs.model.model import MARRS, count_parameters

__all__ = ["MARRS", "SIZES", "GeneratorConfig", "ModelConfig", "SamplingConfig", "VAEConfig",
           "count_parameters", "model_config"]
