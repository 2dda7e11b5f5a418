"""Evaluation plots: feature distributions, shot-size histograms and guidance trade-off curves, as PNG files.

* :func:`plot_feature_distributions` — per-dimension histograms of a prediction's features against
  the ground truth's (dance kinetic/geometric features, camera kinetic/shot features);
* :func:`plot_shot_size_histogram` — grouped bars of shot-size fractions (close-up … absent) per set;
* :func:`plot_camera_profile` — a camera's style: its shot timeline strip (shots coloured by size) above
  bars of its size, vertical-angle, roll and view-angle distributions (several profiles side by side);
* :func:`plot_tradeoff` — the quality / diversity / fidelity trade-off of the DanceCamera3D paper's
  Figure 7: one point per run (guidance weight), FID against Dist, FID against DMR, and the metrics
  against the weight.

Inputs are plain arrays and dicts (this layer does not import :mod:`choreocam.evaluation`; the
folder pipeline passes a report's features and rows). matplotlib is imported when a plot is drawn,
with the Agg backend on a :class:`matplotlib.figure.Figure` (no pyplot, no global state); a missing
matplotlib raises :class:`~choreocam.core.errors.MissingDependencyError`. Files are written
atomically (:func:`choreocam.core.paths.atomic_write_bytes`).
"""

from __future__ import annotations

import io
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from choreocam.core.errors import ConfigError, MissingDependencyError
from choreocam.core.paths import PathLike, atomic_write_bytes

__all__ = ["plot_camera_profile", "plot_feature_distributions", "plot_shot_size_histogram", "plot_tradeoff"]

_SHOT_SIZES = ("close_up", "medium", "long", "extreme_long", "absent")
_COLORS = ("#4c72b0", "#dd8452", "#55a868", "#c44e52", "#8172b3", "#937860")


def _figure(width: float, height: float) -> Any:
    try:
        from matplotlib.backends.backend_agg import FigureCanvasAgg  # noqa: PLC0415
        from matplotlib.figure import Figure  # noqa: PLC0415
    except ImportError as exc:
        raise MissingDependencyError("evaluation plots need matplotlib: pip install 'matplotlib>=3.8'") from exc
    fig = Figure(figsize=(width, height), dpi=80)
    FigureCanvasAgg(fig)
    return fig


def _save(fig: Any, path: PathLike) -> Path:
    dest = Path(path)
    if dest.suffix.lower() != ".png":
        raise ConfigError(f"{dest}: plots are written as PNG; use a .png file name")
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    return atomic_write_bytes(dest, buf.getvalue())


def _matrix(x: Any, name: str) -> np.ndarray:
    try:
        a = np.asarray(x, dtype=np.float64)
    except (TypeError, ValueError):
        raise ConfigError(f"{name}: expected a numeric (N, D) array, got {type(x).__name__}") from None
    if a.ndim == 1:
        a = a[:, None]
    if a.ndim != 2 or a.shape[0] < 1 or a.shape[1] < 1:
        raise ConfigError(f"{name}: expected a non-empty (N, D) array, got shape {a.shape}")
    return a


