"""Model configs: frozen dataclasses every module is built from, saved beside the weights.

Sizes are three-line factories in `SIZES`; `model_config(name)` looks one up. `base` uses
the paper's hyperparameters (8 layers of width 384, diffusion MLPs 3 x 1024, latent 256,
VAE hidden 256); `tiny`/`small`/`base` match Table 9's parameter counts within 10%,
counted over the stage-2 generator (the network Table 9's training time belongs to; the
UD-VAE adds 10.1M at those sizes). `nano` is the CPU default.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field, fields
from typing import Any

from marrs.model.errors import ConfigError

# Bumped whenever a change to the code makes old weights meaningless.
FORMAT_VERSION = 1
AUM_MODES = ("both", "none", "body_to_hands", "hands_to_body")
SAMPLERS = ("ddpm", "ddim")
UNITS = ("body", "hands")  # the data's units (features, statistics)
# How the model divides the whole body (ModelConfig.units): the paper's two units, or
# one whole-body unit (the "w.o. Unit Division" ablation, paper Tab. 2).
UNIT_DIVISIONS = {"body_hands": UNITS, "whole": ("whole",)}
HEADS = ("diffusion", "l2")  # per-token loss: MAR's diffusion loss, or plain L2 regression (Tab. 5)
FUSES = ("acf", "concat")  # actor -> reactor: ACF, or ReGenNet's concatenate fuse (Tab. 3)
# Which actor tokens condition reactor token t: those <= t ("same", the paper's online
# setting), or those < t ("past": anticipation; the reactor's token t is known as soon as
# the actor's token t - 1 is, so the controller need not wait for the actor's current token).
CONDITIONS = ("same", "past")
# Fields added after format 1 was first written, with the value older configs meant.
ADDED_FIELDS = {"ModelConfig": {"units": "body_hands"},
                "GeneratorConfig": {"head": "diffusion", "fuse": "acf", "condition": "same"},
                "VAEConfig": {"pos_weight": 0.0, "linear_path": False},
                "SamplingConfig": {"blend": False}}


# VAEConfig fields that weigh its training loss and leave the network as it is.
VAE_LOSS_FIELDS = ("kl_weight", "vel_weight", "transl_weight", "pos_weight")


@dataclass(frozen=True)
class VAEConfig:
    """One UD-VAE unit's shape (the same for body and hands except the input width)."""

    body_dim: int = 153  # feature width of the body unit (25 joints x 6D + translation)
    hands_dim: int = 180  # feature width of the hands unit (30 finger joints x 6D)
    width: int = 256  # conv channels
    depth: int = 3  # ResNet1D blocks per stage (dilations growth**k, k = depth-1..0)
    dilation_growth: int = 3
    down_t: int = 2  # stride-2 stages; token = 2**down_t frames
    latent: int = 256  # token dimension d
    causal: bool = True  # left-only padding: tokens depend on past frames only
    # A token-wise linear encoder/decoder path beside the convs, started at PCA
    # (UnitVAE.init_linear_path): the convs then learn only what is not linear.
    linear_path: bool = True
    kl_weight: float = 1e-4  # on the KL summed over the latent, averaged over tokens
    vel_weight: float = 0.5  # SmoothL1 on frame-to-frame differences
    # Extra weight of the body unit's 3 root-translation channels: among 153 channels the
    # VAE otherwise ignores them (measured: nano reconstructed the reactor's root 0.45 m off).
    transl_weight: float = 10.0
    # Joint positions through forward kinematics (marrs.model.poseloss), SmoothL1 in cm
    # (nano, 300 steps: wrist error 24 mm with it, 37 mm without).
    pos_weight: float = 0.05

    @property
    def frames_per_token(self) -> int:
        return 2 ** self.down_t

    def unit_dim(self, unit: str) -> int:
        return {"body": self.body_dim, "hands": self.hands_dim,
                "whole": self.body_dim + self.hands_dim}[unit]


