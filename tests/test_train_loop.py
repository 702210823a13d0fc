import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
import torch
from model_util import micro_config, write_tiny_dataset
from safetensors.torch import load_file

import marrs.model.config as model_config_module
from marrs.model import checkpoint
from marrs.model.data import StepBatches, WindowDataset
from marrs.train.config import TrainConfig
from marrs.train.generator import train_generator
from marrs.train.loop import load_stats
from marrs.train.vae import train_vae

torch.set_num_threads(1)
model_config_module.SIZES.setdefault("micro", micro_config)


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    return write_tiny_dataset(tmp_path_factory.mktemp("data"), clips=8, frames=28)


def cfg(data, out, **kw):
    base = dict(data=str(data), out=str(out), size="micro", steps=20, batch=4, lr=3e-3,
                warmup=5, ema=0.5, log_every=5, val_every=10, ckpt_every=10, val_batches=1)
    return TrainConfig(**{**base, **kw})


def test_dataset_windows_and_step_batches(data):
    ds = WindowDataset(data, load_stats(data), 24)
    item = ds[(3, 1)]
    assert item["actor_body"].shape == (24, 153) and item["reactor_hands"].shape == (24, 180)
    assert (item["actor_body"] == ds[(3, 1)]["actor_body"]).all()  # crop fixed by (seed, epoch, idx)
    full = list(StepBatches(8, 2, seed=0, start=0, stop=6))
    assert list(StepBatches(8, 2, seed=0, start=3, stop=6)) == full[3:]
    ranks = [list(StepBatches(8, 2, seed=0, start=0, stop=2, rank=r, world=2)) for r in (0, 1)]
    seen = [i for r in ranks for b in r for i, _ in b]
    assert sorted(seen) == list(range(8))  # one epoch split over 2 ranks, no overlap


def losses(folder):
    """Mean training loss of the first and the last 10 logged steps."""
    rows = [json.loads(line) for line in (folder / "log.jsonl").read_text().splitlines()]
    vals = [r["loss"] for r in rows if "loss" in r]
    return sum(vals[:10]) / 10, sum(vals[-10:]) / 10


def test_losses_fall_when_overfitting_8_clips(data, tmp_path):
    c = cfg(data, tmp_path, steps=150, val_every=150, ckpt_every=150, log_every=1, lr=5e-3)
    vae = train_vae(c)
    first, last = losses(tmp_path / "vae")
    assert last < 0.75 * first, (first, last)
    assert set(vae["recon_mm"]) == {"body", "fingers"}
    train_generator(c)
    first, last = losses(tmp_path / "generator")
    assert last < 0.8 * first, (first, last)
    model, meta = checkpoint.load(tmp_path / "generator" / "best")
    assert meta["stage"] == "generator" and meta["vae"]["recon_mm"]


def test_resume_equals_uninterrupted(data, tmp_path):
    train_vae(cfg(data, tmp_path / "a"))
    train_vae(cfg(data, tmp_path / "b", steps=10))
    train_vae(cfg(data, tmp_path / "b"), resume=True)
    for kind in ("last",):
        a = load_file(str(tmp_path / "a" / "vae" / kind / "model.safetensors"))
        b = load_file(str(tmp_path / "b" / "vae" / kind / "model.safetensors"))
        assert all(torch.equal(a[k], b[k]) for k in a)
    sa = checkpoint.load_train_state(tmp_path / "a" / "vae" / "last")["module"]
    sb = checkpoint.load_train_state(tmp_path / "b" / "vae" / "last")["module"]
    assert all(torch.equal(sa[k], sb[k]) for k in sa)


DDP_SCRIPT = textwrap.dedent("""
    import sys, torch
    sys.path.insert(0, {tests!r})
    torch.set_num_threads(1)
    import marrs.model.config as C
    from model_util import micro_config
    C.SIZES["micro"] = micro_config
    from marrs.train.config import TrainConfig
    from marrs.train.dist import setup, teardown
    from marrs.train.loop import load_stats, train_stage
    from marrs.train.vae import build_model, vae_loss
    cfg = TrainConfig(data={data!r}, out={out!r}, size="micro", steps=4, batch=2, lr=3e-3,
                      warmup=1, log_every=1, val_every=100, ckpt_every=100, val_batches=1)
    env = setup("cpu")
    model = build_model(cfg)
    if env.rank == 1:  # DDP must broadcast rank 0's initial weights
        with torch.no_grad():
            for p in model.vae.parameters():
                p.add_(1.0)
    model.set_feature_stats(load_stats(cfg.data))
    train_stage(cfg, env, model, "vae", model.vae, vae_loss(model))
    torch.save(model.vae.state_dict(), {out!r} + f"/rank{{env.rank}}.pt")
    teardown()
""")


def test_ddp_two_processes_keep_replicas_identical(data, tmp_path):
    script = tmp_path / "ddp.py"
    tests = str(Path(__file__).parent)
    script.write_text(DDP_SCRIPT.format(tests=tests, data=str(data), out=str(tmp_path)))
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    r = subprocess.run([sys.executable, "-m", "torch.distributed.run", "--standalone",
                        "--nproc_per_node", "2", str(script)], capture_output=True, text=True,
                       timeout=120, env=env)
    assert r.returncode == 0, r.stderr[-3000:]
    s0 = torch.load(tmp_path / "rank0.pt", weights_only=True)
    s1 = torch.load(tmp_path / "rank1.pt", weights_only=True)
    assert all(torch.equal(s0[k], s1[k]) for k in s0)
    init = torch.load(tmp_path / "rank0.pt", weights_only=True)
    assert any(v.abs().sum() > 0 for v in init.values())
