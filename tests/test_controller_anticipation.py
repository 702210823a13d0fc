"""The loop takes its lag from the model: an anticipating model's reactor frame k is
commanded at the tick actor frame k arrives, a same-time model's r - 1 frames later."""

from __future__ import annotations

import os

import numpy as np
import pytest

os.environ.setdefault("MUJOCO_GL", "egl")

from model_util import micro_config, random_model  # noqa: E402

from controller.sources.replay import load_actor  # noqa: E402

CLIP = "controller/data/demo_actor.h5"
KEY = "S001C001P005R019A058"


@pytest.fixture(scope="module")
def clip(tmp_path_factory):
    actor, _ = load_actor(CLIP, [KEY])
    p = tmp_path_factory.mktemp("clip") / "actor.npz"
    np.savez(p, actor=actor[:60])
    return str(p)


@pytest.mark.parametrize("condition", ["same", "past"])
def test_commands_wait_only_as_long_as_the_model_needs(tmp_path, clip, condition):
    import torch

    from controller.session import SessionOptions, run_session

    torch.set_num_threads(1)
    model = random_model(micro_config(condition=condition), dtype=torch.float32)
    o = SessionOptions(source=clip, model_obj=model, model_trained=False, robot="op3", fast=True,
                       record=str(tmp_path / "s.jsonl"), width=160, height=120, video_every=4,
                       video_fast=True, model_process=False)
    rep, _ = run_session(o)
    lat = rep["latency_ms"]
    assert rep["stopped_by"] == "end of stream" and rep["commands"] >= 56
    if condition == "past":  # virtual time: the latency is the work of one tick, no frame waits
        assert lat["p50"] < 33.3 and rep["latency_target_ms"] < 60
    else:  # sent when actor frame k + 3 arrived: 3 frames at 30 Hz
        assert lat["p50"] >= 99.0 and rep["latency_target_ms"] > 150
