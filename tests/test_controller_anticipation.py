"""The loop takes its lag from the model: an anticipating model's reactor frame k is
commanded at the tick actor frame k arrives, a same-time model's r - 1 frames later."""

from __future__ import annotations

import json

from model_util import micro_config, random_model


def session(tmp_path, clip, condition):
    import torch

    from controller import session_options as so
    from controller.session import run_session

    torch.set_num_threads(1)
    model = random_model(micro_config(condition=condition), dtype=torch.float32)
    o = so.SessionOptions(so.SourceOptions(clip), robot="op3", model=so.ModelOptions(worker=False), sinks=so.SinkOptions(sim_mode="pinned"),
                       outputs=so.OutputOptions(record=str(tmp_path / f"{condition}.jsonl"),
                                             video=so.VideoOptions(width=160, height=120, every=4, fast=True)),
                       run=so.RunOptions(virtual_time=True))
    rep, _ = run_session(o, given=(model, False))
    # a loaded machine holds late frames (fewer commands): the wait for frames is what counts
    assert rep["stopped_by"] == "end of stream" and rep["commands"] >= 20
    lines = [json.loads(x) for x in (tmp_path / f"{condition}.jsonl").read_text().splitlines()]
    rep["latency_min_ms"] = 1e3 * min(x["latency"] for x in lines
                                      if x["kind"] == "command" and x["latency"] is not None)
    return rep


def test_commands_wait_only_as_long_as_the_model_needs(tmp_path, clip):
    """Virtual time: waits for frames count at 30 Hz, the work at its real (machine-load
    dependent) duration; the difference is the 3 frames of lag. Compared on each run's
    quickest command: the work of a median command grows with the load of the moment."""
    same, past = (session(tmp_path, clip, c) for c in ("same", "past"))
    assert same["latency_ms"]["p50"] >= 99.0  # sent when actor frame k + 3 arrived
    assert same["latency_min_ms"] >= 99.0 and same["latency_min_ms"] - past["latency_min_ms"] > 80.0
    assert past["latency_target_ms"] < 60 < 150 < same["latency_target_ms"]
