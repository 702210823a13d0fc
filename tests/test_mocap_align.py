"""The camera fit's small-array helpers (marrs.mocap.align), written in few numpy calls,
against straightforward references: one vector or matrix at a time, numpy's own
routines, marrs.rotations."""

import numpy as np
import pytest

from marrs.mocap.align import axis_angles, cross, frames, smallest_rotations, solve3, triad
from marrs.rotations import axis_angle_to_matrix, matrix_to_axis_angle


def _reference_smallest(a, b):
    """Rodrigues' formula for one pair: the turn about a x b by the angle between them."""
    a, b = a / np.linalg.norm(a), b / np.linalg.norm(b)
    axis = np.cross(a, b)
    s = np.linalg.norm(axis)
    angle = np.arctan2(s, a @ b)
    if s < 1e-15:
        return np.eye(3)
    return axis_angle_to_matrix(axis / s * angle)


def test_cross_is_numpys_over_any_axis():
    rng = np.random.default_rng(0)
    a, b = rng.normal(size=(5, 4, 3)), rng.normal(size=(5, 4, 3))
    np.testing.assert_allclose(cross(a, b), np.cross(a, b), atol=1e-15)
    at, bt = a.swapaxes(-1, -2), b.swapaxes(-1, -2)
    np.testing.assert_allclose(cross(at, bt, axis=-2), np.cross(a, b).swapaxes(-1, -2), atol=1e-15)


def test_smallest_rotations_equal_rodrigues_one_pair_at_a_time():
    rng = np.random.default_rng(1)
    a = rng.normal(size=(200, 3)) * rng.uniform(0.01, 3.0, (200, 1))  # any lengths
    b = rng.normal(size=(200, 3)) * rng.uniform(0.01, 3.0, (200, 1))
    b[:20] = a[:20] * 2.0 + rng.normal(0.0, 1e-7, (20, 3))  # nearly parallel
    b[20:40] = -a[20:40] + rng.normal(0.0, 1e-3, (20, 3))  # nearly opposite
    r = smallest_rotations(a, b)
    want = np.stack([_reference_smallest(x, y) for x, y in zip(a, b, strict=True)])
    np.testing.assert_allclose(r[40:], want[40:], atol=1e-12)
    np.testing.assert_allclose(r[:40], want[:40], atol=1e-8)  # near 0 and half a turn: ill-conditioned
    # a onto b's direction, and a rotation
    np.testing.assert_allclose(np.einsum("nij,nj->ni", r, a / np.linalg.norm(a, axis=1, keepdims=True)),
                               b / np.linalg.norm(b, axis=1, keepdims=True), atol=1e-9)
    eye = np.broadcast_to(np.eye(3), r.shape)
    np.testing.assert_allclose((r @ r.swapaxes(1, 2))[40:], eye[40:], atol=1e-12)
    np.testing.assert_allclose((r @ r.swapaxes(1, 2))[:40], eye[:40], atol=1e-8)


def test_smallest_rotations_of_opposite_directions_are_half_turns():
    a = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 2.0], [0.3, -0.4, 0.5]])
    r = smallest_rotations(a, -a)
    np.testing.assert_allclose(np.einsum("nij,nj->ni", r, a), -a, atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(r), 1.0, atol=1e-12)


def test_frames_and_triad():
    rng = np.random.default_rng(2)
    f, s = rng.normal(size=(50, 3)), rng.normal(size=(50, 3))
    m = frames(f, s)
    np.testing.assert_allclose(m.swapaxes(1, 2) @ m, np.broadcast_to(np.eye(3), m.shape), atol=1e-12)
    np.testing.assert_allclose(m[:, :, 0], f / np.linalg.norm(f, axis=1, keepdims=True), atol=1e-12)
    assert (np.einsum("ni,ni->n", m[:, :, 1], s) > 0).all()  # the second on the side of `second`
    turn = axis_angle_to_matrix(rng.normal(size=(50, 3)))
    np.testing.assert_allclose(triad(f, s, np.einsum("nij,nj->ni", turn, f), np.einsum("nij,nj->ni", turn, s)),
                               turn, atol=1e-10)


@pytest.mark.parametrize("angle", [0.0, 1e-9, 1e-4, 0.5, 2.0, 2.6, 2.62, 3.0, np.pi - 1e-7, np.pi])
def test_axis_angles_equal_the_quaternion_path(angle):
    rng = np.random.default_rng(3)
    axis = rng.normal(size=(64, 3))
    aa = axis / np.linalg.norm(axis, axis=1, keepdims=True) * angle
    m = axis_angle_to_matrix(aa)
    got, want = axis_angles(m), matrix_to_axis_angle(m)
    np.testing.assert_allclose(got, want, atol=1e-9)
    np.testing.assert_allclose(axis_angle_to_matrix(got), m, atol=1e-9)


def test_axis_angles_keep_leading_shapes():
    m = axis_angle_to_matrix(np.random.default_rng(4).normal(size=(2, 5, 3)))
    assert axis_angles(m).shape == (2, 5, 3)
    np.testing.assert_allclose(axis_angles(m), matrix_to_axis_angle(m), atol=1e-9)


def test_solve3_is_numpys_solve():
    rng = np.random.default_rng(5)
    a = rng.normal(size=(2, 4, 3, 3)) + 3.0 * np.eye(3)
    a[0, 0] = a[0, 0] @ a[0, 0].T  # symmetric too
    b = rng.normal(size=(2, 4, 3))
    np.testing.assert_allclose(solve3(a, b), np.linalg.solve(a, b[..., None])[..., 0], rtol=1e-10, atol=1e-12)
