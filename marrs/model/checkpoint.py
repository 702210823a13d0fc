"""Checkpoints: a folder with `model.safetensors` (the weights users load, EMA where
trained with it), `config.json` (the ModelConfig and what produced the weights) and, for
resuming, `train_state.pt` (raw weights, optimizer, random states; loaded with
weights_only=True). Folders are written beside their target and swapped in, so a crash
leaves the previous checkpoint whole. Loading refuses a config that does not match the
code or the caller's expectation, and spells out the mismatch.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path
from typing import Any

import torch
from safetensors.torch import load_file, save_file

from marrs.model.config import ModelConfig, sampling_overrides, validate
from marrs.model.errors import CheckpointError, ConfigError
from marrs.model.model import MARRS

WEIGHTS, CONFIG, TRAIN_STATE = "model.safetensors", "config.json", "train_state.pt"


def save(path: str | Path, model: MARRS, meta: dict[str, Any] | None = None,
         state_dict: dict[str, torch.Tensor] | None = None,
         train_state: dict[str, Any] | None = None, dtype: torch.dtype | None = None) -> Path:
    """Write a checkpoint folder atomically. `state_dict` overrides the model's weights
    (e.g. the EMA's); `dtype` stores floating tensors in another precision (shipping)."""
    path = Path(path)
    sd = state_dict if state_dict is not None else model.state_dict()
    sd = {k: (v.to(dtype) if dtype is not None and v.is_floating_point() else v).detach().cpu().contiguous()
          for k, v in sd.items()}
    tmp = path.with_name(path.name + ".partial")
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir(parents=True)
    save_file(sd, str(tmp / WEIGHTS))
    doc = {"model": model.cfg.to_dict(), "meta": meta or {}}
    (tmp / CONFIG).write_text(json.dumps(doc, indent=2) + "\n")
    if train_state is not None:
        torch.save(train_state, tmp / TRAIN_STATE)
    old = path.with_name(path.name + ".old")
    shutil.rmtree(old, ignore_errors=True)
    if path.exists():
        path.rename(old)
    tmp.rename(path)
    shutil.rmtree(old, ignore_errors=True)
    return path


def _folder(path: str | Path) -> Path:
    p = Path(path)
    if p.is_file():
        p = p.parent
    if not (p / CONFIG).exists() and p.with_name(p.name + ".old").exists():
        p = p.with_name(p.name + ".old")  # interrupted while swapping: the previous one
    if not (p / CONFIG).exists() or not (p / WEIGHTS).exists():
        raise CheckpointError(f"{path}: not a checkpoint folder (needs {CONFIG} and {WEIGHTS})")
    return p


def read_config(path: str | Path) -> tuple[ModelConfig, dict[str, Any]]:
    p = _folder(path)
    try:
        doc = json.loads((p / CONFIG).read_text())
        return ModelConfig.from_dict(doc["model"], where=str(p / CONFIG)), doc.get("meta", {})
    except (json.JSONDecodeError, KeyError) as e:
        raise CheckpointError(f"{p / CONFIG}: unreadable config ({e})") from None
    except ConfigError as e:
        raise CheckpointError(f"checkpoint config does not match this code: {e}") from None


def config_diff(a: dict[str, Any], b: dict[str, Any], prefix: str = "") -> list[str]:
    out = []
    for k in sorted(set(a) | set(b)):
        va, vb = a.get(k), b.get(k)
        if isinstance(va, dict) and isinstance(vb, dict):
            out += config_diff(va, vb, f"{prefix}{k}.")
        elif va != vb:
            out.append(f"{prefix}{k}: checkpoint {va!r}, expected {vb!r}")
    return out


def load(path: str | Path, expect: ModelConfig | None = None, device: str | torch.device = "cpu",
         ignore: tuple[str, ...] = ("name",)) -> tuple[MARRS, dict[str, Any]]:
    """Build the model from the checkpoint's config and load its weights (float32)."""
    p = _folder(path)
    cfg, meta = read_config(p)
    if expect is not None:
        diff = [d for d in config_diff(cfg.to_dict(), expect.to_dict())
                if d.split(":")[0] not in ignore]
        if diff:
            raise CheckpointError(f"{p}: config mismatch: " + "; ".join(diff))
    model = MARRS(cfg)
    try:
        sd = load_file(str(p / WEIGHTS), device=str(device))
    except Exception as e:  # safetensors raises its own error types
        raise CheckpointError(f"{p / WEIGHTS}: unreadable weights ({e})") from None
    load_weights(model, sd, str(p / WEIGHTS))
    return model.to(device).eval(), meta


def load_spec(spec: str, device: str | torch.device = "cpu") -> tuple[MARRS, dict[str, Any]]:
    """`PATH[,KEY=VALUE...]`: the checkpoint at PATH with sampling options of its config
    overridden (steps, temperature, method, iterations, blend), as every sampler of the
    model reads them from model.cfg."""
    path, *items = spec.split(",")
    model, meta = load(path, device=device)
    if items:
        model.cfg = model.cfg.replace(sampling=sampling_overrides(items))
        validate(model.cfg)
    return model, meta


def load_weights(model: torch.nn.Module, sd: dict[str, torch.Tensor], where: str) -> None:
    own = model.state_dict()
    missing = sorted(set(own) - set(sd))
    unexpected = sorted(set(sd) - set(own))
    shapes = [f"{k}: file {tuple(sd[k].shape)}, model {tuple(own[k].shape)}"
              for k in sorted(set(own) & set(sd)) if sd[k].shape != own[k].shape]
    if missing or unexpected or shapes:
        parts = []
        if missing:
            parts.append(f"missing {missing[:5]}{' ...' if len(missing) > 5 else ''}")
        if unexpected:
            parts.append(f"unexpected {unexpected[:5]}{' ...' if len(unexpected) > 5 else ''}")
        if shapes:
            parts.append("shape mismatch " + "; ".join(shapes[:5]))
        raise CheckpointError(f"{where}: weights do not fit the config: " + ", ".join(parts))
    model.load_state_dict({k: v.to(own[k].dtype) for k, v in sd.items()})


def load_train_state(path: str | Path) -> dict[str, Any]:
    p = _folder(path) / TRAIN_STATE
    if not p.exists():
        raise CheckpointError(f"{p}: no training state to resume from")
    return torch.load(p, weights_only=True, map_location="cpu")
