"""What the protocol evaluates: anything that turns actor windows into reactor windows.

A method has a `name`, `describe()` (kind, training budget, seed, setting) and
`react(windows, split, seed) -> reactor poses (n, W, 56, 3)`. `RealReaction` returns the
ground truth (the table's "Real" row); `MarrsModel` samples a MARRS checkpoint in
batches; the non-learned references live in marrs.eval.references.
"""

from __future__ import annotations

from pathlib import Path
from typing import Protocol

import numpy as np
import torch

from marrs.eval.clipset import ClipSet, Windows
from marrs.eval.errors import EvalError
from marrs.eval.references import MirrorActor, NearestNeighbour
from marrs.model import checkpoint
from marrs.model.config import ConfigError, sampling_overrides, validate
from marrs.model.sampling import generate

REFERENCE_ROWS = ("real", "nn", "mirror")


class Method(Protocol):
    name: str

    def describe(self) -> dict: ...

    def react(self, w: Windows, split: str, seed: int) -> np.ndarray: ...


class RealReaction:
    name = "Real"

    def describe(self) -> dict:
        return {"kind": "ground truth", "budget": "n/a", "seed": "n/a", "setting": "n/a"}

    def react(self, w: Windows, split: str, seed: int) -> np.ndarray:
        return w.reactor


class MarrsModel:
    """A MARRS checkpoint sampled causally (online) or with MAR's offline loop."""

    def __init__(self, path: str | Path, mode: str = "causal", name: str | None = None,
                 batch: int = 500, device: str = "cpu", **sampling):
        self.path, self.mode, self.batch, self.sampling = str(path), mode, batch, sampling
        self.model, self.meta = checkpoint.load(path, device=device)
        try:
            validate(self.model.cfg.replace(sampling=sampling))
        except ConfigError as e:
            raise EvalError(f"--model {path}: {e}") from None
        self.name = name or f"MARRS-{self.model.cfg.name}" + (" (offline)" if mode == "offline" else "")

    def describe(self) -> dict:
        t = self.meta.get("train", {})
        vae = self.meta.get("vae", {})
        g = self.model.cfg.generator
        return {"kind": "MARRS", "checkpoint": self.path, "size": self.model.cfg.name,
                "budget": f"generator {t.get('steps', '?')} steps x batch {t.get('batch', '?')}, "
                          f"VAE step {vae.get('step', '?')}",
                "seed": t.get("seed", "?"), "setting": "online" if self.mode == "causal" else "offline",
                "aum": g.aum, "causal_model": g.causal, "sampling": {**self.model.cfg.sampling.__dict__,
                                                                    **self.sampling}}

    def react(self, w: Windows, split: str, seed: int) -> np.ndarray:
        g = torch.Generator().manual_seed(seed)
        out = [generate(self.model, w.actor[s:s + self.batch], self.mode, generator=g, **self.sampling)
               for s in range(0, len(w.actor), self.batch)]
        return np.concatenate(out).astype(np.float32)


def methods_for(rows: str, models: list[str], train: ClipSet, window: int, batch: int) -> list[Method]:
    """--rows "real,nn,mirror" (or "none") and --model [NAME=]PATH[@offline|@online][,KEY=VALUE...]
    specs (KEY a sampling option: steps, temperature, method, iterations, blend) -> the
    methods, references first in REFERENCE_ROWS order."""
    names = [r.strip() for r in rows.split(",") if r.strip() and r.strip() != "none"]
    bad = sorted(set(names) - set(REFERENCE_ROWS))
    if bad:
        raise EvalError(f"--rows: unknown row(s) {bad}; rows are: {', '.join(REFERENCE_ROWS)}, none")
    made = {"real": lambda: RealReaction(), "mirror": lambda: MirrorActor(train),
            "nn": lambda: NearestNeighbour(train, window)}
    methods: list[Method] = [made[r]() for r in REFERENCE_ROWS if r in names]
    for spec in models:
        head, *items = spec.split(",")
        name, _, rest = head.rpartition("=") if "=" in head else (None, "", head)
        path, _, mode = rest.partition("@")
        mode = {"": "causal", "online": "causal", "causal": "causal", "offline": "offline"}.get(mode)
        if mode is None:
            raise EvalError(f"--model {spec!r}: the suffix must be @offline or @online")
        try:
            sampling = sampling_overrides(items)
        except ConfigError as e:
            raise EvalError(f"--model {spec!r}: {e}") from None
        methods.append(MarrsModel(path, mode, name or None, batch=batch, **sampling))
    if not methods:
        raise EvalError("nothing to evaluate: give --rows and/or --model")
    return methods
