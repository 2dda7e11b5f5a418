"""Fréchet distance and mean pairwise distance of feature sets, as the dance and camera papers compute them.

Protocol (spec dance.md §7.4/§7.5 for FID_k/FID_g/Div_k/Div_g, Bailando ``utils/metrics_new.py``;
spec dancecamera3d.md §8.3 for FID_k/FID_s/Dist_k/Dist_s, DanceCamera3D — the two are the same):

1. **Standardise both sets with the reference (ground-truth) statistics only**:
   ``x ← (x − μ_ref) / (σ_ref + 1e−10)`` with σ the *population* standard deviation (ddof 0), per
   dimension. This is ``standardize="reference"``; ``"pooled"`` uses the statistics of both sets
   stacked together and ``"none"`` leaves the features as they are. ``std_eps`` and ``std_ddof``
   expose the two constants of the rule.
2. FID = ‖μ_p − μ_g‖² + tr Σ_p + tr Σ_g − 2 tr sqrtm(Σ_p Σ_g), covariances unbiased (``np.cov``,
   ``rowvar=False``), ``scipy.linalg.sqrtm``; if the square root has non-finite entries it is
   recomputed with ``Σ + 1e−5·I`` on both covariances (``retry_offset``). The reference returns a
   complex number when the imaginary part of the root's diagonal is below 1e−3; its real part is
   returned here, so the result is always a real ``float``.
3. Div / Dist = the mean Euclidean distance over all unordered pairs ``i < j`` of one set's
   standardised feature vectors, divisor ``n(n−1)/2``.
"""

from __future__ import annotations

import warnings
from typing import Literal

import numpy as np
import scipy.linalg
from numpy.typing import ArrayLike
from scipy.spatial.distance import cdist

from choreocam.core.errors import ConfigError

__all__ = [
    "STANDARDIZE_MODES",
    "Standardize",
    "average_pairwise_distance",
    "feature_statistics",
    "frechet_distance",
    "standardize_features",
]

Standardize = Literal["reference", "pooled", "none"]

#: The accepted values of the ``standardize`` option.
STANDARDIZE_MODES: tuple[str, ...] = ("reference", "pooled", "none")


