import h5py
import numpy as np
import pytest
import torch
from model_util import micro_config, write_tiny_dataset

import marrs.model.config as model_config_module
from controller.cli import main
from marrs.data.regennet import read_clips

torch.set_num_threads(1)
model_config_module.SIZES.setdefault("micro", micro_config)


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    root = tmp_path_factory.mktemp("cli")
    data = write_tiny_dataset(root / "data", clips=4, frames=26)
    rc = main(["train", "all", "--data", str(data), "--out", str(root / "run"), "--size", "micro",
               "--vae-steps", "6", "--generator-steps", "6", "--vae-batch", "2",
               "--generator-batch", "2", "--warmup", "2", "--val-every", "3", "--ckpt-every", "3"])
    assert rc == 0
    assert main(["train", "ship", "--run", str(root / "run"), "--out", str(root / "shipped")]) == 0
    return root, data


def test_train_all_then_ship_writes_weights_and_card(run):
    root, _ = run
    assert (root / "run" / "generator" / "log.jsonl").exists()
    card = (root / "shipped" / "MODEL_CARD.md").read_text()
    assert "finger joints" in card and "133 ms" in card


@pytest.mark.parametrize("mode", ["stream", "causal", "offline"])
def test_generate_writes_a_regennet_clip(run, mode, capsys):
    root, data = run
    test = str(data).replace("train", "test")
    out = root / f"gen_{mode}.h5"
    assert main(["generate", "--actor", test, "--index", "1", "--model", str(root / "shipped"),
                 "--mode", mode, "--out", str(out)]) == 0
    [clip] = read_clips(out)
    with h5py.File(test) as f:
        src = f[clip.key][()]
    assert clip.actor.shape == (src.shape[0], 56, 3)
    np.testing.assert_array_equal(clip.actor, src[..., :3])
    assert np.isfinite(clip.reactor).all()


def test_cli_errors_are_one_line(run, capsys):
    root, _ = run
    assert main(["generate", "--actor", str(root / "nothing.h5"), "--model", str(root / "shipped")]) == 2
    assert "no such file" in capsys.readouterr().err
    assert main(["train", "vae", "--size", "giant", "--data", "x"]) == 2
    assert "sizes are: nano, tiny, small, base" in capsys.readouterr().err
