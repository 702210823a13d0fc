"""The evaluation protocol: R repeats of N samples per split, every method on the same
draws.

Per split (train- and test-conditioned) and repeat r, from a generator seeded by
(seed, split, r): draw A = N actor windows to condition on, draw B = N independent real
windows as the reference. For each method: react to A's actors; the evaluator embeds
(actor, reaction); FID(B's real features, A's generated), accuracy against A's labels,
diversity and multimodality (pairs drawn from a generator shared by all methods). On the
first `kinematic_repeats` repeats also APE/AVE against A's real reactors and the
interaction success rate (synthetic classes only). The "Real" row is the same with the
real reactors of A, so its FID measures two independent real draws.
"""

from __future__ import annotations

import time
from collections import defaultdict
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from marrs.data.clips import ClipSkeletons
from marrs.data.labels import test_path
from marrs.eval import metrics as M
from marrs.eval.clipset import ClipSet
from marrs.eval.evaluator import Evaluator
from marrs.eval.joint_errors import joint_errors
from marrs.eval.kinematics import forward_kinematics
from marrs.eval.methods import Method
from marrs.eval.success import has_checks, passed
from marrs.hardware import describe
from marrs.skeleton import Skeleton

SPLITS = ("train", "test")
METRICS = ("fid", "accuracy", "diversity", "multimodality")


@dataclass(frozen=True)
class Protocol:
    samples: int = 1000
    repeats: int = 20
    diversity_pairs: int = 200
    multimodality_pairs: int = 20
    kinematic_repeats: int = 5  # repeats that also get APE/AVE and success (FK is costly)
    seed: int = 0
    splits: tuple[str, ...] = SPLITS
    limit: int | None = None  # only the first `limit` clips of each split (quick runs)


QUICK = Protocol(samples=64, repeats=2, diversity_pairs=32, multimodality_pairs=4, kinematic_repeats=1,
                 limit=240)


class Skeletons:
    """Per-clip rest skeleton offsets for forward kinematics: the clip's subjects as the one
    finder knows them (marrs.data.clips.ClipSkeletons: the file's attribute, else the
    synthetic manifest beside it), else the default body (real NTU/Chi3D files carry no
    body shape)."""

    def __init__(self, data: str | Path):
        self.find = ClipSkeletons(data)
        self.default = Skeleton.default().offsets
        self.cache: dict[str, tuple[np.ndarray, np.ndarray]] = {}

    @property
    def source(self) -> str:
        return self.find.source  # written into the results ("subjects of manifest.json", ...)

    def offsets(self, keys: list[str]) -> tuple[np.ndarray, np.ndarray]:
        out = []
        for k in keys:
            if k not in self.cache:
                self.cache[k] = tuple(self.default if s is None else s.offsets for s in self.find(k))
            out.append(self.cache[k])
        return np.stack([o[0] for o in out]), np.stack([o[1] for o in out])


def hardware() -> dict[str, Any]:
    return describe(torch_threads=torch.get_num_threads(), torch=torch.__version__)


def _log(msg: str) -> None:
    print(msg, flush=True)


