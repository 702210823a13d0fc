"""Long clips: `Retargeter.stream` retargets in chunks (offline: overlapping smoothing
windows) in memory that does not grow with the clip, equal to the whole-clip solve;
`TrajectoryWriter` writes the trajectory chunk by chunk, the same files as at once."""

import tracemalloc
from pathlib import Path

import numpy as np
import pytest

from marrs.data.clips import load_motion
from retarget.errors import RetargetError
from retarget.quality import QualityAccumulator, evaluate
from retarget.retargeter import RetargetConfig, Retargeter, join
from retarget.robots import load_robot
from retarget.smoothing import smooth_trajectory
from retarget.trajectory import TrajectoryWriter, retarget_to_files, write_trajectory

DEMO = Path(__file__).resolve().parents[1] / "controller" / "data" / "demo_actor.h5"


@pytest.fixture(scope="module")
def op3():
    return load_robot("op3")


def demo_motion(frames: int) -> np.ndarray:
    """The bundled demo actor clips one after the other, repeated to `frames` frames."""
    parts = [load_motion(DEMO, index=i).actor for i in range(4)]
    a = np.concatenate(parts)
    return np.concatenate([a] * (frames // len(a) + 1))[:frames]


def test_offline_chunks_equal_the_whole_clip_solve(op3):
    clip = demo_motion(330)
    rt = Retargeter(op3)
    # the reference: per-frame IK of the whole clip, then one smoothing solve over all of it
    ik = Retargeter(op3, RetargetConfig(filter=None)).run(clip)
    whole = smooth_trajectory(op3, ik, op3.body_map.smoother)
    chunks = list(rt.stream(clip, offline=True, chunk=100, margin=90))
    assert [len(c.q) for c in chunks] == [100, 100, 100, 30]
    got = join(chunks, rt.config.fps, op3.n_joints)
    assert np.abs(got.q - whole.q).max() < 1e-5
    assert np.abs(got.root_pos - whole.root_pos).max() < 1e-6
    np.testing.assert_array_equal(got.targets, ik.targets)
    # and the default chunking is what run() returns
    np.testing.assert_allclose(rt.run(clip, offline=True).q, whole.q, atol=1e-5)


def test_causal_chunks_are_the_frame_by_frame_stream(op3):
    clip = demo_motion(150)
    rt = Retargeter(op3)
    chunks = list(rt.stream(clip, chunk=40))
    assert [len(c.q) for c in chunks] == [40, 40, 40, 30]
    rt.reset()
    steps = np.array([rt.step(x).q for x in clip])
    np.testing.assert_array_equal(join(chunks, 30.0, op3.n_joints).q, steps)
    with pytest.raises(RetargetError, match="chunk >= 1"):
        next(rt.stream(clip, chunk=0))


def _peak_mib(rt, clip) -> float:
    tracemalloc.start()
    try:
        for _ in rt.stream(clip, offline=True, chunk=60, margin=30):
            pass
        return tracemalloc.get_traced_memory()[1] / 2**20
    finally:
        tracemalloc.stop()


def test_memory_does_not_grow_with_the_clip(op3):
    """Four times the clip, the same peak (whole-clip smoothing held per-frame Jacobians
    and Hessians of every frame at once: 6-7 GB for a 55-minute clip)."""
    rt = Retargeter(op3)
    short, long = _peak_mib(rt, demo_motion(240)), _peak_mib(rt, demo_motion(960))
    assert long < 1.1 * short, (short, long)  # whole-clip smoothing: 4x (5 -> 20 MiB)


def test_the_writer_writes_chunk_by_chunk_the_same_files(op3, tmp_path):
    clip = demo_motion(200)
    chunks = list(Retargeter(op3).stream(clip, offline=True, chunk=64))
    write_trajectory(tmp_path / "whole", op3, join(chunks, 30.0, op3.n_joints))
    w = TrajectoryWriter(tmp_path / "chunked", op3, 30.0)
    for i, c in enumerate(chunks):
        w.write(c)
        # each chunk's rows are on disk at once: a crash loses no frame written
        rows = (tmp_path / "chunked.csv").read_text().count("\n") - 1
        assert rows == min(64 * (i + 1), len(clip))
    npz, csv = w.close()
    assert csv.read_text() == (tmp_path / "whole.csv").read_text()
    a, b = np.load(npz), np.load(tmp_path / "whole.npz")
    assert sorted(a.files) == sorted(b.files) == ["fps", "joint_names", "q", "robot", "root_pos", "root_quat"]
    for k in a.files:
        np.testing.assert_array_equal(a[k], b[k])
    assert a["q"].shape == (200, op3.n_joints) and a["q"].dtype == np.float32
    assert not list(tmp_path.glob("*.part"))


def test_quality_over_chunks_is_the_quality_of_the_whole(op3, tmp_path):
    clip = demo_motion(150)
    rt = Retargeter(op3)
    ref = rt.run(clip, offline=True)
    acc = QualityAccumulator(op3, ref.fps)
    for a in range(0, 150, 41):
        acc.add(ref._replace(**{f: getattr(ref, f)[a:a + 41] for f in ("q", "root_pos", "root_quat", "targets")}))
    np.testing.assert_allclose(acc.result(), evaluate(op3, ref), rtol=1e-9)
    calls = []
    got = retarget_to_files(rt, clip, tmp_path / "x", progress=calls.append)
    assert sum(calls) == len(clip)
    np.testing.assert_allclose(got.quality, evaluate(op3, ref), rtol=1e-9)
    np.testing.assert_array_equal(got.traj.q, ref.q)
    assert got.traj.targets.shape == (150, 0, 3)
    assert np.load(got.npz)["q"].shape == (150, op3.n_joints) and got.csv.exists()


def test_the_actor_is_placed_in_chunks_as_at_once(monkeypatch):
    import sim.scene as scene

    poses = demo_motion(100)
    whole = scene.place_actor(poses, 0.6)
    monkeypatch.setattr(scene, "PLACE_CHUNK", 30)
    np.testing.assert_array_equal(scene.place_actor(poses, 0.6), whole)
    assert whole.shape == (100, 55, 3) and scene.place_actor(poses[:0], 0.6).shape == (0, 55, 3)
