"""Rearranged copies of a module's weights (stacked, folded) kept until the weights change.

Streaming and sampling run on weights rearranged for few ops (`acf_stream`, `vae_stream`,
`diffloss.GroupedSampler`); building them copies megabytes, so they are built once and
kept on the owning module. The key holds every parameter's and buffer's storage address
and in-place version, so training steps, `load_state_dict` and `.to()` all rebuild.
"""

from __future__ import annotations

from collections.abc import Callable, Hashable
from typing import TypeVar

import torch
from torch import nn

T = TypeVar("T")


def _key(modules: list[nn.Module]) -> tuple:
    return tuple((t.data_ptr(), t._version) for m in modules
                 for t in (*m.parameters(), *m.buffers()))


def cached(owner: nn.Module, name: Hashable, modules: list[nn.Module], build: Callable[[], T]) -> T:
    """`build()` (under no_grad), kept on `owner` under `name` until any weight of
    `modules` changes."""
    store = owner.__dict__.setdefault("_weights_cache", {})
    key = _key(modules)
    hit = store.get(name)
    if hit is None or hit[0] != key:
        with torch.no_grad():
            hit = store[name] = (key, build())
    return hit[1]
