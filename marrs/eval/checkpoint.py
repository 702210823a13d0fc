"""Evaluator checkpoints: a folder with `evaluator.safetensors` and `config.json`
(the EvaluatorConfig and what produced the weights)."""

from __future__ import annotations

import hashlib
import json
import shutil
from pathlib import Path
from typing import Any

from safetensors.torch import load_file, save_file

from marrs.eval.errors import EvaluatorCheckpointError
from marrs.eval.evaluator import FORMAT_VERSION, Evaluator, EvaluatorConfig

WEIGHTS, CONFIG = "evaluator.safetensors", "config.json"
SHIPPED = Path(__file__).resolve().parents[1] / "weights" / "evaluator"


def digest(path: str | Path) -> str | None:
    """sha256 (16 hex digits) of a checkpoint's weights and config: the same evaluator
    wherever its folder lies (a clone, a worktree, CI); None where they are not there."""
    files = [Path(path) / WEIGHTS, Path(path) / CONFIG]
    if not all(f.is_file() for f in files):
        return None
    h = hashlib.sha256()
    for f in files:
        h.update(f.read_bytes())
    return h.hexdigest()[:16]


def save(path: str | Path, model: Evaluator, meta: dict[str, Any]) -> Path:
    path = Path(path)
    tmp = path.with_name(path.name + ".partial")
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir(parents=True)
    sd = {k: v.detach().cpu().contiguous() for k, v in model.state_dict().items()}
    save_file(sd, str(tmp / WEIGHTS))
    (tmp / CONFIG).write_text(json.dumps({"evaluator": model.cfg.to_dict(), "meta": meta}, indent=1) + "\n")
    if path.exists():
        shutil.rmtree(path)
    tmp.rename(path)
    return path


def load(path: str | Path = SHIPPED, device: str = "cpu") -> tuple[Evaluator, dict[str, Any]]:
    p = Path(path)
    if not (p / CONFIG).exists() or not (p / WEIGHTS).exists():
        raise EvaluatorCheckpointError(
            f"{p}: not an evaluator checkpoint (needs {CONFIG} and {WEIGHTS}); train one with "
            f"`reactor eval train-evaluator --data TRAIN.h5 --out {p}`")
    try:
        doc = json.loads((p / CONFIG).read_text())
        cfg = EvaluatorConfig.from_dict(doc["evaluator"])
    except (json.JSONDecodeError, KeyError, TypeError, ValueError) as e:
        raise EvaluatorCheckpointError(f"{p / CONFIG}: unreadable evaluator config ({e})") from None
    if cfg.format_version != FORMAT_VERSION:
        raise EvaluatorCheckpointError(f"{p}: evaluator format {cfg.format_version}, this code reads "
                                       f"{FORMAT_VERSION}; retrain it")
    model = Evaluator(cfg)
    sd = load_file(str(p / WEIGHTS))
    own = model.state_dict()
    bad = sorted(set(own) ^ set(sd)) + [k for k in own if k in sd and own[k].shape != sd[k].shape]
    if bad:
        raise EvaluatorCheckpointError(f"{p / WEIGHTS}: weights do not fit the config: {bad[:5]}")
    model.load_state_dict(sd)
    return model.to(device).eval(), doc.get("meta", {})
