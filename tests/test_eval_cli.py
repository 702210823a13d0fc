"""`reactor eval train-evaluator` and `reactor eval --quick` end to end on a tiny slice."""

from __future__ import annotations

import json

import torch
from model_util import random_model, write_tiny_dataset

from controller.cli import main
from marrs.model import checkpoint as model_checkpoint

torch.set_num_threads(1)


def test_train_evaluator_then_quick_eval(tmp_path, capsys):
    write_tiny_dataset(tmp_path / "data", clips=8, frames=40)
    data = str(tmp_path / "data" / "xsub.train.h5")
    ev = tmp_path / "evaluator"
    assert main(["eval", "train-evaluator", "--data", data, "--out", str(ev), "--epochs", "1",
                 "--batch", "4", "--threads", "1"]) == 0
    cfg = json.loads((ev / "config.json").read_text())
    assert cfg["evaluator"]["window"] == 60 and len(cfg["evaluator"]["labels"]) == 4
    assert "per_class" in cfg["meta"]["real_accuracy"]["test"]

    model = tmp_path / "marrs"
    model_checkpoint.save(model, random_model(), {"train": {"steps": 0, "batch": 1, "seed": 0}})
    out = tmp_path / "res"
    assert main(["eval", "--quick", "--data", data, "--evaluator", str(ev), "--rows", "real,nn,mirror",
                 "--model", f"micro={model}", "--model", f"{model}@offline", "--samples", "16",
                 "--out", str(out), "--plots", str(tmp_path / "img")]) == 0
    res = json.loads(out.with_suffix(".json").read_text())
    assert list(res["rows"]) == ["Real", "NN retrieval", "Mirror actor", "micro", "MARRS-micro (offline)"]
    for row in res["rows"].values():
        for split in ("train", "test"):
            s = row["splits"][split]
            assert len(s["fid"]["values"]) == 2 and s["fid"]["mean"] >= -1e-6
            assert 0 <= s["accuracy"]["mean"] <= 1 and "ape_hands" in s
    assert res["rows"]["Real"]["splits"]["test"]["ape_root"]["mean"] == 0.0
    md = out.with_suffix(".md").read_text()
    assert "| Method | FID↓ (train) | Acc.↑ (train)" in md and "| Mirror actor |" in md
    assert (tmp_path / "img" / "eval_accuracy.png").exists()
    from PIL import Image
    summary = Image.open(tmp_path / "img" / "eval_summary.png")  # one bar row per method
    assert summary.height >= 30 + 22 * len(res["rows"])

    other = dict(res, rows={"Other": res["rows"]["Mirror actor"]})
    (tmp_path / "other.json").write_text(json.dumps(other))
    assert main(["eval", "merge", str(out.with_suffix(".json")), str(tmp_path / "other.json"),
                 "--out", str(tmp_path / "merged")]) == 0
    merged = json.loads((tmp_path / "merged.json").read_text())
    assert list(merged["rows"])[-1] == "Other" and len(merged["rows"]) == 6
    other["protocol"] = dict(res["protocol"], samples=999)
    (tmp_path / "bad.json").write_text(json.dumps(other))
    capsys.readouterr()
    assert main(["eval", "merge", str(out.with_suffix(".json")), str(tmp_path / "bad.json")]) == 2
    assert "cannot share a table" in capsys.readouterr().err
    # the same evaluator in another folder (a clone, a worktree) is the same evaluator; a
    # retrained one is not, and neither is one whose weights cannot be found
    import shutil

    assert len(res["evaluator"]["sha256"]) == 16
    copy = tmp_path / "clone" / "evaluator"
    shutil.copytree(ev, copy)
    moved = dict(res, rows={"Other": res["rows"]["Mirror actor"]},
                 evaluator={k: v for k, v in res["evaluator"].items() if k != "sha256"} | {"checkpoint": str(copy)})
    (tmp_path / "moved.json").write_text(json.dumps(moved))
    assert main(["eval", "merge", str(out.with_suffix(".json")), str(tmp_path / "moved.json"),
                 "--out", str(tmp_path / "merged2")]) == 0
    cfg_copy = copy / "config.json"
    cfg_copy.write_text(cfg_copy.read_text().replace('"window": 60', '"window": 61'))
    capsys.readouterr()
    assert main(["eval", "merge", str(out.with_suffix(".json")), str(tmp_path / "moved.json")]) == 2
    assert "scored by different evaluators" in capsys.readouterr().err
    shutil.rmtree(copy)
    assert main(["eval", "merge", str(out.with_suffix(".json")), str(tmp_path / "moved.json")]) == 2
    assert "(weights not found)" in capsys.readouterr().err