def _as_feature_matrix(x: ArrayLike, name: str, *, min_rows: int = 1) -> np.ndarray:
    try:
        arr = np.asarray(x, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{name}: expected a numeric (N, D) feature array, got {type(x).__name__}") from exc
    if arr.ndim != 2:
        raise ConfigError(f"{name}: expected a 2-D (N, D) feature array, got shape {arr.shape}")
    if arr.shape[0] < min_rows or arr.shape[1] < 1:
        raise ConfigError(f"{name}: expected at least {min_rows} sample(s) of dimension >= 1, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ConfigError(f"{name}: features contain NaN or infinite values")
    return arr


def _check_options(standardize: str, std_eps: float, std_ddof: int) -> None:
    if standardize not in STANDARDIZE_MODES:
        raise ConfigError(f"standardize: expected one of {STANDARDIZE_MODES}, got {standardize!r}")
    if not (np.isfinite(std_eps) and std_eps >= 0):
        raise ConfigError(f"std_eps: expected a finite value >= 0, got {std_eps!r}")
    if std_ddof not in (0, 1):
        raise ConfigError(f"std_ddof: expected 0 (population) or 1 (sample), got {std_ddof!r}")


def feature_statistics(feats: ArrayLike, *, std_ddof: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Per-dimension mean and standard deviation of a feature set (the standardisation statistics).

    Source: Bailando ``utils/metrics_new.py`` ``normalize`` / DanceCamera3D metrics (spec dance.md
    §7.4 step 1, dancecamera3d.md §8.3): mean and *population* std (ddof 0) over the samples.

    Args:
        feats: (N, D) features.
        std_ddof: 0 for the population std (the papers' rule) or 1 for the sample std.

    Returns:
        ``(mean, std)``, both (D,) float64.

    Raises:
        ConfigError: ``feats`` is not a finite (N, D) array or ``std_ddof`` is not 0/1.
    """
    _check_options("reference", 0.0, std_ddof)
    arr = _as_feature_matrix(feats, "feats", min_rows=1 + std_ddof)
    return arr.mean(axis=0), arr.std(axis=0, ddof=std_ddof)


def standardize_features(
    feats: ArrayLike,
    *,
    reference: ArrayLike | None,
    standardize: Standardize = "reference",
    std_eps: float = 1e-10,
    std_ddof: int = 0,
    others: tuple[ArrayLike, ...] = (),
) -> np.ndarray:
    """Standardise ``feats`` with statistics of ``reference`` (the papers' GT normalisation).

    Source: Bailando ``utils/metrics_new.py`` ``normalize(feat, feat2)`` (spec dance.md §7.4 step 1)
    and DanceCamera3D (dancecamera3d.md §8.3): ``(x − μ_ref) / (σ_ref + std_eps)``, σ population std.

    Args:
        feats: (N, D) features to transform.
        reference: (M, D) reference features whose statistics are used (``standardize="reference"``);
            ignored for ``"none"``; for ``"pooled"`` the statistics of ``feats``, ``reference`` and
            ``others`` stacked are used. ``None`` is allowed only with ``"none"``.
        standardize: ``"reference"`` (the papers), ``"pooled"`` or ``"none"``.
        std_eps: constant added to σ (1e−10 in both papers).
        std_ddof: 0 (population std, the papers) or 1.
        others: further (K, D) sets joined to the pool for ``"pooled"``.

    Returns:
        (N, D) float64 standardised features.

    Raises:
        ConfigError: bad shapes, non-finite values, mismatched dimensions or an unknown option.
    """
    _check_options(standardize, std_eps, std_ddof)
    x = _as_feature_matrix(feats, "feats")
    if standardize == "none":
        return x.copy()
    if reference is None:
        raise ConfigError(f"reference: required for standardize={standardize!r}, got None")
    ref = _as_feature_matrix(reference, "reference", min_rows=1 + std_ddof)
    if ref.shape[1] != x.shape[1]:
        raise ConfigError(f"reference: dimension {ref.shape[1]} does not match feats dimension {x.shape[1]}")
    if standardize == "pooled":
        pool = [x, ref] + [_as_feature_matrix(o, "others") for o in others]
        if any(p.shape[1] != x.shape[1] for p in pool):
            raise ConfigError("others: every set must have the feature dimension of feats")
        ref = np.concatenate(pool, axis=0)
    mean, std = ref.mean(axis=0), ref.std(axis=0, ddof=std_ddof)
    return (x - mean) / (std + std_eps)


def frechet_distance(
    pred: ArrayLike,
    gt: ArrayLike,
    *,
    standardize: Standardize = "reference",
    std_eps: float = 1e-10,
    std_ddof: int = 0,
    retry_offset: float = 1e-5,
) -> float:
    """Fréchet distance between Gaussians fitted to two feature sets (FID_k / FID_g / FID_s).

    Source: Bailando ``utils/metrics_new.py`` ``quantized_metrics`` + ``calc_fid`` (spec dance.md
    §7.4), identical in DanceCamera3D (dancecamera3d.md §8.3). Both sets are standardised with the
    **ground-truth** statistics (``standardize="reference"``), then
    ``‖μ_p − μ_g‖² + tr Σ_p + tr Σ_g − 2 tr sqrtm(Σ_p Σ_g)`` with unbiased covariances; a non-finite
    square root is retried with ``Σ + retry_offset·I``. The reference sometimes returns a complex value;
    its real part is returned (always a Python ``float``).

    The distance is symmetric in the Gaussians but not in the *call*: ``gt`` supplies the
    standardisation statistics, so ``frechet_distance(a, b) != frechet_distance(b, a)`` in general;
    with ``standardize="none"`` or ``"pooled"`` it is symmetric.

    Args:
        pred: (N, D) predicted / generated features, N >= 2.
        gt: (M, D) ground-truth features, M >= 2.
        standardize: ``"reference"`` (GT statistics, the papers), ``"pooled"`` or ``"none"``.
        std_eps: constant added to the standard deviation (1e−10 in the papers).
        std_ddof: ddof of the standardisation std (0 = population, the papers).
        retry_offset: diagonal added to both covariances when the first square root is not finite.

    Returns:
        The Fréchet distance (float, >= 0 up to rounding).

    Raises:
        ConfigError: non-finite or mis-shaped inputs, mismatched dimensions, fewer than 2 samples,
            or an unknown option.
    """
    _check_options(standardize, std_eps, std_ddof)
    p = _as_feature_matrix(pred, "pred", min_rows=2)
    g = _as_feature_matrix(gt, "gt", min_rows=2)
    if p.shape[1] != g.shape[1]:
        raise ConfigError(f"pred: dimension {p.shape[1]} does not match gt dimension {g.shape[1]}")
    if not (np.isfinite(retry_offset) and retry_offset >= 0):
        raise ConfigError(f"retry_offset: expected a finite value >= 0, got {retry_offset!r}")
    if standardize != "none":
        p, g = (
            standardize_features(p, reference=g, standardize=standardize, std_eps=std_eps, std_ddof=std_ddof),
            standardize_features(
                g, reference=g if standardize == "reference" else p, standardize=standardize,
                std_eps=std_eps, std_ddof=std_ddof,
            ),
        )
    mu_p, mu_g = p.mean(axis=0), g.mean(axis=0)
    sigma_p = np.atleast_2d(np.cov(p, rowvar=False))
    sigma_g = np.atleast_2d(np.cov(g, rowvar=False))
    diff = mu_p - mu_g
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # sqrtm warns on singular products; the retry below handles it
        covmean = _sqrtm(sigma_p @ sigma_g)
        if not np.all(np.isfinite(covmean)):
            offset = np.eye(sigma_p.shape[0]) * retry_offset
            covmean = _sqrtm((sigma_p + offset) @ (sigma_g + offset))
    tr_covmean = float(np.real(np.trace(covmean)))
    return float(diff @ diff + np.trace(sigma_p) + np.trace(sigma_g) - 2.0 * tr_covmean)


def _sqrtm(a: np.ndarray) -> np.ndarray:
    """``scipy.linalg.sqrtm`` without the removed ``disp`` argument; non-finite on failure."""
    try:
        return np.asarray(scipy.linalg.sqrtm(a))
    except (ValueError, np.linalg.LinAlgError):
        return np.full_like(a, np.nan)


def average_pairwise_distance(
    feats: ArrayLike,
    *,
    reference: ArrayLike | None,
    standardize: Standardize = "reference",
    std_eps: float = 1e-10,
    std_ddof: int = 0,
) -> float:
    """Mean Euclidean distance over unordered pairs of standardised features (Div_k / Div_g / Dist).

    Source: Bailando ``utils/metrics_new.py`` ``calc_diversity`` (spec dance.md §7.5) and
    DanceCamera3D ``calc_diversity`` (dancecamera3d.md §8.3): features standardised with the
    **reference (GT) set's** statistics, then ``Σ_{i<j} ‖f_i − f_j‖ / (n(n−1)/2)``. The GT row of
    Bailando's table is ``average_pairwise_distance(gt_test, reference=gt)`` over its 40 test + val GT
    dances (that reproduces 8.19 / 7.45 to 1 %; the whole reference set's own diversity does not).

    Args:
        feats: (N, D) features of one set, N >= 2.
        reference: (M, D) reference set whose statistics standardise ``feats``; ``None`` only with
            ``standardize="none"``.
        standardize: ``"reference"`` (the papers), ``"pooled"`` or ``"none"``.
        std_eps: constant added to the standard deviation (1e−10 in the papers).
        std_ddof: ddof of the standardisation std (0 = population, the papers).

    Returns:
        The mean pairwise distance (float).

    Raises:
        ConfigError: bad shapes, non-finite values, fewer than 2 samples or an unknown option.
    """
    x = _as_feature_matrix(feats, "feats", min_rows=2)
    z = standardize_features(x, reference=reference, standardize=standardize, std_eps=std_eps, std_ddof=std_ddof)
    n = z.shape[0]
    total = 0.0
    block = max(1, min(n, 16_000_000 // n))  # rows per block: at most ~128 MB of distances at a time
    for start in range(0, n - 1, block):
        stop = min(n - 1, start + block)
        d = cdist(z[start:stop], z[start:])  # (b, n − start): row r is point start + r
        # pairs (i, j) with j > i: in row r, the columns after r
        total += float(np.triu(d, k=1).sum())
    return total / (n * (n - 1) / 2)