def plot_feature_distributions(
    pred: Any,
    gt: Any,
    path: PathLike,
    *,
    names: Sequence[str] | None = None,
    title: str = "",
    labels: tuple[str, str] = ("Ground Truth", "Prediction"),
    max_dims: int = 8,
    bins: int = 30,
) -> Path:
    """Histograms of each feature dimension, prediction against ground truth (densities, shared bins).

    With more than ``max_dims`` dimensions, the ``max_dims`` whose means differ most (in GT standard
    deviations) are drawn, in index order. Bins span the 0.5–99.5 % quantiles of both sets together.

    Args:
        pred: (N, D) prediction features.
        gt: (M, D) ground-truth features.
        path: the ``.png`` to write (its folder must exist).
        names: D dimension names (default ``"dim k"``).
        title: the figure title.
        labels: legend labels of the GT and prediction sets.
        max_dims: most panels to draw (≥ 1).
        bins: histogram bins (≥ 2).

    Returns:
        The path written.

    Raises:
        ConfigError: mismatched or non-finite arrays, bad options, a non-PNG path.
        MissingDependencyError: matplotlib is not installed.
    """
    p, g = _matrix(pred, "pred"), _matrix(gt, "gt")
    if p.shape[1] != g.shape[1]:
        raise ConfigError(f"pred has {p.shape[1]} dimensions but gt has {g.shape[1]}")
    if not (np.isfinite(p).all() and np.isfinite(g).all()):
        raise ConfigError("pred and gt must be finite")
    d = p.shape[1]
    if names is not None and len(names) != d:
        raise ConfigError(f"names: expected {d} names, got {len(names)}")
    if isinstance(max_dims, bool) or not isinstance(max_dims, int) or max_dims < 1:
        raise ConfigError(f"max_dims must be a positive integer, got {max_dims!r}")
    if isinstance(bins, bool) or not isinstance(bins, int) or bins < 2:
        raise ConfigError(f"bins must be an integer >= 2, got {bins!r}")
    dims = np.arange(d)
    if d > max_dims:
        score = np.abs(p.mean(0) - g.mean(0)) / (g.std(0) + 1e-10)
        dims = np.sort(np.argsort(-score, kind="stable")[:max_dims])
    cols = min(4, len(dims))
    rows = math.ceil(len(dims) / cols)
    fig = _figure(3.2 * cols, 2.4 * rows + 0.4)
    axes = np.atleast_1d(fig.subplots(rows, cols, squeeze=False)).ravel()
    for ax, k in zip(axes, dims, strict=False):
        both = np.concatenate([g[:, k], p[:, k]])
        lo, hi = np.quantile(both, [0.005, 0.995])
        if not hi > lo:
            lo, hi = lo - 0.5, hi + 0.5
        edges = np.linspace(lo, hi, bins + 1)
        ax.hist(np.clip(g[:, k], lo, hi), bins=edges, density=True, alpha=0.55, color=_COLORS[0], label=labels[0],
                histtype="stepfilled")
        ax.hist(np.clip(p[:, k], lo, hi), bins=edges, density=True, alpha=0.55, color=_COLORS[1], label=labels[1],
                histtype="stepfilled")
        ax.set_title(names[k] if names is not None else f"dim {k}", fontsize=9)
        ax.tick_params(labelsize=7)
    for ax in axes[len(dims):]:
        ax.set_visible(False)
    axes[0].legend(fontsize=7)
    fig.subplots_adjust(left=0.06, right=0.98, bottom=0.08, top=0.86 if title else 0.93, hspace=0.55, wspace=0.3)
    if title:
        fig.suptitle(f"{title} (N_gt = {len(g)}, N_pred = {len(p)})")
    return _save(fig, path)


def plot_shot_size_histogram(
    histograms: Mapping[str, Any],
    path: PathLike,
    *,
    classes: Sequence[str] = _SHOT_SIZES,
    title: str = "Shot sizes",
) -> Path:
    """Grouped bars of the fraction of frames in each shot size, one colour per set.

    Args:
        histograms: set label → (K,) fractions (or counts; each is normalised to sum 1).
        path: the ``.png`` to write.
        classes: the K class names (default: choreocam's shot sizes close-up … absent).
        title: the figure title.

    Returns:
        The path written.

    Raises:
        ConfigError: no set, histograms of the wrong length, negative or all-zero values, a non-PNG path.
        MissingDependencyError: matplotlib is not installed.
    """
    if not isinstance(histograms, Mapping) or not histograms:
        raise ConfigError("histograms: expected a non-empty mapping of label → fractions")
    k = len(classes)
    data = {}
    for label, h in histograms.items():
        a = np.asarray(h, dtype=np.float64).reshape(-1)
        if a.shape != (k,) or not np.isfinite(a).all() or (a < 0).any() or a.sum() <= 0:
            raise ConfigError(f"histograms[{label!r}]: expected {k} non-negative values with a positive sum, "
                              f"got shape {a.shape}")
        data[str(label)] = a / a.sum()
    fig = _figure(max(5.0, 1.3 * k + 1), 3.2)
    ax = fig.subplots()
    width = 0.8 / len(data)
    x = np.arange(k)
    for i, (label, a) in enumerate(data.items()):
        ax.bar(x + (i - (len(data) - 1) / 2) * width, a, width, label=label, color=_COLORS[i % len(_COLORS)])
    ax.set_xticks(x, [c.replace("_", " ") for c in classes])
    ax.set_ylabel("fraction of frames")
    ax.set_ylim(0, 1)
    ax.legend()
    ax.set_title(title)
    fig.subplots_adjust(left=0.12, right=0.97, bottom=0.14, top=0.88)
    return _save(fig, path)


