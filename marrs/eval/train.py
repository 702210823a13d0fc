"""Train the evaluator on real (ground-truth) pairs of a training split.

One random window per clip and epoch (ReGenNet's crop rule), AdamW with warm-up and
cosine decay, cross-entropy on the class. Afterwards the per-class accuracy on one
random window of every test clip is measured and stored in the checkpoint's meta.
All randomness comes from `seed` (torch's global state is forked, not touched).
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from marrs.data.labels import test_path
from marrs.data.window import WINDOW
from marrs.eval import checkpoint
from marrs.eval.clipset import ClipSet, fingerprint
from marrs.eval.evaluator import Evaluator, EvaluatorConfig, pair_input
from marrs.eval.metrics import per_class_accuracy


@dataclass(frozen=True)
class EvaluatorTraining:
    data: str  # training HDF5; the test file is found by 'train' -> 'test'
    out: str
    epochs: int = 10
    batch: int = 64
    lr: float = 2e-3
    weight_decay: float = 1e-4
    warmup: int = 100  # [steps]
    seed: int = 0
    limit: int | None = None  # use only the first `limit` clips of each split (tests)
    window: int | None = None  # default: the dataset style's (60 NTU, 150 Chi3D)


def _log(msg: str) -> None:
    print(msg, flush=True)


def evaluate_real(model: Evaluator, clips: ClipSet, seed: int, batch: int = 250) -> dict[str, Any]:
    """Accuracy of the evaluator on one random real window of every clip."""
    w = clips.draw(len(clips), model.cfg.window, np.random.default_rng([seed, 99]),
                   subset=np.arange(len(clips)))
    w = clips.windows(np.arange(len(clips)), w.start[np.argsort(w.index)], model.cfg.window)
    _, pred = model.embed(w.actor, w.reactor, batch)
    per = per_class_accuracy(pred, w.labels)
    return {"accuracy": float(np.mean(pred == w.labels)), "windows": len(clips),
            "per_class": {clips.class_name(c): round(a, 4) for c, a in per.items()}}


def train_evaluator(t: EvaluatorTraining, log=_log) -> dict[str, Any]:
    t0 = time.time()
    train = ClipSet.load(t.data, t.limit)
    test = ClipSet.load(test_path(t.data), t.limit)
    labels = train.class_labels()
    window = t.window or WINDOW[train.style]
    cfg = EvaluatorConfig(labels=tuple(labels), class_names=tuple(train.class_name(c) for c in labels),
                          window=window, data=Path(t.data).name)
    index_of = {c: i for i, c in enumerate(labels)}
    log(f"evaluator: {len(train)} train / {len(test)} test clips, {len(labels)} classes, window {window}")
    with torch.random.fork_rng():
        torch.manual_seed(t.seed)
        model = Evaluator(cfg)
        opt = torch.optim.AdamW(model.parameters(), lr=t.lr, weight_decay=t.weight_decay)
        per_epoch = max(1, len(train) // t.batch)
        total = per_epoch * t.epochs
        step = 0
        for epoch in range(t.epochs):
            rng = np.random.default_rng([t.seed, epoch])
            w = train.draw(len(train), window, rng, subset=np.arange(len(train)))
            y = torch.as_tensor([index_of[int(c)] for c in w.labels])
            model.train()
            losses, correct = [], 0
            for b in range(per_epoch):
                sl = slice(b * t.batch, (b + 1) * t.batch)
                lr = t.lr * min(1.0, (step + 1) / t.warmup) * 0.5 * (1 + math.cos(math.pi * step / total))
                for g in opt.param_groups:
                    g["lr"] = lr
                logits, _ = model(pair_input(w.actor[sl], w.reactor[sl]))
                loss = torch.nn.functional.cross_entropy(logits, y[sl])
                opt.zero_grad(set_to_none=True)
                loss.backward()
                opt.step()
                losses.append(loss.item())
                correct += int((logits.argmax(-1) == y[sl]).sum())
                step += 1
            log(f"epoch {epoch + 1}/{t.epochs}: loss {np.mean(losses):.4f}, train acc "
                f"{correct / (per_epoch * t.batch):.4f}, {time.time() - t0:.0f} s")
    model.eval()
    result = {"train": evaluate_real(model, train, t.seed), "test": evaluate_real(model, test, t.seed)}
    log(f"real test accuracy {result['test']['accuracy']:.4f} (chance {1 / len(labels):.4f})")
    meta = {"training": asdict(t), "data_fingerprint": fingerprint(t.data), "steps": total, "wall_s": round(time.time() - t0, 1),
            "threads": torch.get_num_threads(), "real_accuracy": result,
            "train_file": str(t.data), "test_file": str(test_path(t.data))}
    checkpoint.save(t.out, model, meta)
    return meta
