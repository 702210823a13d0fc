"""Training on sessions beside the clips: many windows per session in proportion to its
length, a sampling share, the statistics checks, a shipped VAE as the generator's start."""

import json
import shutil
import subprocess
import sys

import h5py
import numpy as np
import pytest
import torch
from model_util import micro_config, random_motion, write_tiny_dataset

import marrs.model.config as model_config_module
from marrs.data.regennet import write_clips
from marrs.data.stats import STATS_NAME, FeatureStats
from marrs.errors import DataError
from marrs.model import checkpoint
from marrs.model.data import (
    NO_LABEL,
    Mixture,
    StepBatches,
    StreamWindows,
    WindowDataset,
    share_out,
    training_windows,
)
from marrs.model.errors import CheckpointError
from marrs.train.config import TrainConfig
from marrs.train.generator import stats_windows, train_generator
from marrs.train.loop import load_stats
from marrs.train.ship import ship
from marrs.train.vae import train_vae

torch.set_num_threads(1)
model_config_module.SIZES.setdefault("micro", micro_config)
W = 24


def write_sessions(path, lengths, seed=0):
    """Sessions of the given lengths: both persons' random motion (the reactor in front)."""
    data = {}
    for i, n in enumerate(lengths):
        a, r = random_motion(n, seed + 2 * i), random_motion(n, seed + 2 * i + 1, walk=0.002)
        r[:, -1, 2] += 1.2
        data[f"session{i:04d}P001Q002"] = np.concatenate([a, r], -1)
    write_clips(path, data)
    return path


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    folder = tmp_path_factory.mktemp("data")
    clips = write_tiny_dataset(folder, clips=8, frames=28)
    write_sessions(folder / "sessions.train.h5", [240, 120, 25])  # beside the clips' stats
    return clips


@pytest.fixture(scope="module")
def stats(data):
    return load_stats(data)


def test_share_out_is_proportional_and_exact():
    assert share_out(10, [3, 1, 1]) == [6, 2, 2]
    assert sum(share_out(7, [5, 3, 1])) == 7
    assert share_out(3, [1, 1, 1]) == [1, 1, 1]


def test_a_session_gives_windows_in_proportion_to_its_length(data, stats):
    ds = StreamWindows(data.with_name("sessions.train.h5"), stats, W)
    assert len(ds) == 240 // W + 120 // W + 25 // W == 16  # natural count: end to end
    assert ds.per == [10, 5, 1]  # shared in proportion to the lengths
    item = ds[(3, 2)]
    assert item["actor_body"].shape == (W, 153) and item["reactor_hands"].shape == (W, 180)
    assert item["label"] == NO_LABEL
    assert all((item[k] == ds[(3, 2)][k]).all() for k in item)  # fixed by (seed, epoch, index)
    assert any((ds[(3, e)]["actor_body"] != item["actor_body"]).any() for e in range(3))
    # an epoch's windows of one session lie in its consecutive stretches: they cover it
    spans = [ds.span(i) for i in range(10)]
    assert spans[0][1] == 0 and spans[-1][2] == 240 - W + 1
    assert all(a[2] == b[1] for a, b in zip(spans, spans[1:], strict=False))


def test_window_j_crops_the_frames_of_its_stretch(data, stats):
    path = data.with_name("sessions.train.h5")
    ds = StreamWindows(path, stats, W, random_crop=False)
    with h5py.File(path) as f:
        raw = f["session0000P001Q002"][()]
    k, lo, _ = ds.span(4)
    from marrs.model.data import window_item
    want = window_item(raw[lo:lo + W], stats, NO_LABEL)
    assert k == 0 and all(np.array_equal(want[key], ds[4][key]) for key in want)


def test_a_session_shorter_than_the_window_is_padded(tmp_path, stats):
    ds = StreamWindows(write_sessions(tmp_path / "s.h5", [10]), stats, W)
    assert len(ds) == 1 and ds[0]["actor_body"].shape == (W, 153)
    assert (ds[0]["actor_body"][-1] == ds[0]["actor_body"][10]).all()


def test_the_share_sets_the_sessions_part_of_an_epoch(data, stats):
    sess = [data.with_name("sessions.train.h5")]
    mix = training_windows(data, sess, stats, W, share=0.5)
    assert isinstance(mix, Mixture) and [len(p) for p in mix.parts] == [8, 8]
    mix = training_windows(data, sess, stats, W, share=0.8)
    assert [len(p) for p in mix.parts] == [8, 32]
    assert isinstance(training_windows(data, [], stats, W), WindowDataset)
    assert mix[(3, 0)]["label"] >= 0 and mix[(8, 0)]["label"] == NO_LABEL  # clips first, then sessions
    seen = [i for b in StepBatches(len(mix), 8, 0, 0, 5) for i, _ in b]
    assert sorted(seen) == list(range(40))  # one epoch: every clip and session window once
    with pytest.raises(IndexError):
        mix[(40, 0)]
    for bad in (0.0, 1.0, -0.2, 1.5):
        with pytest.raises(DataError, match="session share"):
            training_windows(data, sess, stats, W, share=bad)