def run(protocol: Protocol, evaluator: Evaluator, train_data: str | Path, methods: list[Method],
        log=_log) -> dict[str, Any]:
    """Evaluate every method; returns the JSON-ready results."""
    t_start = time.time()
    window = evaluator.cfg.window
    files = {"train": Path(train_data), "test": test_path(train_data)}
    skel = {split: Skeletons(files[split]) for split in protocol.splits}  # each file's own subjects
    acc: dict[str, dict[str, dict[str, list[float]]]] = defaultdict(lambda: defaultdict(lambda: defaultdict(list)))
    pooled: dict = defaultdict(lambda: defaultdict(lambda: {"pred": [], "label": [], "ok": [], "ok_label": []}))
    timing: dict[str, float] = defaultdict(float)
    shared = {"embed_real_s": 0.0, "fk_real_s": 0.0, "load_s": 0.0}
    for si, split in enumerate(protocol.splits):
        t = time.time()
        clips = ClipSet.load(files[split], protocol.limit)
        shared["load_s"] += time.time() - t
        checks = has_checks(clips.class_labels())
        for r in range(protocol.repeats):
            rng = np.random.default_rng([protocol.seed, si, r])
            a = clips.draw(protocol.samples, window, rng)
            b = clips.draw(protocol.samples, window, rng)
            t = time.time()
            real_b, _ = evaluator.embed(b.actor, b.reactor)
            shared["embed_real_s"] += time.time() - t
            kin = r < protocol.kinematic_repeats
            if kin:
                t = time.time()
                a_off, r_off = skel[split].offsets([clips.keys[i] for i in a.index])
                actor_fk = forward_kinematics(a.actor, a_off)
                truth_fk = forward_kinematics(a.reactor, r_off)
                shared["fk_real_s"] += time.time() - t
            for m in methods:
                t = time.time()
                gen = m.react(a, split, seed=int(np.random.default_rng([protocol.seed, si, r, 7]).integers(2**31)))
                t_gen = time.time()
                timing[f"{m.name}|generate"] += t_gen - t
                feats, pred = evaluator.embed(a.actor, gen)
                prng = np.random.default_rng([protocol.seed, si, r, 1])
                v = acc[m.name][split]
                v["fid"].append(M.fid(real_b, feats))
                v["accuracy"].append(M.accuracy(pred, a.labels))
                v["diversity"].append(M.diversity(feats, prng, protocol.diversity_pairs))
                v["multimodality"].append(M.multimodality(feats, a.labels, prng, protocol.multimodality_pairs))
                pooled[m.name][split]["pred"].append(pred)
                pooled[m.name][split]["label"].append(a.labels)
                if kin:
                    gen_fk = forward_kinematics(gen, r_off)
                    for k, x in joint_errors(gen_fk.positions, truth_fk.positions).items():
                        v[k].append(x)
                    if checks:
                        pooled[m.name][split]["ok"].append(passed(actor_fk, gen_fk, gen, a.labels))
                        pooled[m.name][split]["ok_label"].append(a.labels)
                timing[f"{m.name}|evaluate"] += time.time() - t_gen
            log(f"{split} repeat {r + 1}/{protocol.repeats}: " + ", ".join(
                f"{m.name} FID {acc[m.name][split]['fid'][-1]:.3f} acc {acc[m.name][split]['accuracy'][-1]:.3f}"
                for m in methods) + f" [{time.time() - t_start:.0f} s]")
    rows = {}
    name_of = {int(c): n for c, n in zip(evaluator.cfg.labels, evaluator.cfg.class_names, strict=True)}
    for m in methods:
        splits = {}
        for split in protocol.splits:
            s = {k: M.interval(x)._asdict() for k, x in acc[m.name][split].items()}
            p = pooled[m.name][split]
            pred, lab = np.concatenate(p["pred"]), np.concatenate(p["label"])
            s["per_class_accuracy"] = {name_of[c]: round(x, 4) for c, x in M.per_class_accuracy(pred, lab).items()}
            if p["ok"]:
                ok, ol = np.concatenate(p["ok"]), np.concatenate(p["ok_label"])
                s["success"] = float(ok.mean())
                s["success_per_class"] = {name_of[int(c)]: round(float(ok[ol == c].mean()), 4) for c in np.unique(ol)}
            splits[split] = s
        rows[m.name] = {"describe": m.describe(), "splits": splits,
                        "time_s": {"generate": round(timing[f"{m.name}|generate"], 1),
                                   "evaluate": round(timing[f"{m.name}|evaluate"], 1)}}
    return {"protocol": asdict(protocol), "evaluator": {"window": window, "classes": list(evaluator.cfg.class_names)},
            "data": {k: str(v) for k, v in files.items()}, "skeletons": " / ".join(dict.fromkeys(s.source for s in skel.values())),
            "hardware": hardware(), "wall_s": round(time.time() - t_start, 1),
            "shared_time_s": {k: round(v, 1) for k, v in shared.items()}, "rows": rows}