@dataclass(frozen=True)
class GeneratorConfig:
    """The masked autoregressive generator: ACF stacks per unit, AUM, diffusion heads."""

    token_dim: int = 256  # = VAEConfig.latent
    width: int = 384
    layers: int = 8
    heads: int = 8
    mlp_ratio: float = 2.0  # paper silent; 2 puts tiny/small/base on Table 9's counts
    head_width: int = 1024  # diffusion MLP width
    head_depth: int = 3  # residual adaLN blocks
    diffusion_steps: int = 1000  # training steps of the cosine schedule
    batch_mul: int = 4  # (t, noise) draws per token and step; only the head runs k times
    aum: str = "both"  # one of AUM_MODES
    head: str = "diffusion"  # one of HEADS
    fuse: str = "acf"  # one of FUSES
    causal: bool = True  # online: reactor token i sees actor <= i and reactor <= i
    condition: str = "same"  # one of CONDITIONS: actor tokens <= i ("same") or < i ("past")
    context_tokens: int = 15  # attention window [tokens]; 15 tokens = 60 frames
    prefix_prob: float = 0.5  # share of training masks that are "known prefix, rest masked"
    mask_min: float = 0.7  # MAR's truncated-normal mask ratio: clipped to [mask_min, 1]
    mask_std: float = 0.25


@dataclass(frozen=True)
class SamplingConfig:
    """Defaults for sampling; every field can be overridden at call time."""

    method: str = "ddpm"  # one of SAMPLERS
    steps: int = 25  # respaced diffusion steps
    temperature: float = 1.0  # scales DDPM step noise (DDIM: the initial noise)
    iterations: int = 8  # offline MAR iterations T
    blend: bool = True  # spread each token's jump at its first frame over the token (marrs.model.blend)


@dataclass(frozen=True)
class ModelConfig:
    name: str = "base"
    vae: VAEConfig = field(default_factory=VAEConfig)
    generator: GeneratorConfig = field(default_factory=GeneratorConfig)
    sampling: SamplingConfig = field(default_factory=SamplingConfig)
    window: int = 60  # training window [frames]
    fps: int = 30
    units: str = "body_hands"  # a key of UNIT_DIVISIONS
    format_version: int = FORMAT_VERSION

    def __post_init__(self) -> None:
        validate(self)

    @property
    def frames_per_token(self) -> int:
        return self.vae.frames_per_token

    @property
    def unit_names(self) -> tuple[str, ...]:
        """The model's units (VAEs, token streams, heads)."""
        return UNIT_DIVISIONS[self.units]

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @staticmethod
    def from_dict(d: dict[str, Any], where: str = "config") -> ModelConfig:
        return _from_dict(ModelConfig, d, where)

    def replace(self, **changes: Any) -> ModelConfig:
        """A copy with top-level fields or `vae`/`generator`/`sampling` sub-fields changed,
        the latter given as dicts: replace(generator={"aum": "none"})."""
        for key in ("vae", "generator", "sampling"):
            if isinstance(changes.get(key), dict):
                sub = getattr(self, key)
                _check_keys(type(sub), changes[key], f"{key}")
                changes[key] = dataclasses.replace(sub, **changes[key])
        _check_keys(ModelConfig, changes, "config")
        return dataclasses.replace(self, **changes)


def _check_keys(cls: type, d: dict[str, Any], where: str) -> None:
    names = {f.name for f in fields(cls)}
    unknown = sorted(set(d) - names)
    if unknown:
        raise ConfigError(f"{where}: unknown field(s) {unknown}; fields are: {', '.join(sorted(names))}")


def _from_dict(cls: type, d: dict[str, Any], where: str) -> Any:
    if not isinstance(d, dict):
        raise ConfigError(f"{where}: expected a mapping, got {type(d).__name__}")
    _check_keys(cls, d, where)
    nested = {"vae": VAEConfig, "generator": GeneratorConfig, "sampling": SamplingConfig}
    kwargs = {}
    added = ADDED_FIELDS.get(cls.__name__, {})
    for f in fields(cls):
        if f.name not in d and f.name in added:
            d = {**d, f.name: added[f.name]}
        if f.name not in d:
            raise ConfigError(f"{where}: field {f.name!r} is missing (written by other code?)")
        v = d[f.name]
        kwargs[f.name] = _from_dict(nested[f.name], v, f"{where}.{f.name}") if f.name in nested else v
    return cls(**kwargs)