def test_bad_session_files_are_refused_by_name(tmp_path, stats):
    with pytest.raises(DataError, match="no such file"):
        StreamWindows(tmp_path / "missing.h5", stats, W)
    (tmp_path / "trunc.h5").write_bytes(b"\x89HDF\r\n\x1a\n" + b"\0" * 40)
    with pytest.raises(DataError, match="trunc.h5: not a readable HDF5"):
        StreamWindows(tmp_path / "trunc.h5", stats, W)
    with h5py.File(tmp_path / "shape.h5", "w") as f:
        f["session0000P001Q002"] = np.zeros((50, 56, 3), np.float32)
    with pytest.raises(DataError, match=r"shape.h5: recording 'session0000P001Q002' has shape \(50, 56, 3\)"):
        StreamWindows(tmp_path / "shape.h5", stats, W)
    with h5py.File(tmp_path / "empty.h5", "w"):
        pass
    with pytest.raises(DataError, match="empty.h5: no recordings"):
        StreamWindows(tmp_path / "empty.h5", stats, W)
    bad = write_sessions(tmp_path / "nan.h5", [60])
    with h5py.File(bad, "a") as f:
        d = f["session0000P001Q002"]
        x = d[()]
        x[30, 3, 0] = np.nan
        d[...] = x
    ds = StreamWindows(bad, stats, W, random_crop=False)
    ds[0]  # frames 0..23 are clean (2 windows: stretches of starts 0..17 and 18..36)
    with pytest.raises(DataError, match="nan.h5 frames 18..42: .*frame 12, row 3"):
        ds[1]


def cfg(data, out, **kw):
    base = dict(data=str(data), out=str(out), size="micro", steps=12, batch=4, lr=3e-3, warmup=3,
                ema=0.5, log_every=4, val_every=6, ckpt_every=6, val_batches=1)
    return TrainConfig(**{**base, **kw})


@pytest.fixture(scope="module")
def vae_run(data, tmp_path_factory):
    out = tmp_path_factory.mktemp("run")
    train_vae(cfg(data, out, steps=6))
    return out


def start_event(folder):
    return next(json.loads(line) for line in (folder / "log.jsonl").read_text().splitlines()
                if '"start"' in line)


def test_generator_trains_on_clips_and_sessions_and_resumes_exactly(data, vae_run, tmp_path):
    sess = (str(data.with_name("sessions.train.h5")),)
    for run in ("a", "b"):
        shutil.copytree(vae_run / "vae", tmp_path / run / "vae")
    c = cfg(data, tmp_path / "a", sessions=sess, session_share=0.5)
    train_generator(c)
    ev = start_event(tmp_path / "a" / "generator")
    assert ev["windows_per_epoch"] == {"clips": 8, "sessions": 8}
    train_generator(c.replace(out=str(tmp_path / "b"), steps=6))
    train_generator(c.replace(out=str(tmp_path / "b")), resume=True)
    a = checkpoint.load_train_state(tmp_path / "a" / "generator" / "last")["module"]
    b = checkpoint.load_train_state(tmp_path / "b" / "generator" / "last")["module"]
    assert all(torch.equal(a[k], b[k]) for k in a)
    _, meta = checkpoint.load(tmp_path / "a" / "generator" / "best")
    assert meta["data"]["session_files"] == list(sess) and meta["data"]["session_share"] == 0.5
    ship(tmp_path / "a", tmp_path / "shipped")
    assert f"(`--sessions`): `{sess[0]}` (50% of each epoch's windows)" in \
        (tmp_path / "shipped" / "MODEL_CARD.md").read_text()


def test_latent_stats_are_the_mixtures(data, vae_run, stats):
    model, _ = checkpoint.load(vae_run / "vae" / "best")
    sess = (str(data.with_name("sessions.train.h5")),)
    clips_only = stats_windows(model, str(data), W, n=16)
    assert len(clips_only) == 8 and all(it["label"] >= 0 for it in clips_only)
    mixed = stats_windows(model, str(data), W, n=16, sessions=sess, share=0.75)
    labels = [int(it["label"]) for it in mixed]
    assert labels.count(NO_LABEL) == 12 and len(labels) == 16  # 24 of 32 windows per epoch are sessions'