def _metric_values(runs: Sequence[Mapping[str, Any]], key: str) -> np.ndarray:
    out = []
    for r in runs:
        v = r.get(key)
        out.append(float(v) if v is not None and math.isfinite(float(v)) else np.nan)
    return np.asarray(out)


def plot_tradeoff(
    weights: Sequence[float],
    metrics: Sequence[Mapping[str, Any]],
    path: PathLike,
    *,
    quality: Sequence[str] = ("FID_k", "FID_s"),
    diversity: Sequence[str] = ("Dist_k", "Dist_s"),
    fidelity: str = "DMR",
    gt: Mapping[str, Any] | None = None,
    title: str = "Quality / diversity / fidelity trade-off",
) -> Path:
    """The trade-off curves of DanceCamera3D's Figure 7: one point per run, labelled by its guidance weight.

    Three panels: quality (FID, lower is better) against diversity (Dist, with the GT's Dist as a
    dashed line when ``gt`` is given), quality against fidelity (DMR), and every metric against the
    guidance weight. Points are joined in weight order.

    Args:
        weights: the guidance weight of each run.
        metrics: per run, metric name → value (a report's prediction row; missing or None values are skipped).
        path: the ``.png`` to write.
        quality, diversity: paired metric names (FID_k with Dist_k, FID_s with Dist_s).
        fidelity: the fidelity metric (DMR).
        gt: the GT row (for the diversity reference lines), or None.
        title: the figure title.

    Returns:
        The path written.

    Raises:
        ConfigError: no run, weights and metrics of different lengths, non-finite weights, mismatched
            quality/diversity names, a non-PNG path.
        MissingDependencyError: matplotlib is not installed.
    """
    w = np.asarray(list(weights), dtype=np.float64)
    runs = list(metrics)
    if w.ndim != 1 or len(w) == 0:
        raise ConfigError("weights: expected at least one guidance weight")
    if len(runs) != len(w):
        raise ConfigError(f"metrics: expected one mapping per weight ({len(w)}), got {len(runs)}")
    if not np.isfinite(w).all():
        raise ConfigError("weights must be finite numbers")
    if len(quality) != len(diversity) or not quality:
        raise ConfigError("quality and diversity must name the same number (>= 1) of metrics")
    for i, r in enumerate(runs):
        if not isinstance(r, Mapping):
            raise ConfigError(f"metrics[{i}]: expected a mapping of metric → value, got {type(r).__name__}")
    order = np.argsort(w, kind="stable")
    w, runs = w[order], [runs[i] for i in order]
    fig = _figure(13.5, 4.0)
    ax_qd, ax_qf, ax_w = fig.subplots(1, 3)
    for i, (q, d) in enumerate(zip(quality, diversity, strict=True)):
        color = _COLORS[i % len(_COLORS)]
        qv, dv, fv = _metric_values(runs, q), _metric_values(runs, d), _metric_values(runs, fidelity)
        ax_qd.plot(dv, qv, "o-", color=color, label=f"{q} vs {d}")
        ax_qf.plot(fv, qv, "o-", color=color, label=f"{q} vs {fidelity}")
        for wk, x, y, x2 in zip(w, dv, qv, fv, strict=True):
            if np.isfinite(x) and np.isfinite(y):
                ax_qd.annotate(f"w={wk:g}", (x, y), textcoords="offset points", xytext=(4, 4), fontsize=7)
            if np.isfinite(x2) and np.isfinite(y):
                ax_qf.annotate(f"w={wk:g}", (x2, y), textcoords="offset points", xytext=(4, 4), fontsize=7)
        if gt is not None and gt.get(d) is not None:
            ax_qd.axvline(float(gt[d]), color=color, linestyle="--", linewidth=1, label=f"GT {d}")
        ax_w.plot(w, qv, "o-", color=color, label=q)
        ax_w.plot(w, dv, "s--", color=color, label=d)
    ax_w2 = ax_w.twinx()
    ax_w2.plot(w, _metric_values(runs, fidelity), "^:", color="black", label=fidelity)
    ax_w2.set_ylabel(fidelity)
    ax_qd.set_xlabel("diversity (Dist →GT)")
    ax_qd.set_ylabel("quality (FID ↓)")
    ax_qf.set_xlabel(f"fidelity ({fidelity} ↓)")
    ax_qf.set_ylabel("quality (FID ↓)")
    ax_w.set_xlabel("guidance weight")
    ax_w.set_ylabel("FID / Dist")
    for ax in (ax_qd, ax_qf):
        ax.legend(fontsize=7)
    handles = ax_w.get_legend_handles_labels()
    h2 = ax_w2.get_legend_handles_labels()
    ax_w.legend(handles[0] + h2[0], handles[1] + h2[1], fontsize=7)
    fig.suptitle(title)
    fig.subplots_adjust(left=0.06, right=0.93, bottom=0.13, top=0.88, wspace=0.35)
    return _save(fig, path)


