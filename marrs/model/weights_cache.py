"""Rearranged copies of a module's weights (stacked, folded) kept until the weights change.

Streaming and sampling run on weights rearranged for few ops (`acf_stream`, `vae_stream`,
`diffloss.GroupedSampler`); building them copies megabytes, so they are built once and
kept on the owning module. The key holds every parameter's and buffer's storage address
and in-place version, so training steps, `load_state_dict` and `.to()` all rebuild.
The store never travels with the module: pickling (a model handed to the model worker
process, `torch.save` of a module) and `copy.deepcopy` give an empty store, which the copy
refills on first use (a captured TorchScript graph cannot be pickled, and the copy's
storage addresses differ anyway).
"""

from __future__ import annotations

from collections.abc import Callable, Hashable
from typing import TypeVar

import torch
from torch import nn

T = TypeVar("T")


class _Store(dict):
    """The per-module cache: pickles and deep-copies as an empty store."""

    def __reduce__(self):
        return (_Store, ())


def _key(sources: list[nn.Module | torch.Tensor]) -> tuple:
    tensors = (t for m in sources for t in ((m,) if isinstance(m, torch.Tensor) else (*m.parameters(), *m.buffers())))
    return tuple((t.data_ptr(), t._version) for t in tensors)


def cached(owner: nn.Module, name: Hashable, sources: list[nn.Module | torch.Tensor],
           build: Callable[[], T]) -> T:
    """`build()` (under no_grad), kept on `owner` under `name` until any weight of
    `sources` (modules, with their parameters and buffers, or tensors) changes."""
    store = owner.__dict__.setdefault("_weights_cache", _Store())
    key = _key(sources)
    hit = store.get(name)
    if hit is None or hit[0] != key:
        with torch.no_grad():
            hit = store[name] = (key, build())
    return hit[1]
