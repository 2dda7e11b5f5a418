"""The torch-free genre classifier: known answers on synthetic features and clips, and bad inputs."""

from __future__ import annotations

import numpy as np
import pytest

from choreocam.core.errors import ConfigError
from choreocam.evaluation.genre_motion import (
    GENRE_FEATURE_DIM,
    GenreMotionClassifier,
    fit_genre_classifier,
    genre_motion_features,
)
from choreocam.geometry.smpl import SMPL_REST_POSITIONS


def _blobs(seed: int, n_per: int = 40, spread: float = 0.6) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Three Gaussian classes in 5-d around known centres (features on very different scales)."""
    g = np.random.default_rng(seed)
    centres = np.array([[0, 0, 0, 0, 0], [3, 0, 1, 0, 0], [0, 3, 0, -1, 0]], dtype=float)
    x = np.concatenate([c + spread * g.standard_normal((n_per, 5)) for c in centres])
    x = x * np.array([1.0, 100.0, 0.01, 1.0, 1.0])  # standardisation must handle this
    return x, np.repeat(np.arange(3), n_per), centres


@pytest.mark.parametrize("kind", ["logistic", "centroid"])
def test_separable_classes_are_recovered(kind):
    x, y, _ = _blobs(0)
    clf = fit_genre_classifier(x, y, kind=kind)
    assert isinstance(clf, GenreMotionClassifier) and clf.kind == kind
    assert clf.n_classes == 3 and clf.n_features == 5
    xt, yt, _ = _blobs(1)
    assert clf.accuracy(xt, yt) >= 0.95
    p = clf.predict_proba(xt)
    np.testing.assert_allclose(p.sum(axis=1), 1.0)
    np.testing.assert_array_equal(np.argmax(p, axis=1), clf.predict(xt))
    assert clf.predict(xt[0]).shape == (1,)  # a single row


def test_centroid_known_answer_and_constant_feature():
    x = np.array([[0.0, 5.0], [2.0, 5.0], [10.0, 5.0], [12.0, 5.0]])  # feature 1 is constant
    clf = fit_genre_classifier(x, [0, 0, 1, 1], kind="centroid")
    np.testing.assert_allclose(clf.mean, [6.0, 5.0])
    np.testing.assert_allclose(clf.scale, [np.sqrt(26.0), 1.0])  # constant feature left unscaled
    # standardised centroids ±5/√26 on feature 0: the decision boundary is x = 6
    assert clf.predict([[5.9, 0.0], [6.1, 99.0]]).tolist() == [0, 1]
    z = 5.0 / np.sqrt(26.0)
    np.testing.assert_allclose(clf.logits([[6.0 + np.sqrt(26.0), 5.0]]), [[-z - 0.5 * z**2, z - 0.5 * z**2]])


def test_logistic_matches_the_optimum():
    """Two 1-d classes overlapping: the fit reaches the stationary point of the penalised loss."""
    x, y, _ = _blobs(3, spread=2.0)
    clf = fit_genre_classifier(x, y, l2=0.1, iterations=3000)
    z = (x - clf.mean) / clf.scale
    p = clf.predict_proba(x)
    resid = (p - np.eye(3)[y]) / len(y)
    np.testing.assert_allclose(z.T @ resid + 0.1 * clf.weights, 0.0, atol=1e-6)
    np.testing.assert_allclose(resid.sum(axis=0), 0.0, atol=1e-6)
    assert 0.5 < clf.accuracy(x, y) < 1.0  # overlapping, yet far above chance


def _clip(kind: str, n: int = 90, fps: float = 30.0, phase: float = 0.0) -> np.ndarray:
    """Rest-pose body; "arms": wrists swing fast, "legs": the whole body bounces slowly."""
    t = np.arange(n)[:, None] / fps
    j = np.repeat(SMPL_REST_POSITIONS[None], n, axis=0).copy()
    if kind == "arms":
        j[:, 18:24, 1] += 0.3 * np.sin(2 * np.pi * 3.0 * t + phase)
    else:
        j[:, :, 1] += 0.1 * np.sin(2 * np.pi * 1.0 * t + phase)
    return j


def test_features_of_clips_separate_two_styles():
    clips = np.stack([_clip(k, phase=ph) for k in ("arms", "legs") for ph in np.linspace(0, 3, 6)])
    f = genre_motion_features(clips, fps=30.0)
    assert f.shape == (12, GENRE_FEATURE_DIM) and np.all(np.isfinite(f))
    np.testing.assert_allclose(genre_motion_features(clips[0], fps=30.0), f[0])
    still = genre_motion_features(np.repeat(SMPL_REST_POSITIONS[None], 10, axis=0), fps=30.0)
    np.testing.assert_allclose(still[:72], 0.0, atol=1e-9)  # log1p(0) for a dance that does not move
    labels = np.repeat([0, 1], 6)
    clf = fit_genre_classifier(f[::2], labels[::2])
    assert clf.accuracy(f[1::2], labels[1::2]) == 1.0


def test_bad_inputs():
    x, y, _ = _blobs(0, n_per=5)
    with pytest.raises(ConfigError, match="kind"):
        fit_genre_classifier(x, y, kind="svm")  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match="classes \\[3\\] have no training sample"):
        fit_genre_classifier(x, y, n_classes=4)
    with pytest.raises(ConfigError, match="must be < n_classes"):
        fit_genre_classifier(x, y, n_classes=2)
    with pytest.raises(ConfigError, match="labels: expected a \\(15,\\)"):
        fit_genre_classifier(x, y[:-1])
    with pytest.raises(ConfigError, match="integer class indices"):
        fit_genre_classifier(x, y + 0.5)
    with pytest.raises(ConfigError, match=">= 0"):
        fit_genre_classifier(x, y - 1)
    with pytest.raises(ConfigError, match="finite"):
        fit_genre_classifier(np.where(x > 1, np.nan, x), y)
    with pytest.raises(ConfigError, match="\\(N, F\\)"):
        fit_genre_classifier(x[:, 0], y)
    with pytest.raises(ConfigError, match="l2"):
        fit_genre_classifier(x, y, l2=-1.0)
    with pytest.raises(ConfigError, match="iterations"):
        fit_genre_classifier(x, y, iterations=0)
    with pytest.raises(ConfigError, match="at least two classes"):
        fit_genre_classifier(x, np.zeros(15, dtype=int))
    clf = fit_genre_classifier(x, y)
    with pytest.raises(ConfigError, match="expected 5 features"):
        clf.predict(np.zeros((2, 4)))
    with pytest.raises(ConfigError, match="class indices must be in 0 … 2"):
        clf.accuracy(x, y + 1)
    with pytest.raises(ConfigError, match="joints|frames|shape"):
        genre_motion_features(np.zeros((2, 24, 3)))
