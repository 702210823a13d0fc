import json

import numpy as np
import pytest
import torch
from model_util import micro_config, random_model, random_motion

from marrs.model import checkpoint
from marrs.model.errors import CheckpointError
from marrs.model.sampling import generate

torch.set_num_threads(1)


def test_save_load_gives_identical_outputs(tmp_path):
    m = random_model(dtype=torch.float32)
    checkpoint.save(tmp_path / "ck", m, {"step": 3})
    m2, meta = checkpoint.load(tmp_path / "ck")
    assert meta["step"] == 3 and m2.cfg == m.cfg
    a = random_motion(32)
    np.testing.assert_array_equal(generate(m, a, seed=1), generate(m2, a, seed=1))
    checkpoint.save(tmp_path / "ck", m, {"step": 4})  # overwrite in place
    assert checkpoint.read_config(tmp_path / "ck")[1]["step"] == 4
    assert not (tmp_path / "ck.partial").exists() and not (tmp_path / "ck.old").exists()


def test_mismatched_config_is_refused_with_the_difference(tmp_path):
    m = random_model(dtype=torch.float32)
    checkpoint.save(tmp_path / "ck", m)
    with pytest.raises(CheckpointError, match=r"generator.width: checkpoint 16, expected 32"):
        checkpoint.load(tmp_path / "ck", expect=m.cfg.replace(generator={"width": 32}))
    doc = json.loads((tmp_path / "ck" / "config.json").read_text())
    doc["model"]["generator"]["attention_flavour"] = "new"
    (tmp_path / "ck" / "config.json").write_text(json.dumps(doc))
    with pytest.raises(CheckpointError, match="attention_flavour"):
        checkpoint.load(tmp_path / "ck")


def test_weights_that_do_not_fit_are_refused(tmp_path):
    m = random_model(dtype=torch.float32)
    checkpoint.save(tmp_path / "ck", m)
    other = random_model(micro_config(aum="none"), dtype=torch.float32)
    checkpoint.save(tmp_path / "other", other)
    (tmp_path / "ck" / "model.safetensors").write_bytes((tmp_path / "other" / "model.safetensors").read_bytes())
    with pytest.raises(CheckpointError, match="missing.*aum"):
        checkpoint.load(tmp_path / "ck")
    with pytest.raises(CheckpointError, match="not a checkpoint folder"):
        checkpoint.load(tmp_path / "nowhere")
