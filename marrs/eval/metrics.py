"""The paper's metrics on evaluator features, as ReGenNet computes them, and the two
intervals over repeats.

- FID: Frechet distance between Gaussians fitted to real and generated features.
- Accuracy: share of generated pairs the evaluator recognises as the actor's class.
- Diversity: mean L2 distance over `pairs` random pairs of distinct generated features.
- Multimodality: per class, mean L2 distance over `pairs` random pairs of distinct
  features generated for that class; averaged over the classes.
- Intervals over R repeats: the 95% confidence interval of the mean, 1.96 std / sqrt(R)
  (std with ddof=1), and ReGenNet's printed +-1.96 var (numpy's var, ddof=0).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import torch

from marrs.eval.errors import EvalError


class Gaussian(NamedTuple):
    mean: np.ndarray  # (D,)
    cov: np.ndarray  # (D, D)


def fit_gaussian(feats: np.ndarray) -> Gaussian:
    x = np.asarray(feats, dtype=np.float64)
    if x.ndim != 2 or len(x) < 2:
        raise EvalError(f"features must be (N >= 2, D), got shape {x.shape}")
    t = torch.as_tensor(x)
    return Gaussian(x.mean(0), torch.cov(t.T).numpy())


def frechet_distance(a: Gaussian, b: Gaussian) -> float:
    """|mu_a - mu_b|^2 + Tr(S_a + S_b - 2 (S_a S_b)^1/2).

    Tr (S_a S_b)^1/2 = sum of sqrt(eigenvalues of S_a^1/2 S_b S_a^1/2), a symmetric PSD
    matrix: two symmetric eigendecompositions, exact for singular covariances too (fewer
    samples than dimensions) and much faster than a general matrix square root. Torch's
    LAPACK calls follow torch's thread setting (numpy's BLAS threads thrash a shared CPU)."""
    diff = a.mean - b.mean
    sa, sb = torch.as_tensor(a.cov, dtype=torch.float64), torch.as_tensor(b.cov, dtype=torch.float64)
    w, v = torch.linalg.eigh(sa)
    root_a = (v * w.clamp_min(0.0).sqrt()) @ v.T
    lam = torch.linalg.eigvalsh(root_a @ sb @ root_a)
    tr_covmean = float(lam.clamp_min(0.0).sqrt().sum())
    return float(diff @ diff + np.trace(a.cov) + np.trace(b.cov) - 2.0 * tr_covmean)


def fid(real: np.ndarray, generated: np.ndarray) -> float:
    return frechet_distance(fit_gaussian(real), fit_gaussian(generated))


def accuracy(predicted: np.ndarray, labels: np.ndarray) -> float:
    predicted, labels = np.asarray(predicted), np.asarray(labels)
    if predicted.shape != labels.shape or predicted.size == 0:
        raise EvalError(f"predictions {predicted.shape} and labels {labels.shape} must match and be non-empty")
    return float(np.mean(predicted == labels))


def per_class_accuracy(predicted: np.ndarray, labels: np.ndarray) -> dict[int, float]:
    predicted, labels = np.asarray(predicted), np.asarray(labels)
    return {int(c): float(np.mean(predicted[labels == c] == c)) for c in np.unique(labels)}


def _pair_distance(x: np.ndarray, pairs: int, rng: np.random.Generator) -> float:
    """Mean L2 distance of `pairs` random pairs (i, j), i != j, of the rows of x."""
    n = len(x)
    i = rng.integers(0, n, pairs)
    j = (i + rng.integers(1, n, pairs)) % n  # uniform over the other rows
    return float(np.linalg.norm(x[i] - x[j], axis=-1).mean())


def diversity(feats: np.ndarray, rng: np.random.Generator, pairs: int = 200) -> float:
    feats = np.asarray(feats, dtype=np.float64)
    if len(feats) < 2:
        raise EvalError(f"diversity needs >= 2 features, got {len(feats)}")
    return _pair_distance(feats, pairs, rng)


def multimodality(feats: np.ndarray, labels: np.ndarray, rng: np.random.Generator,
                  pairs: int = 20) -> float:
    """Mean over classes with >= 2 samples of the class's mean pair distance."""
    feats, labels = np.asarray(feats, dtype=np.float64), np.asarray(labels)
    per = [_pair_distance(feats[labels == c], pairs, rng) for c in np.unique(labels)
           if np.sum(labels == c) >= 2]
    if not per:
        raise EvalError("multimodality needs a class with >= 2 samples")
    return float(np.mean(per))


class Interval(NamedTuple):
    mean: float
    ci95: float  # 1.96 std / sqrt(R): the 95% confidence interval of the mean
    regennet: float  # 1.96 var: the interval ReGenNet prints
    values: list[float]


def interval(values: list[float] | np.ndarray) -> Interval:
    v = np.asarray(values, dtype=np.float64)
    if v.size == 0:
        raise EvalError("no values to summarise")
    std = float(v.std(ddof=1)) if v.size > 1 else 0.0
    return Interval(float(v.mean()), 1.96 * std / np.sqrt(v.size), 1.96 * float(v.var()), v.tolist())
