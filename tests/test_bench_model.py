"""`reactor bench model` prints its figures as JSON, wall and CPU time side by side."""

import json

from controller.cli import main


def test_bench_model_reports_wall_and_cpu_time_per_token(capsys):
    assert main(["bench", "model", "--sizes", "nano", "--threads", "1", "--tokens", "6", "--runs", "1",
                 "--repeats", "1", "--batches", "1", "--frames", "8"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["threads"] == 1 and out["matmul_gflops"] > 0 and out["matmul_gflops_cpu"] > 0
    r = out["results"][0]
    wall, cpu = r["stream_token_ms"], r["stream_token_cpu_ms"]
    # a thread's CPU time never exceeds the wall time it ran in (two clocks: 20 us slack)
    assert 0 < cpu["p50"] <= wall["p50"] + 0.02 and 0 < cpu["p99"] <= wall["p99"] + 0.02
    assert r["stream_runs"][0]["token_cpu_p50"] == cpu["p50"]
    assert r["flops_per_token"] > 0 and r["torch_calls_per_token"] > 100 and 0 < r["matmul_fraction_cpu"] < 1
    assert r["offline"]["batch_1"]["clip_ms_p50"] > 0
    assert 0 < r["offline"]["batch_1"]["clip_cpu_ms_p50"] <= r["offline"]["batch_1"]["clip_ms_p50"] + 0.02
    assert r["captured"] and r["graph_ops_per_token"] > 100  # the streams ran the captured step


def test_bench_model_eager_streams_without_the_captured_step(capsys):
    assert main(["bench", "model", "--sizes", "nano", "--threads", "1", "--tokens", "4", "--runs", "1",
                 "--repeats", "1", "--batches", "1", "--frames", "8", "--eager"]) == 0
    r = json.loads(capsys.readouterr().out)["results"][0]
    assert r["captured"] is False and r["graph_ops_per_token"] is None and r["flops_per_token"] > 0


def test_bench_model_times_a_checkpoint_with_sampling_overrides(tmp_path, capsys):
    """`--model PATH,steps=2`: the checkpoint sampled with 2 steps (fewer FLOPs than its
    config's 10); a bad option names itself and the valid keys."""
    from model_util import random_model

    from marrs.model import checkpoint

    checkpoint.save(tmp_path / "m", random_model(), {})
    specs = [f"{tmp_path / 'm'},steps=10", f"{tmp_path / 'm'},steps=2"]
    assert main(["bench", "model", "--model", specs[0], "--model", specs[1], "--threads", "1",
                 "--tokens", "4", "--runs", "1", "--repeats", "1", "--batches", "1", "--frames", "8"]) == 0
    out = json.loads(capsys.readouterr().out)
    ten, two = out["results"]
    assert (ten["sampling"]["steps"], two["sampling"]["steps"]) == (10, 2)
    assert two["flops_per_token"] < ten["flops_per_token"]
    # the interleaved streams: each model's tokens timed beside the other's, ratios to the first
    rows = out["paired"]["rows"]
    assert [r["model"] for r in rows] == specs and all(r["tokens"] == 4 for r in rows)
    assert rows[0]["ratio_to_first"]["token_cpu_ms_p50"] == 1.0
    assert rows[1]["ratio_to_first"]["token_cpu_ms_p50"] == round(
        rows[1]["token_cpu_ms"]["p50"] / rows[0]["token_cpu_ms"]["p50"], 3)
    assert main(["bench", "model", "--model", f"{tmp_path / 'm'},speed=2"]) == 2
    assert "'speed=2' is not KEY=VALUE with KEY one of: method, steps" in capsys.readouterr().err
