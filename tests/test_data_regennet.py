"""The ReGenNet HDF5 layer against files written by hand in the real layout, labels,
the pairing rule, windows, the feature conversion and statistics, and bad input."""

import h5py
import numpy as np
import pytest

from marrs.data.features import BODY_DIM, HANDS_DIM, clip_features, from_features, to_features
from marrs.data.labels import key_style, label_name, parse_label
from marrs.data.labels import test_path as paired_test_file
from marrs.data.regennet import iter_clips, list_keys, read_clip, read_clips, write_clips
from marrs.data.stats import FeatureStats, compute_stats
from marrs.data.window import WINDOW, crop_or_pad
from marrs.errors import DataError
from marrs.rotations import axis_angle_to_matrix


def _clip(t, seed=0):
    rng = np.random.default_rng(seed)
    a = rng.normal(scale=0.4, size=(t, 56, 6)).astype(np.float32)
    a[:, 55, :3] += [0.0, 0.9, 0.0]
    a[:, 55, 3:] += [0.0, 0.9, 1.0]
    return a


@pytest.fixture
def handmade(tmp_path):
    """A file as ReGenNet's loader expects it, written with plain h5py."""
    path = tmp_path / "xsub.train.h5"
    with h5py.File(path, "w") as f:
        f["S001C001P001R001A058"] = _clip(80, 1)
        f["S002C001P003R002A120"] = _clip(45, 2)
    with h5py.File(tmp_path / "xsub.test.h5", "w") as f:
        f["S003C001P002R001A050"] = _clip(60, 3)
    return path


def test_read_handmade_file(handmade):
    assert list_keys(handmade) == ["S001C001P001R001A058", "S002C001P003R002A120"]
    c = read_clip(handmade, "S001C001P001R001A058")
    raw = _clip(80, 1)
    np.testing.assert_array_equal(c.actor, raw[..., :3])
    np.testing.assert_array_equal(c.reactor, raw[..., 3:])
    assert c.label == 57 and c.frames == 80 and c.actor.dtype == np.float32
    assert [x.label for x in read_clips(handmade)] == [57, 119]


def test_write_read_round_trip(tmp_path):
    clips = {"S001C001P001R001A055": _clip(30, 4), "s02_Hug_4": _clip(12, 5)}
    path = write_clips(tmp_path / "out.h5", clips)
    assert not (tmp_path / "out.h5.partial").exists()
    for c in iter_clips(path):
        np.testing.assert_array_equal(c.stacked(), clips[c.key])
    with h5py.File(path) as f:  # plain readers see exactly [T, 56, 6] float32 keys
        assert f["s02_Hug_4"].shape == (12, 56, 6) and f["s02_Hug_4"].dtype == np.float32


def test_labels_of_both_key_styles():
    assert parse_label("S001C001P001R001A058") == 57
    assert parse_label("S017C003P020R002A120") == 119
    assert key_style("S001C001P001R001A058") == "ntu"
    assert parse_label("s03_Handshake_1") == 1 and key_style("s03_Handshake_1") == "chi3d"
    assert parse_label("s02_Grab_0") == 0
    assert label_name(57, "ntu") == "handshaking" and label_name(4, "chi3d") == "Hug"
    with pytest.raises(DataError, match="has no label"):
        parse_label("clip_without_label")
    with pytest.raises(DataError, match=r"^x.h5: clip key 'clip' has no label: expected an NTU key"):
        parse_label("clip", "x.h5")


def test_pairing_rule(tmp_path):
    assert paired_test_file("/d/xsub.train.h5").name == "xsub.test.h5"
    assert paired_test_file("chi3d_smplx_train.h5").name == "chi3d_smplx_test.h5"
    with pytest.raises(DataError, match="must contain 'train'"):
        paired_test_file("clips.h5")


