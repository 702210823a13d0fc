"""The paper's metrics on constructed features: FID against closed forms, diversity and
multimodality on point sets with known distances, the two intervals."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import linalg

from marrs.eval import metrics as M
from marrs.eval.errors import EvalError


def _spd(d: int, rng: np.random.Generator) -> np.ndarray:
    a = rng.normal(size=(d, d))
    return a @ a.T + 0.5 * np.eye(d)


def test_fid_of_identical_features_is_zero():
    x = np.random.default_rng(0).normal(size=(1000, 32))
    assert abs(M.fid(x, x)) < 1e-6


def test_frechet_distance_diagonal_closed_form():
    mu1, mu2 = np.array([0.0, 1.0, 2.0]), np.array([1.0, -1.0, 2.5])
    v1, v2 = np.array([1.0, 4.0, 0.25]), np.array([9.0, 1.0, 0.25])
    got = M.frechet_distance(M.Gaussian(mu1, np.diag(v1)), M.Gaussian(mu2, np.diag(v2)))
    want = np.sum((mu1 - mu2) ** 2) + np.sum((np.sqrt(v1) - np.sqrt(v2)) ** 2)
    assert got == pytest.approx(want, rel=1e-9)


def test_frechet_distance_full_covariances_matches_symmetric_form():
    rng = np.random.default_rng(1)
    s1, s2 = _spd(6, rng), _spd(6, rng)
    mu1, mu2 = rng.normal(size=6), rng.normal(size=6)
    r1 = linalg.sqrtm(s1).real
    want = np.sum((mu1 - mu2) ** 2) + np.trace(s1 + s2 - 2 * linalg.sqrtm(r1 @ s2 @ r1).real)
    assert M.frechet_distance(M.Gaussian(mu1, s1), M.Gaussian(mu2, s2)) == pytest.approx(want, rel=1e-7)


def test_fid_of_samples_from_two_gaussians_approaches_closed_form():
    rng = np.random.default_rng(2)
    s1, s2 = _spd(4, rng) / 4, _spd(4, rng) / 4
    mu1, mu2 = np.zeros(4), np.array([1.0, 0.0, -0.5, 0.2])
    a = rng.multivariate_normal(mu1, s1, size=40000)
    b = rng.multivariate_normal(mu2, s2, size=40000)
    want = M.frechet_distance(M.Gaussian(mu1, s1), M.Gaussian(mu2, s2))
    assert M.fid(a, b) == pytest.approx(want, abs=0.03)


def test_fid_refuses_too_few_features():
    with pytest.raises(EvalError, match="N >= 2"):
        M.fid(np.zeros((1, 4)), np.zeros((5, 4)))


def test_diversity_of_two_points_is_their_distance():
    x = np.array([[0.0, 0.0, 0.0], [3.0, 4.0, 0.0]])
    assert M.diversity(x, np.random.default_rng(0), pairs=200) == pytest.approx(5.0)
    assert M.diversity(np.ones((50, 8)), np.random.default_rng(0)) == 0.0


def test_diversity_of_a_simplex_is_its_edge():
    x = np.eye(10) * 2.0  # all pairwise distances 2 sqrt(2)
    assert M.diversity(x, np.random.default_rng(3), pairs=200) == pytest.approx(2 * np.sqrt(2))


def test_multimodality_averages_within_class_distances():
    feats = np.array([[0.0, 0.0], [1.0, 0.0],  # class 7: distance 1
                      [5.0, 5.0], [5.0, 8.0],  # class 9: distance 3
                      [100.0, 100.0]])  # class 4: a single sample, left out
    labels = np.array([7, 7, 9, 9, 4])
    assert M.multimodality(feats, labels, np.random.default_rng(0), pairs=20) == pytest.approx(2.0)


def test_multimodality_ignores_between_class_spread():
    rng = np.random.default_rng(4)
    centres = rng.normal(size=(5, 16)) * 100
    labels = np.repeat(np.arange(5), 30)
    feats = centres[labels]  # every class collapsed on one point: no multimodality
    assert M.multimodality(feats, labels, rng) == 0.0
    assert M.diversity(feats, rng) > 10


def test_accuracy_and_per_class():
    pred, lab = np.array([1, 1, 2, 2, 2]), np.array([1, 2, 2, 2, 3])
    assert M.accuracy(pred, lab) == pytest.approx(0.6)
    assert M.per_class_accuracy(pred, lab) == pytest.approx({1: 1.0, 2: 2 / 3, 3: 0.0})


def test_intervals():
    iv = M.interval([1.0, 2.0, 3.0])
    assert iv.mean == 2.0
    assert iv.ci95 == pytest.approx(1.96 * 1.0 / np.sqrt(3))  # std ddof=1 = 1
    assert iv.regennet == pytest.approx(1.96 * 2.0 / 3.0)  # 1.96 x numpy var (ddof=0)
