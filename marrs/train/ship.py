"""Package a finished run as shipped weights: the generator's best checkpoint (EMA weights,
stored in float16 to keep the file small; they load back as float32), its config, and a
MODEL_CARD.md written from the checkpoints' own records."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import torch

from marrs.data.labels import test_path
from marrs.model import checkpoint
from marrs.model.config import SIZES
from marrs.model.errors import CheckpointError
from marrs.model.model import count_parameters
from marrs.train.checkup import class_checks
from marrs.train.loop import small_manifest

CARD = """# MARRS {name} — model card

The online (causal) MARRS model shipped with this project: UD-VAE (body and hands units,
causal 1D ResNets beside a token-wise linear path started at PCA, {r} frames per token;
trained with a joint-position term) and the masked autoregressive generator (ACF,
AUM `{aum}`, per-unit diffusion heads). {params_total:,} parameters ({params_gen:,} in the
generator, {params_vae:,} in the UD-VAE); weights stored as float16 ({size_mb:.1f} MB),
loaded as float32.

## Data
- Training file: `{train_file}` (the bundled synthetic interactions, `reactor dataset synth`;
  manifest: {manifest}).{sessions_line}
- Windows of {window} frames at {fps} fps; translation relative to the actor's root at the
  window's first frame; features normalised with the file's `feature_stats.npz`.

## Training
| stage | steps | batch | lr | wall time | final train loss | best val loss |
| --- | --- | --- | --- | --- | --- | --- |
| UD-VAE | {vae_step} | {vae_batch} | {vae_lr} | {vae_wall} | {vae_train} | {vae_val} |
| generator | {gen_step} | {gen_batch} | {gen_lr} | {gen_wall} | {gen_train} | {gen_val} |

{vae_note}Hardware: {hardware}. Seed {seed}. AdamW (beta 0.5 / 0.99), linear warm-up, EMA {ema}.

Reconstruction error of the UD-VAE on the test split (joint positions through forward
kinematics, both persons, mean over joints and frames): body joints {rec_body} mm,
finger joints {rec_fingers} mm.