def test_crop_and_pad():
    x = np.arange(100)[:, None]
    assert WINDOW == {"ntu": 60, "chi3d": 150}
    np.testing.assert_array_equal(crop_or_pad(x, 60, start=10)[:, 0], np.arange(10, 70))
    rng = np.random.default_rng(0)
    starts = {int(crop_or_pad(x, 60, rng)[0, 0]) for _ in range(200)}
    assert min(starts) >= 0 and max(starts) <= 40 and len(starts) > 20  # random consecutive crops
    short = crop_or_pad(x[:45], 60)
    assert short.shape == (60, 1)
    np.testing.assert_array_equal(short[:45, 0], np.arange(45))
    assert np.all(short[45:, 0] == 44)  # padded by repeating the last frame
    with pytest.raises(ValueError, match="out of range"):
        crop_or_pad(x, 60, start=41)


def test_features_and_their_exact_inverse():
    raw = _clip(20, 6)
    actor, reactor = raw[..., :3], raw[..., 3:]
    fa, fr, anchor = clip_features(actor, reactor)
    assert fa.body.shape == (20, BODY_DIM) and fa.hands.shape == (20, HANDS_DIM)
    np.testing.assert_allclose(fa.body[0, -3:], 0.0, atol=1e-6)  # relative to actor frame 0
    np.testing.assert_allclose(fr.body[:, -3:], reactor[:, 55] - actor[0, 55], atol=1e-5)
    back = from_features(fr.body, fr.hands, anchor)
    np.testing.assert_allclose(back[:, 55], reactor[:, 55], atol=1e-5)
    np.testing.assert_allclose(axis_angle_to_matrix(back[:, :55]), axis_angle_to_matrix(reactor[:, :55]), atol=1e-5)
    again = to_features(back, anchor)
    np.testing.assert_allclose(again.body, fr.body, atol=1e-5)
    np.testing.assert_allclose(again.hands, fr.hands, atol=1e-5)
    with pytest.raises(ValueError, match="must end in"):
        from_features(fr.body[:, :-1], fr.hands, anchor)


def test_stats_saved_and_loaded(handmade, tmp_path):
    s = compute_stats(handmade)
    path = s.save(tmp_path / "feature_stats.npz")
    s2 = FeatureStats.load(path)
    for u in ("body", "hands"):
        np.testing.assert_array_equal(s.mean[u], s2.mean[u])
        assert np.all(s2.std[u] >= 1e-2)
    fa, _, _ = clip_features(*(lambda c: (c.actor, c.reactor))(read_clip(handmade, "S001C001P001R001A058")))
    z = s2.normalise("body", fa.body)
    np.testing.assert_allclose(s2.denormalise("body", z), fa.body, atol=1e-5)
    with pytest.raises(DataError, match="make them with"):
        FeatureStats.load(tmp_path / "missing.npz")


def test_bad_input_names_file_key_and_expectation(tmp_path):
    path = tmp_path / "bad.h5"
    with h5py.File(path, "w") as f:
        f["S001C001P001R001A058"] = np.zeros((10, 55, 6), np.float32)
        nan = np.zeros((10, 56, 6), np.float32)
        nan[3, 7, 2] = np.nan
        f["S001C001P001R002A058"] = nan
    with pytest.raises(DataError, match=r"bad.h5: clip 'S001C001P001R001A058' has shape \(10, 55, 6\); expected \[T, 56, 6\]"):
        read_clip(path, "S001C001P001R001A058")
    with pytest.raises(DataError, match="non-finite value at frame 3, row 7, channel 2"):
        read_clip(path, "S001C001P001R002A058")
    with pytest.raises(DataError, match="no clip 'nope'"):
        read_clip(path, "nope")
    with pytest.raises(DataError, match="no such file"):
        read_clip(tmp_path / "absent.h5", "x")
    with pytest.raises(DataError, match="non-finite"):
        write_clips(tmp_path / "w.h5", {"S001C001P001R001A058": np.full((4, 56, 6), np.inf, np.float32)})


def test_truncated_file_is_reported(handmade, tmp_path):
    data = handmade.read_bytes()
    cut = tmp_path / "cut.h5"
    cut.write_bytes(data[: len(data) // 2])
    with pytest.raises(DataError, match="cut.h5: not a readable HDF5 file|cut.h5: clip .* cannot be read"):
        read_clips(cut)