def test_generator_takes_the_vae_of_shipped_weights(data, vae_run, tmp_path):
    train_generator(cfg(data, vae_run, steps=6))  # a finished run: its generator checkpoint holds the VAE
    run_model, run_meta = checkpoint.load(vae_run / "generator" / "best")
    shipped = checkpoint.save(tmp_path / "shipped", run_model, run_meta, dtype=torch.float16)  # as shipped
    out = tmp_path / "new"
    train_generator(cfg(data, out, steps=6, vae=str(shipped)))
    assert not (out / "vae").exists()
    new, meta = checkpoint.load(out / "generator" / "best")
    old, _ = checkpoint.load(shipped)
    sv, nv = old.vae.state_dict(), new.vae.state_dict()
    assert all(torch.equal(sv[k], nv[k]) for k in sv)  # the shipped UD-VAE, unchanged
    exact = load_stats(data)  # its float16 statistics pass the check; the file's exact ones are kept
    assert all(np.array_equal(new.feature_stats().mean[u], exact.mean[u]) for u in exact.mean)
    assert meta["vae"]["taken_from"] == str(shipped) and meta["vae"]["recon_mm"]
    ship(out, tmp_path / "reshipped")  # no OUT/vae: the card's VAE row is the record kept of it
    card = (tmp_path / "reshipped" / "MODEL_CARD.md").read_text()
    assert f"taken from `{shipped}`" in card and "| UD-VAE | 6 | 4 | 0.003 |" in card
    with pytest.raises(CheckpointError, match="no checkpoint here"):
        train_generator(cfg(data, tmp_path / "x", vae=str(tmp_path / "nothing")))


def test_sessions_with_statistics_of_other_data_are_refused(data, vae_run, tmp_path, stats):
    write_sessions(tmp_path / "sessions.train.h5", [100])
    other = FeatureStats({u: v + 1.0 for u, v in stats.mean.items()}, stats.std)
    other.save(tmp_path / STATS_NAME)
    c = cfg(data, tmp_path / "run", sessions=(str(tmp_path / "sessions.train.h5"),), vae=str(vae_run / "vae" / "best"))
    with pytest.raises(CheckpointError, match="trained on other data"):
        train_generator(c)
    (tmp_path / STATS_NAME).unlink()  # no statistics of their own: normalised with the clips'
    train_generator(c.replace(steps=2, val_every=2, ckpt_every=2))


def test_cli_refuses_a_share_without_sessions(data, tmp_path):
    r = subprocess.run([sys.executable, "-m", "controller.cli", "train", "generator", "--data", str(data),
                        "--out", str(tmp_path), "--session-share", "0.3"], capture_output=True, text=True)
    assert r.returncode != 0 and "--session-share needs --sessions" in r.stderr


def test_fine_tuning_starts_from_the_given_generator(data, vae_run, tmp_path):
    base = tmp_path / "base"
    shutil.copytree(vae_run / "vae", base / "vae")
    train_generator(cfg(data, base, steps=6))
    start, _ = checkpoint.load(base / "generator" / "best")
    sess = (str(data.with_name("sessions.train.h5")),)
    c = cfg(data, tmp_path / "ft", steps=2, val_every=2, ckpt_every=2, sessions=sess, session_share=0.5,
            init=str(base / "generator" / "best"), lr=1e-9, warmup=1, ema=0.0)
    train_generator(c)
    ft, meta = checkpoint.load(tmp_path / "ft" / "generator" / "best")
    a, b = start.generator.state_dict(), ft.generator.state_dict()
    assert all(torch.allclose(a[k], b[k], atol=1e-5) for k in a)  # lr ~0: still the start's weights
    for u in ft.units:  # and its token scale, not one measured anew on the mixture
        assert torch.equal(getattr(ft, f"latent_std_{u}"), getattr(start, f"latent_std_{u}"))
    assert meta["init"]["checkpoint"] == str(base / "generator" / "best") and meta["init"]["step"] == 6
    ship(tmp_path / "ft", tmp_path / "shipped")
    card = (tmp_path / "shipped" / "MODEL_CARD.md").read_text()
    assert f"fine-tuned (`reactor train generator --init`) from `{base / 'generator' / 'best'}` (6 steps" in card
    assert "| generator | 2 | 4 |" in card
    with pytest.raises(CheckpointError, match="a VAE checkpoint; --init takes a trained generator"):
        train_generator(c.replace(out=str(tmp_path / "x"), init=str(vae_run / "vae" / "best"),
                                  vae=str(vae_run / "vae" / "best")))
    other = tmp_path / "other"
    train_vae(cfg(data, other, steps=3, seed=1))
    with pytest.raises(CheckpointError, match="trained on another UD-VAE than --vae's"):
        train_generator(c.replace(out=str(tmp_path / "y"), vae=str(other / "vae" / "best")))