## Are the reactions the right kind?
The synthetic data's per-class checks (`marrs.synth.checks`) on streamed reactions to
test-split actors ({per_class} clips per class, seed 0): generated / real / the UD-VAE's
reconstruction of the real reactor (what a perfect generator would reach) / frozen (the
real reactor's first frame held still, what a check grants for doing nothing).

{checks}

## Use
```bash
reactor generate --actor build/synth/xsub.test.h5 --index 0 --out reaction.h5 --video reaction.mp4
```
```python
from marrs.data.labels import test_path
from marrs.model import checkpoint
from marrs.model.streaming import StreamingReactor
model, _ = checkpoint.load("marrs/weights/{name}")
reactor = StreamingReactor(model, seed=0)
frames = reactor.push(actor_frames)  # (n, 56, 3) in, (m, 56, 3) out, m a multiple of {r}
```
Sampling defaults: {method} with {steps} steps, temperature {temperature}, token-boundary
blend {blend}; offline MAR iterations {iterations}. Latency the token adds: {r} frames = {latency_ms:.0f} ms at {fps} fps.

## Reproduce
```bash
{command}
reactor train ship --run {run} --out marrs/weights/{name}
```

## Limits
Trained on synthetic interactions only (12 NTU-coded classes); real NTU120-AS / Chi3D-AS
files are a drop-in for `--data`. Reactions are sampled: different seeds give different
reactions of the same kind.
"""


def _fmt(v: Any, nd: int = 4) -> str:
    return f"{v:.{nd}f}" if isinstance(v, float) else "—" if v is None else str(v)


def _init_note(init: dict[str, Any] | None) -> str:
    if not init:
        return ""
    wall = init.get("wall_s")
    return (f"The generator was fine-tuned (`reactor train generator --init`) from `{init['checkpoint']}` "
            f"({init.get('step')} steps before" + (f", {wall / 60:.1f} min" if wall else "")
            + "); its row is the fine-tuning's.\n\n")


def _sessions_line(data: dict[str, Any]) -> str:
    files = data.get("session_files")
    if not files:
        return ""
    share = data.get("session_share")
    part = f"{share:.0%} of each epoch's windows" if share else "windows end to end, in proportion to their length"
    return ("\n- Sessions trained on beside the clips (`--sessions`): "
            + ", ".join(f"`{f}`" for f in files) + f" ({part}).")


def _plain(v: Any) -> str:
    return "—" if v is None else str(v)


def _minutes(seconds: float | None) -> str:
    return "—" if seconds is None else f"{seconds / 60:.1f} min"


def _checks_table(res: dict[str, Any]) -> str:
    if not res:
        return "(no manifest beside the test file: checks not run)"
    cols = ("clips", "generated", "real", "reconstructed", "frozen")
    rows = ["| class | " + " | ".join(cols) + " |", "| --- " * (len(cols) + 1) + "|"]
    for name, r in sorted(res["per_class"].items()):
        rows.append(f"| {name} | " + " | ".join(str(r.get(c, "")) for c in cols) + " |")
    rows.append("| **all** | " + " | ".join(str(res["total"].get(c, "")) for c in cols) + " |")
    return "\n".join(rows)


def ship(run: str | Path, out: str | Path, command: str = "", per_class: int = 5) -> Path:
    run, out = Path(run), Path(out)
    best = run / "generator" / "best"
    if not best.exists():
        raise CheckpointError(f"{best}: no generator checkpoint; train the run to the end first")
    model, gmeta = checkpoint.load(best)
    if model.cfg.name in SIZES:  # inference defaults are the code's, not the run's
        model.cfg = model.cfg.replace(sampling=dict(SIZES[model.cfg.name]().sampling.__dict__))
    if (run / "vae" / "best").exists():
        _, vmeta = checkpoint.read_config(run / "vae" / "best")
    else:  # trained with --vae: the record the generator's checkpoint keeps of its VAE
        vmeta = gmeta.get("vae") or {}
    for meta in (gmeta, vmeta):  # runs before small_manifest kept the per-clip table
        if isinstance(meta.get("data", {}).get("manifest"), dict):
            meta["data"]["manifest"] = small_manifest(meta["data"]["manifest"])
    checkpoint.save(out, model, {**gmeta, "shipped_from": str(best)}, dtype=torch.float16)
    size_mb = (out / checkpoint.WEIGHTS).stat().st_size / 1e6
    c, s = model.cfg, model.cfg.sampling
    vt, gt = vmeta.get("train", {}), gmeta.get("train", {})
    rec = vmeta.get("recon_mm") or {}
    hw = gmeta.get("hardware", {})
    card = CARD.format(
        name=c.name, r=c.frames_per_token, aum=c.generator.aum,
        params_total=count_parameters(model), params_gen=count_parameters(model.generator),
        params_vae=count_parameters(model.vae), size_mb=size_mb,
        train_file=gmeta.get("data", {}).get("train_file"),
        manifest=json.dumps(gmeta.get("data", {}).get("manifest", {})),
        window=c.window, fps=c.fps,
        vae_step=_plain(vmeta.get("step")), vae_batch=_plain(vt.get("batch")), vae_lr=_plain(vt.get("lr")),
        vae_wall=_minutes(vmeta.get("wall_s")), vae_train=_fmt(vmeta.get("train_loss")),
        vae_val=_fmt(vmeta.get("val_loss")),
        gen_step=gmeta.get("step"), gen_batch=gt.get("batch"), gen_lr=gt.get("lr"),
        gen_wall=_minutes(gmeta.get("wall_s")), gen_train=_fmt(gmeta.get("train_loss")),
        gen_val=_fmt(gmeta.get("val_loss")),
        hardware=f"{hw.get('cpu')} ({hw.get('cpus_usable', hw.get('cpus'))} CPUs, shared), "
                 f"{hw.get('threads')} torch threads, {hw.get('device')}, torch {hw.get('torch')}",
        seed=gt.get("seed"), ema=gt.get("ema"), rec_body=rec.get("body"),
        rec_fingers=rec.get("fingers"), method=s.method, steps=s.steps,
        temperature=s.temperature, iterations=s.iterations, blend="on" if s.blend else "off",
        latency_ms=1000.0 * c.frames_per_token / c.fps, run=run,
        command=command or f"reactor train all --out {run} --size {c.name}",
        per_class=per_class, checks="{checks_table}",
        sessions_line=_sessions_line(gmeta.get("data", {})),
        vae_note=(f"The UD-VAE was taken from `{vmeta['taken_from']}` (`reactor train generator --vae`); "
                  f"its row is the record that checkpoint kept of its training.\n\n"
                  if vmeta.get("taken_from") else "") + _init_note(gmeta.get("init")))
    train_file = Path(gmeta.get("data", {}).get("train_file", ""))
    test = test_path(train_file) if "train" in train_file.name else None
    res = class_checks(model, test, per_class) if test is not None and test.exists() else {}
    card = card.replace("{checks_table}", _checks_table(res))
    (out / "MODEL_CARD.md").write_text(card)
    (out / checkpoint.WEIGHTS).chmod(0o644)
    if res:
        (out / "checks.json").write_text(json.dumps(res, indent=2) + "\n")
    return out
