"""Fréchet distance and mean pairwise distance: spec dance.md §7.8 vectors, known answers, options, bad input."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg
from scipy.spatial.distance import pdist

from choreocam.core.errors import ConfigError
from choreocam.evaluation import fid as fid_module
from choreocam.evaluation.fid import (
    average_pairwise_distance,
    feature_statistics,
    frechet_distance,
    standardize_features,
)


def _spec_sets() -> tuple[np.ndarray, np.ndarray]:
    gt = np.random.RandomState(0).standard_normal((200, 72))
    pred = 0.5 + 1.5 * np.random.RandomState(1).standard_normal((40, 72))
    return pred, gt


def test_spec_test_vectors() -> None:
    pred, gt = _spec_sets()
    value = frechet_distance(pred, gt)
    assert type(value) is float
    assert value == pytest.approx(118.293526, rel=1e-5)
    assert average_pairwise_distance(pred, reference=gt) == pytest.approx(18.212525, rel=1e-5)
    assert average_pairwise_distance(gt, reference=gt) == pytest.approx(11.993537, rel=1e-5)


def test_fid_of_a_set_with_itself_is_zero(rng: np.random.Generator) -> None:
    x = rng.normal(size=(300, 10)) * rng.uniform(0.1, 5.0, size=10) + 3.0
    assert abs(frechet_distance(x, x)) < 1e-8
    assert abs(frechet_distance(x, x, standardize="none")) < 1e-8


def test_fid_is_symmetric_in_the_gaussians(rng: np.random.Generator) -> None:
    a = rng.normal(size=(120, 6))
    b = rng.normal(loc=0.3, scale=2.0, size=(90, 6))
    # without standardisation, or with pooled statistics, the call is symmetric
    assert frechet_distance(a, b, standardize="none") == pytest.approx(frechet_distance(b, a, standardize="none"))
    assert frechet_distance(a, b, standardize="pooled") == pytest.approx(frechet_distance(b, a, standardize="pooled"))
    # with the papers' rule both sets are first standardised by the GT (second argument) statistics
    za, zb = (standardize_features(s, reference=b) for s in (a, b))
    expected = frechet_distance(zb, za, standardize="none")
    assert frechet_distance(a, b) == pytest.approx(expected, rel=1e-9)
    assert frechet_distance(b, a) != pytest.approx(expected, rel=1e-3)


def test_equal_covariance_fid_is_the_squared_mean_distance(rng: np.random.Generator) -> None:
    gt = rng.normal(size=(200, 8)) * rng.uniform(0.5, 3.0, size=8)
    shift = rng.normal(size=8)
    pred = gt + shift  # same covariance, shifted mean
    sigma = gt.std(axis=0)
    expected = float(np.sum((shift / (sigma + 1e-10)) ** 2))
    assert frechet_distance(pred, gt) == pytest.approx(expected, rel=1e-6)
    assert frechet_distance(pred, gt, standardize="none") == pytest.approx(float(shift @ shift), rel=1e-6)


def test_known_gaussian_answer_one_dimension() -> None:
    # 1-D: FID = (μ1 − μ2)² + (σ1 − σ2)² with sample variances
    a = np.array([[0.0], [2.0], [4.0]])  # mean 2, var 4
    b = np.array([[1.0], [2.0], [3.0]])  # mean 2, var 1
    assert frechet_distance(a, b, standardize="none") == pytest.approx((2.0 - 1.0) ** 2)


def test_retry_with_offset_when_the_root_is_not_finite(monkeypatch: pytest.MonkeyPatch) -> None:
    calls: list[np.ndarray] = []
    real = scipy.linalg.sqrtm

    def flaky(m: np.ndarray) -> np.ndarray:
        calls.append(m.copy())
        return np.full_like(m, np.inf) if len(calls) == 1 else real(m)

    monkeypatch.setattr(fid_module.scipy.linalg, "sqrtm", flaky)
    rng = np.random.default_rng(0)
    a, b = rng.normal(size=(50, 4)), rng.normal(size=(60, 4))
    value = frechet_distance(a, b, standardize="none", retry_offset=1e-5)
    assert len(calls) == 2
    sa, sb = np.cov(a, rowvar=False), np.cov(b, rowvar=False)
    np.testing.assert_allclose(calls[1], (sa + 1e-5 * np.eye(4)) @ (sb + 1e-5 * np.eye(4)))
    assert np.isfinite(value) and type(value) is float


def test_rank_deficient_prediction_set_gives_a_real_float(rng: np.random.Generator) -> None:
    gt = rng.normal(size=(100, 30))
    pred = rng.normal(size=(10, 30))  # rank-9 covariance in 30 dims
    value = frechet_distance(pred, gt)
    assert type(value) is float and np.isfinite(value) and value > 0


def test_average_pairwise_distance_known_answers(rng: np.random.Generator) -> None:
    line = np.array([[0.0], [1.0], [2.0]])
    assert average_pairwise_distance(line, reference=None, standardize="none") == pytest.approx(4.0 / 3.0)
    x = rng.normal(size=(301, 5))
    ref = rng.normal(loc=1.0, scale=2.0, size=(80, 5))
    z = (x - ref.mean(0)) / (ref.std(0) + 1e-10)
    assert average_pairwise_distance(x, reference=ref) == pytest.approx(pdist(z).mean(), rel=1e-12)
    assert average_pairwise_distance(x, reference=ref, standardize="none") == pytest.approx(pdist(x).mean())


def test_standardisation_options(rng: np.random.Generator) -> None:
    x = rng.normal(size=(50, 3))
    ref = rng.normal(loc=2.0, scale=3.0, size=(40, 3))
    mean, std = feature_statistics(ref)
    np.testing.assert_allclose(std, ref.std(axis=0, ddof=0))
    np.testing.assert_allclose(standardize_features(x, reference=ref), (x - mean) / (std + 1e-10))
    np.testing.assert_allclose(
        standardize_features(x, reference=ref, std_ddof=1, std_eps=0.0), (x - mean) / ref.std(axis=0, ddof=1)
    )
    pool = np.concatenate([x, ref])
    np.testing.assert_allclose(
        standardize_features(x, reference=ref, standardize="pooled"), (x - pool.mean(0)) / (pool.std(0) + 1e-10)
    )
    np.testing.assert_array_equal(standardize_features(x, reference=None, standardize="none"), x)


@pytest.mark.parametrize(
    ("call", "message"),
    [
        (lambda: frechet_distance(np.zeros((5, 3)), np.zeros((5, 4))), "pred: dimension 3"),
        (lambda: frechet_distance(np.zeros((1, 3)), np.zeros((5, 3))), "pred: expected at least 2"),
        (lambda: frechet_distance(np.zeros((5, 3)), np.zeros(5)), "gt: expected a 2-D"),
        (lambda: frechet_distance(np.full((5, 3), np.nan), np.zeros((5, 3))), "pred: features contain NaN"),
        (lambda: frechet_distance(np.ones((5, 3)), np.ones((5, 3)), standardize="gt"), "standardize"),
        (lambda: frechet_distance(np.ones((5, 3)), np.ones((5, 3)), retry_offset=-1.0), "retry_offset"),
        (lambda: average_pairwise_distance(np.ones((5, 3)), reference=None), "reference: required"),
        (lambda: average_pairwise_distance(np.ones((1, 3)), reference=np.ones((5, 3))), "feats: expected at least 2"),
        (lambda: standardize_features(np.ones((5, 3)), reference=np.ones((5, 3)), std_ddof=2), "std_ddof"),
        (lambda: standardize_features(np.ones((5, 3)), reference=np.ones((5, 3)), std_eps=-1), "std_eps"),
    ],
)
def test_bad_input_is_rejected(call, message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        call()
