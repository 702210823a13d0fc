"""The one clip loader every command reads through, and the one skeleton finder."""

import numpy as np
import pytest

from marrs.data.clips import ClipSkeletons, load_motion
from marrs.data.regennet import list_keys, read_clip
from marrs.errors import DataError

DEMO = "controller/data/demo_actor.h5"


def test_hdf5_by_key_and_by_index():
    keys = list_keys(DEMO)
    m = load_motion(DEMO, index=1)
    assert m.name == keys[1] and m.actor.shape[1:] == (56, 3) and m.reactor.shape == m.actor.shape
    assert np.array_equal(load_motion(DEMO, keys[1]).actor, read_clip(DEMO, keys[1]).actor)
    with pytest.raises(DataError, match=rf"clip index 7 out of range; the file has {len(keys)} clips"):
        load_motion(DEMO, index=7)


def test_arrays_of_one_or_two_persons(tmp_path):
    clip = read_clip(DEMO, list_keys(DEMO)[0]).stacked()
    np.save(tmp_path / "two.npy", clip)
    np.save(tmp_path / "one.npy", clip[..., 3:6])
    np.savez(tmp_path / "two.npz", actor=clip)
    two, one, npz = (load_motion(tmp_path / n) for n in ("two.npy", "one.npy", "two.npz"))
    assert np.array_equal(two.actor, clip[..., 0:3]) and np.array_equal(two.reactor, clip[..., 3:6])
    assert one.reactor is None and np.array_equal(one.actor, clip[..., 3:6]) and one.name == "one"
    assert np.array_equal(npz.actor, two.actor) and npz.actor.dtype == np.float32


def _still(frames: int, channels: int = 6) -> np.ndarray:
    return np.zeros((frames, 56, channels), np.float32)


def _with(a, index, value):
    a = a.copy()
    a[index] = value
    return a


@pytest.mark.parametrize(
    ("array", "msg"),
    [
        (_still(10)[:, :55], r"shape \(10, 55, 6\); expected \[T, 56, 3\] \(one person"),
        (np.zeros((10, 56, 4), np.float32), r"shape \(10, 56, 4\)"),
        (_still(0), r"0 frame\(s\); at least 1 needed"),
        (np.full((4, 56, 3), np.nan, np.float32), "non-finite value at frame 0"),
        (_with(_still(4, 3), (2, 55, 0), 1e6), "person root at frame 2 is 1e\\+06 m from the origin"),
        (_with(_still(4), (1, 3, 4), 9.0), "reactor frame 1, row 3 rotates 9 rad"),
        (np.array([["x"] * 6] * 56 * 4).reshape(4, 56, 6), "dtype <U1; expected float32"),
    ],
)
def test_bad_arrays_name_the_file_and_what_was_expected(tmp_path, array, msg):
    path = tmp_path / "bad.npy"
    np.save(path, array)
    with pytest.raises(DataError, match=msg) as e:
        load_motion(path)
    assert str(path) in str(e.value)


def test_bad_files(tmp_path):
    (tmp_path / "cut.npy").write_bytes(np.lib.format.magic(1, 0) + b"\x10\x00{'descr'")
    with pytest.raises(DataError, match="cut.npy: not a readable NumPy file"):
        load_motion(tmp_path / "cut.npy")
    with pytest.raises(DataError, match=r"unknown clip format '\.csv'"):
        load_motion(tmp_path / "x.csv")
    with pytest.raises(DataError, match="no such file"):
        load_motion(tmp_path / "missing.h5")


def test_skeletons_embedded_in_the_demo_clip_and_absent_elsewhere(tmp_path):
    key = list_keys(DEMO)[0]
    actor, reactor = ClipSkeletons(DEMO)(key)
    assert actor is not None and reactor is not None and actor.offsets.shape == reactor.offsets.shape
    assert ClipSkeletons(DEMO)("no-such-key") == (None, None)
    np.save(tmp_path / "a.npy", np.zeros((4, 56, 6), np.float32))
    assert ClipSkeletons(tmp_path / "a.npy")("a") == (None, None)


def test_the_evaluation_finds_skeletons_with_the_one_finder_and_records_the_same_source(tmp_path):
    """marrs/eval/protocol.py's FK offsets: the manifest's subjects for every clip of both
    splits, the default body where a file knows none; the string results files carry
    ("skeletons") is unchanged: "subjects of manifest.json" / "default skeleton"."""
    from marrs.data.regennet import read_clips
    from marrs.eval.protocol import Skeletons
    from marrs.skeleton import Skeleton
    from marrs.synth.dataset import load_manifest, subject_skeletons, synthesize

    synthesize(tmp_path, train=4, test=2, seed=3, workers=1, progress=False)
    manifest = load_manifest(tmp_path)
    for split in ("train", "test"):
        path = tmp_path / f"xsub.{split}.h5"
        skel = Skeletons(path)
        assert skel.source == "subjects of manifest.json"
        keys = [c.key for c in read_clips(path)]
        a_off, r_off = skel.offsets(keys)
        for k, a, r in zip(keys, a_off, r_off, strict=True):
            sa, sr = subject_skeletons(manifest, k)
            np.testing.assert_array_equal(a, sa.offsets)
            np.testing.assert_array_equal(r, sr.offsets)
    (tmp_path / "manifest.json").unlink()
    skel = Skeletons(tmp_path / "xsub.train.h5")
    assert skel.source == "default skeleton"
    a_off, r_off = skel.offsets(keys[:1])
    np.testing.assert_array_equal(a_off[0], Skeleton.default().offsets)
    np.testing.assert_array_equal(r_off[0], Skeleton.default().offsets)