def test_eval_reports_unknown_rows(tmp_path, capsys):
    write_tiny_dataset(tmp_path / "data", clips=4, frames=30)
    ev = tmp_path / "ev"
    from marrs.eval import checkpoint
    from marrs.eval.evaluator import Evaluator, EvaluatorConfig

    checkpoint.save(ev, Evaluator(EvaluatorConfig(labels=(49, 50, 51, 52))), {})
    rc = main(["eval", "--quick", "--data", str(tmp_path / "data" / "xsub.train.h5"), "--evaluator", str(ev),
               "--rows", "real,oracle"])
    assert rc == 2
    assert "unknown row(s) ['oracle']; rows are: real, nn, mirror" in capsys.readouterr().err


def test_eval_refuses_data_the_evaluator_was_not_trained_on(tmp_path, capsys):
    write_tiny_dataset(tmp_path / "data", clips=4, frames=30)
    ev = tmp_path / "ev"
    from marrs.eval import checkpoint
    from marrs.eval.evaluator import Evaluator, EvaluatorConfig

    checkpoint.save(ev, Evaluator(EvaluatorConfig(labels=(49, 50, 51, 52))),
                    {"data_fingerprint": "0123456789abcdef", "train_file": "old/xsub.train.h5"})
    rc = main(["eval", "--quick", "--data", str(tmp_path / "data" / "xsub.train.h5"), "--evaluator", str(ev)])
    assert rc == 2
    err = capsys.readouterr().err
    assert "is not the data the evaluator was trained on" in err and "0123456789abcdef" in err


def test_model_spec_sampling_overrides(tmp_path):
    """`--model NAME=PATH,steps=2,temperature=0.5`: the row samples with those options
    (its description says so, and its reactions differ from the checkpoint's defaults);
    a bad key, value or range names the spec and what is valid."""
    import numpy as np
    import pytest

    from marrs.eval.errors import EvalError
    from marrs.eval.methods import methods_for

    model = tmp_path / "marrs"
    model_checkpoint.save(model, random_model(), {"train": {"steps": 0, "batch": 1, "seed": 0}})
    plain, fast = methods_for("none", [f"a={model}", f"b={model},steps=2,temperature=0.5,blend=false"],
                              None, 60, 8)
    assert (fast.name, fast.sampling) == ("b", {"steps": 2, "temperature": 0.5, "blend": False})
    assert fast.describe()["sampling"]["steps"] == 2 and plain.describe()["sampling"]["steps"] != 2

    class W:
        actor = np.random.default_rng(0).normal(0, 0.3, (2, 24, 56, 3)).astype(np.float32)
    W.actor[:, :, 55] = [0.0, 0.9, 0.0]
    a, b = plain.react(W, "test", 0), fast.react(W, "test", 0)
    assert a.shape == b.shape == (2, 24, 56, 3) and not np.allclose(a, b)
    assert np.array_equal(b, fast.react(W, "test", 0))  # deterministic under a seed

    for spec, words in ((f"{model},stepz=2", "'stepz=2' is not KEY=VALUE with KEY one of: method, steps"),
                        (f"{model},steps=two", "steps='two' is not a int"),
                        (f"{model},blend=maybe", "blend='maybe' is not a bool"),
                        (f"{model},steps=0", "sampling.steps 0 must be in 1..")):
        with pytest.raises(EvalError, match=words.replace("(", r"\(").replace(".", r"\.")):
            methods_for("none", [spec], None, 60, 8)
