"""The training loop both stages share: AdamW with linear warm-up, gradient clipping, EMA,
periodic validation on the test split, JSONL logs, checkpoints (last and best) and exact
resume, under DistributedDataParallel when torchrun started the process.

Exactness: the batch of step s depends on (seed, s, rank) only (`StepBatches`) and the
step's torch.Generator is reseeded from (seed, rank, s), so no random state needs saving
and a resumed run takes the same steps as an uninterrupted one.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import torch
from torch import nn
from torch.nn.parallel import DistributedDataParallel

from marrs.data.labels import test_path
from marrs.data.stats import STATS_NAME, FeatureStats
from marrs.hardware import describe
from marrs.model import checkpoint
from marrs.model.data import StepBatches, StreamWindows, WindowDataset, training_windows
from marrs.model.model import MARRS
from marrs.train.config import TrainConfig
from marrs.train.dist import DistEnv
from marrs.train.ema import EMA
from marrs.train.log import RunLog

BatchLoss = Callable[[nn.Module, dict[str, torch.Tensor], torch.Generator], torch.Tensor]


def load_stats(data: str | Path) -> FeatureStats:
    return FeatureStats.load(Path(data).with_name(STATS_NAME))


def datasets(cfg: TrainConfig, stats: FeatureStats, window: int
             ) -> tuple[torch.utils.data.Dataset, WindowDataset]:
    """The training windows (clips, plus sessions when given) and the validation windows
    (the test clips from frame 0: comparable with runs trained on clips alone)."""
    train = training_windows(cfg.data, list(cfg.sessions), stats, window, seed=cfg.seed,
                             share=cfg.session_share)
    tp = test_path(cfg.data)
    val = WindowDataset(tp if tp.exists() else cfg.data, stats, window, random_crop=False)
    return train, val


def window_counts(ds: torch.utils.data.Dataset) -> dict[str, int]:
    """Training windows per epoch by kind (clips, sessions)."""
    parts = getattr(ds, "parts", [ds])
    return {("sessions" if isinstance(p, StreamWindows) else "clips"): len(p) for p in parts}


def step_seed(seed: int, rank: int, step: int) -> int:
    return (seed * 1_000_003 + rank * 7_919 + step) % (2 ** 62)


def small_manifest(m: dict[str, Any]) -> dict[str, Any]:
    """The identifying part of a dataset manifest (not its per-clip table)."""
    out = {k: m[k] for k in ("name", "version", "seed", "fps") if k in m}
    if isinstance(m.get("clips"), dict):
        out["clips"] = len(m["clips"])
    return out


def data_meta(data: str | Path, sessions: tuple[str, ...] = (), share: float | None = None
              ) -> dict[str, Any]:
    manifest = Path(data).with_name("manifest.json")
    out: dict[str, Any] = {"train_file": str(data)}
    if sessions:
        out["session_files"], out["session_share"] = list(sessions), share
    if manifest.exists():
        try:
            m = json.loads(manifest.read_text())
            out["manifest"] = small_manifest(m)
        except (json.JSONDecodeError, TypeError):
            pass
    return out


def hardware(env: DistEnv) -> dict[str, Any]:
    return describe(device=str(env.device), processes=env.world, threads=torch.get_num_threads(),
                    gpu=torch.cuda.get_device_name(env.device) if env.device.type == "cuda" else None,
                    torch=torch.__version__)


def _to(batch: dict[str, torch.Tensor], device: torch.device) -> dict[str, torch.Tensor]:
    return {k: v.to(device, non_blocking=True) for k, v in batch.items()}


def train_stage(cfg: TrainConfig, env: DistEnv, model: MARRS, stage: str, module: nn.Module,
                batch_loss: BatchLoss, resume: bool = False, meta: dict[str, Any] | None = None
                ) -> dict[str, Any]:
    """Train `module` (a part of `model`) for cfg.steps steps; returns the summary."""
    out = Path(cfg.out) / stage
    train_set, val_set = datasets(cfg, model.feature_stats(), model.cfg.window)
    for p in model.parameters():
        p.requires_grad_(False)
    for p in module.parameters():
        p.requires_grad_(True)
    opt = torch.optim.AdamW(module.parameters(), lr=cfg.lr, betas=(cfg.beta1, cfg.beta2),
                            weight_decay=cfg.weight_decay)
    ema = EMA(module, cfg.ema)
    step, best, t_prev = 0, float("inf"), 0.0
    if resume and (out / "last").exists():
        ts = checkpoint.load_train_state(out / "last")
        module.load_state_dict(ts["module"])
        opt.load_state_dict(ts["optim"])
        ema.load_state_dict(ts["ema"], int(ts["step"]))
        step, best, t_prev = int(ts["step"]), float(ts["best"]), float(ts.get("wall_s", 0.0))
    ddp = DistributedDataParallel(module) if env.world > 1 else module
    sampler = StepBatches(len(train_set), cfg.batch, cfg.seed, step, cfg.steps, env.rank, env.world)
    loader = torch.utils.data.DataLoader(train_set, batch_sampler=sampler, num_workers=cfg.workers,
                                         pin_memory=env.device.type == "cuda")
    log = RunLog(out / "log.jsonl", cfg.steps, step, f"train {stage}", env.main)
    log.write(event="start", stage=stage, step=step, config=cfg.to_dict(), world=env.world,
              windows_per_epoch=window_counts(train_set))
    gen = torch.Generator(device=env.device)
    t0 = time.time()
    summary: dict[str, Any] = {}
    last_loss = float("nan")

    def wall() -> float:
        return t_prev + time.time() - t0

    def save(kind: str, val: float | None) -> None:
        sd = model.state_dict()
        prefix = "vae." if stage == "vae" else "generator."
        sd.update({prefix + k: v for k, v in ema.state_dict().items()})
        m = {**(meta or {}), "stage": stage, "step": step, "val_loss": val, "train_loss": last_loss,
             "wall_s": round(wall(), 1), "hardware": hardware(env), "train": cfg.to_dict(),
             "data": data_meta(cfg.data, cfg.sessions, cfg.session_share)}
        ts = {"step": step, "module": module.state_dict(), "optim": opt.state_dict(),
              "ema": ema.state_dict(), "best": best, "wall_s": wall()}
        checkpoint.save(out / kind, model, m, state_dict=sd, train_state=ts if kind == "last" else None)

    module.train()
    for batch in loader:
        lr = cfg.lr * min(1.0, (step + 1) / max(1, cfg.warmup))
        for g in opt.param_groups:
            g["lr"] = lr
        gen.manual_seed(step_seed(cfg.seed, env.rank, step))
        loss = batch_loss(ddp, _to(batch, env.device), gen)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        gnorm = torch.nn.utils.clip_grad_norm_(module.parameters(), cfg.grad_clip)
        opt.step()
        ema.update(module)
        step += 1
        last_loss = float(loss.item())
        log.advance()
        if step % cfg.log_every == 0 or step == cfg.steps:
            log.write(step=step, loss=last_loss, lr=lr, grad_norm=float(gnorm))
        val = None
        if env.main and (step % cfg.val_every == 0 or step == cfg.steps):
            val = validate(model, module, ema, val_set, batch_loss, cfg, env)
            log.write(step=step, val_loss=val)
            if val < best:
                best = val
                save("best", val)
        if env.main and (step % cfg.ckpt_every == 0 or step == cfg.steps):
            save("last", val)
    log.write(event="end", step=step, best_val=best, wall_s=round(wall(), 1))
    log.close()
    summary.update(stage=stage, step=step, best_val=best, train_loss=last_loss, wall_s=wall())
    return summary


@torch.no_grad()
def validate(model: MARRS, module: nn.Module, ema: EMA, val_set: WindowDataset,
             batch_loss: BatchLoss, cfg: TrainConfig, env: DistEnv) -> float:
    """Mean loss of the EMA weights on the first val_batches test windows, fixed noise."""
    n = min(len(val_set), cfg.val_batches * cfg.batch)
    loader = torch.utils.data.DataLoader(val_set, batch_size=cfg.batch,
                                         sampler=list(range(n)), num_workers=0)
    gen = torch.Generator(device=env.device)
    total, count = 0.0, 0
    with ema.applied(module):
        module.eval()
        for j, batch in enumerate(loader):
            gen.manual_seed(10_007 + j)
            total += float(batch_loss(module, _to(batch, env.device), gen).item())
            count += 1
        module.train()
    return total / max(1, count)