def sampling_overrides(items: list[str]) -> dict[str, Any]:
    """["steps=3", "temperature=0.8", ...] -> sampling options, each parsed as the type of
    SamplingConfig's default for it (a bool from true/false/1/0)."""
    defaults = {f.name: getattr(SamplingConfig(), f.name) for f in fields(SamplingConfig)}
    out: dict[str, Any] = {}
    for item in items:
        key, eq, text = item.partition("=")
        if not eq or key not in defaults:
            raise ConfigError(f"{item!r} is not KEY=VALUE with KEY one of: {', '.join(defaults)}")
        kind = type(defaults[key])
        try:
            if kind is bool and text.lower() not in ("true", "false", "1", "0"):
                raise ValueError(text)
            out[key] = text.lower() in ("true", "1") if kind is bool else kind(text)
        except ValueError:
            raise ConfigError(f"{key}={text!r} is not a {kind.__name__}") from None
    return out


def validate(cfg: ModelConfig) -> None:
    v, g, s = cfg.vae, cfg.generator, cfg.sampling
    if g.aum not in AUM_MODES:
        raise ConfigError(f"generator.aum {g.aum!r} is not one of: {', '.join(AUM_MODES)}")
    for name, value, allowed in (("generator.head", g.head, HEADS), ("generator.fuse", g.fuse, FUSES),
                                 ("generator.condition", g.condition, CONDITIONS),
                                 ("units", cfg.units, tuple(UNIT_DIVISIONS))):
        if value not in allowed:
            raise ConfigError(f"{name} {value!r} is not one of: {', '.join(allowed)}")
    if len(cfg.unit_names) == 1 and g.aum != "none":
        raise ConfigError(f"units {cfg.units!r} has one unit: AUM modulates one unit by another, "
                          f"so generator.aum must be 'none', not {g.aum!r}")
    if g.condition == "past" and not g.causal:
        raise ConfigError("generator.condition 'past' (anticipation) is an online setting: it "
                          "needs generator.causal = true, not the offline model")
    if s.method not in SAMPLERS:
        raise ConfigError(f"sampling.method {s.method!r} is not one of: {', '.join(SAMPLERS)}")
    if g.token_dim != v.latent:
        raise ConfigError(f"generator.token_dim {g.token_dim} must equal vae.latent {v.latent}")
    if g.width % g.heads:
        raise ConfigError(f"generator.width {g.width} is not divisible by heads {g.heads}")
    if cfg.window % v.frames_per_token:
        raise ConfigError(f"window {cfg.window} frames is not a multiple of the token size "
                          f"{v.frames_per_token} frames")
    if not 1 <= s.steps <= g.diffusion_steps:
        raise ConfigError(f"sampling.steps {s.steps} must be in 1..{g.diffusion_steps}")
    if cfg.format_version != FORMAT_VERSION:
        raise ConfigError(f"config format_version {cfg.format_version} does not match this "
                          f"code's {FORMAT_VERSION}; retrain or use the matching code")


def _size(name: str, vae: dict, gen: dict, **top: Any) -> ModelConfig:
    v = VAEConfig(**vae)
    return ModelConfig(name=name, vae=v, generator=GeneratorConfig(token_dim=v.latent, **gen), **top)


def nano() -> ModelConfig:
    return _size("nano", dict(width=64, depth=2, latent=32),
                 dict(width=128, layers=3, heads=4, head_width=192, head_depth=3),
                 sampling=SamplingConfig(method="ddim", steps=10, temperature=0.3, iterations=4))


def tiny() -> ModelConfig:
    return _size("tiny", dict(width=256, latent=256),
                 dict(width=256, layers=7, heads=8, head_width=512, head_depth=3))


def small() -> ModelConfig:
    return _size("small", dict(width=256, latent=256),
                 dict(width=320, layers=8, heads=8, head_width=768, head_depth=3))


def base() -> ModelConfig:
    return _size("base", dict(width=256, latent=256),
                 dict(width=384, layers=8, heads=8, head_width=1024, head_depth=3))


SIZES = {"nano": nano, "tiny": tiny, "small": small, "base": base}
# Table 9 of the paper [parameters]; tests hold tiny/small/base within 10%.
PAPER_PARAMS = {"tiny": 30.3e6, "small": 56.8e6, "base": 90.2e6}


def model_config(name: str) -> ModelConfig:
    try:
        return SIZES[name]()
    except KeyError:
        raise ConfigError(f"unknown model size {name!r}; sizes are: {', '.join(SIZES)}") from None
