"""Rotation conversions: round trips as property tests, safe near 0 and pi, torch twins."""

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from marrs import rotations as R
from marrs import rotations_torch as RT

unit = st.tuples(*[st.floats(-1, 1)] * 3).filter(lambda v: np.linalg.norm(v) > 1e-3)
angle = st.one_of(st.floats(0, np.pi), st.sampled_from([0.0, 1e-12, 1e-7, np.pi - 1e-9, np.pi]))


def _aa(axis, a):
    v = np.asarray(axis, dtype=np.float64)
    return v / np.linalg.norm(v) * a


def _is_rotation(m):
    return np.allclose(m @ np.swapaxes(m, -1, -2), np.eye(3), atol=1e-9) and np.allclose(np.linalg.det(m), 1)


@settings(max_examples=300, deadline=None)
@given(unit, angle)
def test_axis_angle_matrix_round_trip(axis, a):
    aa = _aa(axis, a)
    m = R.axis_angle_to_matrix(aa)
    assert _is_rotation(m)
    back = R.matrix_to_axis_angle(m)
    assert np.all(np.isfinite(back))
    assert np.linalg.norm(back) <= np.pi + 1e-9
    np.testing.assert_allclose(R.axis_angle_to_matrix(back), m, atol=1e-9)


@settings(max_examples=200, deadline=None)
@given(unit, angle)
def test_quaternion_and_6d_round_trips(axis, a):
    aa = _aa(axis, a)
    m = R.axis_angle_to_matrix(aa)
    q = R.axis_angle_to_quaternion(aa)
    assert q[0] >= 0 and np.isclose(np.linalg.norm(q), 1)
    np.testing.assert_allclose(R.quaternion_to_matrix(q), m, atol=1e-9)
    np.testing.assert_allclose(R.quaternion_to_matrix(R.matrix_to_quaternion(m)), m, atol=1e-9)
    np.testing.assert_allclose(R.axis_angle_to_matrix(R.quaternion_to_axis_angle(q)), m, atol=1e-9)
    np.testing.assert_allclose(R.sixd_to_matrix(R.matrix_to_6d(m)), m, atol=1e-12)


def test_vectorised_over_leading_shapes():
    aa = np.random.default_rng(0).normal(size=(4, 5, 3))
    m = R.axis_angle_to_matrix(aa)
    assert m.shape == (4, 5, 3, 3)
    assert R.matrix_to_axis_angle(m).shape == (4, 5, 3)
    assert R.matrix_to_6d(m).shape == (4, 5, 6)
    assert R.matrix_to_quaternion(m).shape == (4, 5, 4)


def test_small_angles_keep_precision():
    aa = np.array([1e-9, -2e-9, 3e-9])
    np.testing.assert_allclose(R.matrix_to_axis_angle(R.axis_angle_to_matrix(aa)), aa, rtol=1e-6)


def test_half_turns_are_exact():
    for axis in np.eye(3):
        m = R.axis_angle_to_matrix(axis * np.pi)
        back = R.matrix_to_axis_angle(m)
        assert np.isclose(np.linalg.norm(back), np.pi)
        assert np.isclose(abs(back @ axis), np.pi)


def test_6d_of_noisy_values_projects_to_a_rotation():
    d6 = np.random.default_rng(1).normal(size=(100, 6))
    m = R.sixd_to_matrix(d6)
    assert _is_rotation(m)


def test_coordinate_axis_rotations_match_rodrigues():
    a = np.linspace(-3, 3, 7)
    for k, f in enumerate((R.rot_x, R.rot_y, R.rot_z)):
        v = np.zeros((7, 3))
        v[:, k] = a
        np.testing.assert_allclose(f(a), R.axis_angle_to_matrix(v), atol=1e-12)


@pytest.mark.parametrize("scale", [1e-8, 1.0, np.pi - 1e-6])
def test_torch_twins_match_numpy(scale):
    rng = np.random.default_rng(2)
    aa = rng.normal(size=(50, 3))
    aa = aa / np.linalg.norm(aa, axis=-1, keepdims=True) * scale
    m = R.axis_angle_to_matrix(aa)
    mt = RT.axis_angle_to_matrix(torch.tensor(aa))
    np.testing.assert_allclose(mt.numpy(), m, atol=1e-10)
    np.testing.assert_allclose(RT.matrix_to_6d(mt).numpy(), R.matrix_to_6d(m), atol=1e-10)
    d6 = rng.normal(size=(50, 6))
    np.testing.assert_allclose(RT.sixd_to_matrix(torch.tensor(d6)).numpy(), R.sixd_to_matrix(d6), atol=1e-10)


@pytest.mark.parametrize("scale", [0.0, 1e-9, 1e-8, 1.0, np.pi - 1e-6, np.pi])
def test_torch_axis_angle_and_6d_conversions_match_numpy(scale):
    """The model's pose <-> feature conversions run on these twins (streams and whole
    clips alike); they must give numpy's answer, at 0 and at half turns too."""
    rng = np.random.default_rng(3)
    aa = rng.normal(size=(4, 60, 3))
    aa = aa / np.linalg.norm(aa, axis=-1, keepdims=True) * scale
    aa[0, :3] = [[np.pi, 0, 0], [0, np.pi, 0], [0, 0, -np.pi]]  # Shepperd picks x, y, z
    m = R.axis_angle_to_matrix(aa)
    np.testing.assert_allclose(RT.axis_angle_to_6d(torch.tensor(aa)).numpy(), R.axis_angle_to_6d(aa), atol=1e-12)
    np.testing.assert_allclose(RT.matrix_to_quaternion(torch.tensor(m)).numpy(), R.matrix_to_quaternion(m),
                               atol=1e-12)
    d6 = R.matrix_to_6d(m) + rng.normal(size=(4, 60, 6)) * 0.05  # model output: not orthonormal
    np.testing.assert_allclose(RT.sixd_to_axis_angle(torch.tensor(d6)).numpy(), R.sixd_to_axis_angle(d6),
                               atol=1e-10)
    q = R.axis_angle_to_quaternion(aa)
    np.testing.assert_allclose(RT.quaternion_to_axis_angle(torch.tensor(q)).numpy(), R.quaternion_to_axis_angle(q),
                               atol=1e-12)
