"""`reactor retarget` and `reactor bench retarget`, driven through their own parsers."""

import argparse
import csv
import json

import numpy as np  # noqa: E402
from _retarget_poses import motion  # noqa: E402

from controller.cli import bench_retarget, retarget  # noqa: E402


def parse(argv):
    p = argparse.ArgumentParser(prog="reactor")
    sub = p.add_subparsers(dest="command")
    retarget.register(sub)
    # The bench group as controller/cli/bench.py builds it, with this module alone.
    bench = sub.add_parser("bench").add_subparsers(dest="bench")
    bench_retarget.register(bench)
    return p.parse_args(argv)


def test_retarget_writes_npz_csv_and_a_video(tmp_path, capsys):
    reactor = motion(12)
    actor = reactor.copy()
    actor[:, 0] = (0, np.pi, 0)
    actor[:, 55, 2] = 1.3
    clip = tmp_path / "wave.npy"
    np.save(clip, np.concatenate([actor, reactor], axis=-1).astype(np.float32))
    args = parse(["retarget", str(clip), "--robot", "op3", "--out", str(tmp_path / "out"),
                  "--width", "160", "--height", "120"])
    assert args.func(args) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["quality"]["limit_violations"] == 0
    assert summary["smoothing"] == "offline"  # a clip is retargeted as a whole
    assert summary["collision_avoidance"] is False  # the OP3's default
    data = np.load(summary["npz"])
    assert data["q"].shape == (12, 20)
    assert list(data["joint_names"])[0] == "r_sho_pitch"
    with open(summary["csv"]) as f:
        rows = list(csv.reader(f))
    assert rows[0][:2] == ["time", "r_sho_pitch"] and len(rows) == 13
    assert (tmp_path / "out" / "wave.op3.mp4").stat().st_size > 1000


def test_retarget_causal_is_the_streaming_path(tmp_path, capsys):
    clip = tmp_path / "reach.npy"
    np.save(clip, motion(10).astype(np.float32))
    out = {}
    for flag in ("--causal", "--no-filter", None):
        argv = ["retarget", str(clip), "--robot", "humanoid", "--out", str(tmp_path / "o"),
                "--no-video", *([flag] if flag else [])]
        args = parse(argv)
        assert args.func(args) == 0
        summary = json.loads(capsys.readouterr().out)
        out[summary["smoothing"]] = np.load(summary["npz"])["q"]
        assert summary["collision_avoidance"] is True  # the humanoid's default
        assert summary["quality"]["limit_violations"] == 0
    assert set(out) == {"causal", "none", "offline"}
    assert not np.allclose(out["causal"], out["offline"])


def test_bench_retarget_prints_timing_and_quality(capsys):
    args = parse(["bench", "retarget", "--robots", "op3", "--timing-frames", "20",
                  "--repeats", "2", "--sim-seconds", "0.5", "--all-cores"])
    assert args.func(args) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["hardware"]["cpu"] and report["hardware"]["threads"] == 1
    op3 = report["robots"]["op3"]
    ik = op3["timing"]["ik"]
    assert len(ik["runs"]) == 2 and ik["median"]["ik_ms_p50"] > 0
    assert ik["quietest"]["cpu_ms_p50"] > 0
    assert op3["quality"]["limit_violations"] == 0
    assert op3["quality_noisy"]["noise_rad"] == 0.02
    assert op3["quality_noisy"]["jitter_ratio"] > 2  # the filter removes input noise
    modes = op3["quality_noisy"]["modes"]
    assert modes["offline"]["jitter_ratio"] > 2 and modes["causal"]["jitter_ratio"] > 2
    assert modes["offline"]["keypoint_error_vs_clean_change"] < 0.1
    assert {"jitter_ratio", "keypoint_error_change", "jitter_ratio_body"} <= set(
        op3["quality"]["modes"]["offline"])
    assert op3["timing"]["offline_smoother"]["cpu_ms_per_frame"] > 0
    assert op3["sim"]["pinned"]["realtime_factor"] > 0
    sc = op3["quality"]["per_clip"]  # every clip played in the pinned simulation
    assert set(sc) == {"causal", "offline"}
    assert sc["offline"]["ticks"] > 0 and sc["offline"]["self_collision_ticks"] == 0
    assert sc["offline"]["simulated_clips"] == 1 and sc["offline"]["frames"] == 300
    assert sc["offline"]["commanded_self_collision_frames"] == 0
    assert op3["quality"]["ik_frames_per_cpu_s"] > 0


def test_retarget_and_bench_take_robot_names_and_refuse_unknown_ones(tmp_path, capsys):
    """--robot on retarget and bench retarget; an unknown one lists the valid ones (exit 2
    through the reactor command, no traceback)."""
    from controller.cli import main

    clip = tmp_path / "m.npy"
    np.save(clip, motion(4).astype(np.float32))
    assert parse(["bench", "retarget", "--robot", "g1", "t1"]).robots == ["g1", "t1"]
    assert main(["retarget", str(clip), "--robot", "nao", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "unknown robot 'nao'" in err
    for name in ("op3", "g1", "h1", "t1", "humanoid", ".xml with its body map"):
        assert name in err


def test_bench_quality_takes_every_mode_from_one_ik_pass_and_any_number_of_workers():
    """The causal trajectory the bench derives from the unfiltered IK is exactly the
    streaming path's (`run(clip)`), the offline one `run(clip, offline=True)`'s; and the
    figures do not depend on how many processes share the clips."""
    from retarget.bench import clip_trajectories, quality
    from retarget.retargeter import RetargetConfig, Retargeter
    from retarget.robots import load_robot

    robot = load_robot("op3")
    clip = motion(24)
    trajs, cpu = clip_trajectories(Retargeter(robot), Retargeter(robot, RetargetConfig(method="direct")),
                                   clip, None)
    ref = Retargeter(robot)
    for mode, want in (("causal", ref.run(clip)), ("offline", ref.run(clip, offline=True))):
        np.testing.assert_array_equal(trajs[mode].q, want.q)
        np.testing.assert_array_equal(trajs[mode].root_quat, want.root_quat)
    assert cpu > 0
    clips = [(f"c{i}", motion(12 + 4 * i), None) for i in range(3)]
    one, two = quality(robot, clips, noise=0.02), quality(robot, clips, noise=0.02, workers=2)
    assert two["workers"] == 2
    for k in ("keypoint_error", "jitter_ratio", "limit_violations", "frames"):
        assert one[k] == two[k]
