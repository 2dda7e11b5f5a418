"""A small, torch-free dance-genre classifier on motion features: does a dance use a genre's move vocabulary?

Used to check genre conditioning (issue 10 §6): train it on the ground-truth motion of a (synthetic)
dataset's genres, then rate generated dances as the genre they were asked for. Everything is NumPy.

Features (:func:`genre_motion_features`) of one clip of SMPL joints (``(T, 24, 3)``, metres, y-up) are the
72-d kinetic feature of :func:`~choreocam.evaluation.motion_features.dance_kinetic_features` (the fixed
variant: a true mean acceleration, not the reference's position-like energy term) mapped through
``log1p`` (kinetic energies are heavy-tailed and span decades), followed by the 32-d geometric feature of
:func:`~choreocam.evaluation.motion_features.dance_geometric_features` (fractions of frames that pass each
relational test) — 104 numbers that describe how fast which joints move and which poses are held.

The classifier (:func:`fit_genre_classifier`) standardises every feature with the training set's mean and
standard deviation and is linear on the standardised features, ``logits = z·W + b``:

* ``kind="logistic"``: multinomial logistic regression with an L2 penalty ``l2·‖W‖²/2``, fitted by full-batch
  gradient descent with Nesterov momentum from zero (convex, deterministic: no randomness involved);
* ``kind="centroid"``: nearest class centroid in the standardised space (``W = c_k``, ``b = −‖c_k‖²/2``, i.e.
  the argmax of ``−‖z − c_k‖²/2``).

:meth:`GenreMotionClassifier.predict_proba` is the softmax of the logits.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike

from choreocam.core.errors import ConfigError
from choreocam.evaluation.motion_features import dance_geometric_features, dance_kinetic_features

__all__ = [
    "GENRE_FEATURE_DIM",
    "GenreMotionClassifier",
    "fit_genre_classifier",
    "genre_motion_features",
]

#: Width of :func:`genre_motion_features`: 72 kinetic + 32 geometric.
GENRE_FEATURE_DIM = 104
_MIN_STD = 1e-6  # a feature constant over the training set is left unscaled


def genre_motion_features(joints: ArrayLike, *, fps: float = 60) -> np.ndarray:
    """The 104-d genre features of one clip or a batch of equal-length clips (module docstring).

    Args:
        joints: ``(T, 24, 3)`` SMPL joint positions (metres, y-up), T >= 3; or ``(B, T, 24, 3)``.
        fps: frame rate of ``joints`` (velocities are per second).

    Returns:
        ``(104,)`` float64 (or ``(B, 104)``): ``log1p(kinetic 72-d, fixed variant)`` ‖ geometric 32-d.

    Raises:
        ConfigError: bad shape, non-finite joints, fewer than 3 frames, or a bad ``fps``.
    """
    kin = dance_kinetic_features(joints, fps=fps, variant="fixed", zero_start=True).astype(np.float64)
    geo = dance_geometric_features(joints, fps=fps).astype(np.float64)
    return np.concatenate([np.log1p(np.maximum(kin, 0.0)), geo], axis=-1)


def _features(x: ArrayLike, name: str, dim: int | None = None) -> np.ndarray:
    try:
        a = np.asarray(x, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{name}: expected a (N, F) array of numbers, got {type(x).__name__}") from exc
    if a.ndim != 2 or a.shape[0] < 1 or a.shape[1] < 1:
        raise ConfigError(f"{name}: expected a (N, F) array with N, F >= 1, got shape {a.shape}")
    if dim is not None and a.shape[1] != dim:
        raise ConfigError(f"{name}: expected {dim} features per row (the classifier's), got {a.shape[1]}")
    if not np.all(np.isfinite(a)):
        raise ConfigError(f"{name}: features must be finite (NaN or inf found)")
    return a


def _labels(y: ArrayLike, n: int, n_classes: int | None) -> tuple[np.ndarray, int]:
    a = np.asarray(y)
    if a.ndim != 1 or a.shape[0] != n:
        raise ConfigError(f"labels: expected a ({n},) array of class indices, got shape {a.shape}")
    if a.dtype == bool or not (np.issubdtype(a.dtype, np.integer) or (
            np.issubdtype(a.dtype, np.floating) and np.all(np.isfinite(a)) and np.all(a == np.round(a)))):
        raise ConfigError(f"labels: expected integer class indices, got dtype {a.dtype}")
    a = a.astype(np.int64)
    if np.any(a < 0):
        raise ConfigError(f"labels: class indices must be >= 0, got {int(a.min())}")
    if n_classes is None:
        n_classes = int(a.max()) + 1
    elif isinstance(n_classes, bool) or not isinstance(n_classes, (int, np.integer)) or n_classes < 2:
        raise ConfigError(f"n_classes: expected an integer >= 2, got {n_classes!r}")
    n_classes = int(n_classes)
    if n_classes < 2:
        raise ConfigError("labels: need at least two classes")
    if np.any(a >= n_classes):
        raise ConfigError(f"labels: class indices must be < n_classes = {n_classes}, got {int(a.max())}")
    missing = sorted(set(range(n_classes)) - set(a.tolist()))
    if missing:
        raise ConfigError(f"labels: classes {missing} have no training sample")
    return a, n_classes


def _softmax(logits: np.ndarray) -> np.ndarray:
    e = np.exp(logits - logits.max(axis=1, keepdims=True))
    return e / e.sum(axis=1, keepdims=True)


@dataclass(frozen=True, eq=False)
class GenreMotionClassifier:
    """A fitted linear genre classifier on standardised features (module docstring).

    Attributes:
        mean: ``(F,)`` training mean of each feature.
        scale: ``(F,)`` training standard deviation (1 where it was below 1e−6).
        weights: ``(F, G)`` weights on the standardised features.
        bias: ``(G,)`` per-class offsets.
        kind: ``"logistic"`` or ``"centroid"``.
    """

    mean: np.ndarray
    scale: np.ndarray
    weights: np.ndarray
    bias: np.ndarray
    kind: str

    @property
    def n_features(self) -> int:
        """F."""
        return int(self.mean.shape[0])

    @property
    def n_classes(self) -> int:
        """G."""
        return int(self.bias.shape[0])

    def logits(self, features: ArrayLike) -> np.ndarray:
        """``(N, G)`` class scores of ``(N, F)`` features (a single ``(F,)`` row is accepted too).

        Raises:
            ConfigError: wrong width or non-finite features.
        """
        f = np.asarray(features, dtype=np.float64) if not isinstance(features, np.ndarray) else features
        f = _features(f[None, :] if np.ndim(f) == 1 else f, "features", self.n_features)
        return ((f - self.mean) / self.scale) @ self.weights + self.bias

    def predict_proba(self, features: ArrayLike) -> np.ndarray:
        """``(N, G)`` class probabilities (softmax of :meth:`logits`)."""
        return _softmax(self.logits(features))

    def predict(self, features: ArrayLike) -> np.ndarray:
        """``(N,)`` int64 most likely class of each row."""
        return np.argmax(self.logits(features), axis=1).astype(np.int64)

    def accuracy(self, features: ArrayLike, labels: ArrayLike) -> float:
        """Fraction of rows whose predicted class is ``labels`` (class indices ``(N,)``).

        Raises:
            ConfigError: bad features, or labels of the wrong shape / out of range.
        """
        pred = self.predict(features)
        y = np.asarray(labels)
        if y.shape != pred.shape or y.dtype == bool or not np.issubdtype(y.dtype, np.integer):
            raise ConfigError(f"labels: expected ({pred.shape[0]},) integer class indices, got shape {y.shape} "
                              f"dtype {y.dtype}")
        if np.any(y < 0) or np.any(y >= self.n_classes):
            raise ConfigError(f"labels: class indices must be in 0 … {self.n_classes - 1}")
        return float(np.mean(pred == y))


def fit_genre_classifier(
    features: ArrayLike,
    labels: ArrayLike,
    *,
    n_classes: int | None = None,
    kind: Literal["logistic", "centroid"] = "logistic",
    l2: float = 1e-2,
    iterations: int = 500,
) -> GenreMotionClassifier:
    """Fit a genre classifier on ``(N, F)`` features (e.g. :func:`genre_motion_features` of ground-truth clips).

    Args:
        features: ``(N, F)`` training features.
        labels: ``(N,)`` class indices in ``0 … n_classes − 1``; every class needs a sample.
        n_classes: G (default: ``max(labels) + 1``), at least 2.
        kind: ``"logistic"`` (L2-penalised multinomial logistic regression) or ``"centroid"`` (nearest centroid).
        l2: the logistic penalty weight (>= 0) on ``‖W‖²/2`` (the mean cross-entropy is the data term).
        iterations: gradient steps of the logistic fit (>= 1).

    Returns:
        A :class:`GenreMotionClassifier`.

    Raises:
        ConfigError: bad shapes, non-finite features, labels out of range or a class without samples, an
            unknown ``kind``, or bad ``l2`` / ``iterations``.
    """
    if kind not in ("logistic", "centroid"):
        raise ConfigError(f"kind: expected 'logistic' or 'centroid', got {kind!r}")
    if isinstance(l2, bool) or not isinstance(l2, (int, float)) or not math.isfinite(l2) or l2 < 0:
        raise ConfigError(f"l2: expected a finite number >= 0, got {l2!r}")
    if isinstance(iterations, bool) or not isinstance(iterations, (int, np.integer)) or iterations < 1:
        raise ConfigError(f"iterations: expected an integer >= 1, got {iterations!r}")
    x = _features(features, "features")
    y, g = _labels(labels, x.shape[0], n_classes)
    mean = x.mean(axis=0)
    std = x.std(axis=0)
    scale = np.where(std < _MIN_STD, 1.0, std)
    z = (x - mean) / scale
    onehot = np.eye(g)[y]
    if kind == "centroid":
        cent = (onehot.T @ z) / onehot.sum(axis=0)[:, None]  # (G, F)
        return GenreMotionClassifier(mean=mean, scale=scale, weights=cent.T.copy(),
                                     bias=-0.5 * np.sum(cent**2, axis=1), kind=kind)
    n, f = z.shape
    # the mean cross-entropy's gradient is Lipschitz with constant <= ‖[z, 1]‖²_2 / (2n) (softmax Hessian <= I/2)
    lipschitz = 0.5 * float(np.linalg.norm(np.concatenate([z, np.ones((n, 1))], axis=1), ord=2)) ** 2 / n + l2
    step = 1.0 / max(lipschitz, 1e-12)
    w = np.zeros((f, g))
    b = np.zeros(g)
    w_prev, b_prev = w, b
    for k in range(int(iterations)):
        mom = k / (k + 3.0)
        vw, vb = w + mom * (w - w_prev), b + mom * (b - b_prev)
        resid = (_softmax(z @ vw + vb) - onehot) / n
        gw = z.T @ resid + l2 * vw
        gb = resid.sum(axis=0)
        w_prev, b_prev = w, b
        w, b = vw - step * gw, vb - step * gb
    return GenreMotionClassifier(mean=mean, scale=scale, weights=w, bias=b, kind=kind)