def plot_camera_profile(
    distributions: Mapping[str, Mapping[str, Mapping[str, float]]],
    path: PathLike,
    *,
    shots: Sequence[tuple[float, float, str]] = (),
    sizes: Sequence[str] = ("long", "full", "medium", "closeup", "face"),
    panels: Sequence[str] = ("size", "vertical", "roll", "fov"),
    title: str = "Camera style",
) -> Path:
    """A camera profile as a picture: the shot timeline strip (``shots``: (start s, end s, size) each, coloured by
    size) and one bar panel per statistic of ``panels``, one colour per profile.

    Args:
        distributions: profile label → statistic → bin → fraction (``CameraProfile.distribution``).
        path: the ``.png`` to write.
        shots: the shots of one camera (none: no strip).
        sizes: the size labels, in the strip's colour order.
        panels: the statistics to draw (a profile without one is left out of that panel).
        title: the figure title.

    Raises:
        ConfigError: no profile, a shot of an unknown size or with end <= start, a non-PNG path.
        MissingDependencyError: matplotlib is not installed.
    """
    if not isinstance(distributions, Mapping) or not distributions:
        raise ConfigError("distributions: expected a non-empty mapping of profile label → statistic → bins")
    for a, b, size in shots:
        if size not in sizes or not (np.isfinite(a) and np.isfinite(b) and b > a):
            raise ConfigError(f"shot ({a}, {b}, {size!r}): expected start < end and a size of {', '.join(sizes)}")
    rows = 2 if shots else 1
    fig = _figure(3.2 * len(panels), 2.2 * rows + 0.6)
    grid = fig.add_gridspec(rows, len(panels), height_ratios=[0.5, 1.0] if shots else [1.0])
    if shots:
        ax = fig.add_subplot(grid[0, :])
        for a, b, size in shots:
            ax.barh(0, b - a, left=a, height=0.8, color=_COLORS[sizes.index(size) % len(_COLORS)],
                    edgecolor="white", linewidth=0.5)
        handles = [ax.bar(0, 0, color=_COLORS[i % len(_COLORS)], label=s) for i, s in enumerate(sizes)]
        ax.legend(handles=handles, ncols=len(sizes), loc="upper center", bbox_to_anchor=(0.5, -0.35), fontsize=8)
        ax.set_yticks([])
        ax.set_xlim(0, max(b for _, b, _ in shots))
        ax.set_title("shots over time (seconds), coloured by size", fontsize=9)
    for j, stat in enumerate(panels):
        ax = fig.add_subplot(grid[rows - 1, j])
        have = {lab: d[stat] for lab, d in distributions.items() if d.get(stat)}
        if not have:
            ax.set_axis_off()
            continue
        bins = list(next(iter(have.values())))
        width = 0.8 / len(have)
        x = np.arange(len(bins))
        for i, (lab, dist) in enumerate(have.items()):
            ax.bar(x + (i - (len(have) - 1) / 2) * width, [dist.get(b_, 0.0) for b_ in bins], width, label=lab,
                   color=_COLORS[i % len(_COLORS)])
        ax.set_xticks(x, bins, fontsize=7, rotation=30)
        ax.set_ylim(0, 1)
        ax.set_title(stat, fontsize=9)
        if j == 0:
            ax.set_ylabel("fraction")
            if len(have) > 1:
                ax.legend(fontsize=7)
    fig.suptitle(title, fontsize=10)
    fig.subplots_adjust(left=0.06, right=0.98, bottom=0.16, top=0.86, hspace=0.9, wspace=0.3)
    return _save(fig, path)
