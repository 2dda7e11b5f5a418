"""The evaluation suite: the papers' tables from arrays — a GT row and a prediction row, plus extras.

Dance (:func:`evaluate_dance`) reproduces the Bailando table (FID_k, FID_g, Div_k, Div_g, BAS, spec
dance.md §7) and EDGE's PFC (§6.7) under a named :class:`DanceProtocol`; camera
(:func:`evaluate_camera`) reproduces DanceCamera3D's Table 2 (FID_k, FID_s, Dist_k, Dist_s, DMR, LCD,
spec dancecamera3d.md §8). Both return a :class:`MetricReport`; :func:`aggregate_runs` turns the
reports of several seeds into mean ± std and :func:`markdown_table` prints a report the way the
papers do (GT row first, the protocol stated under the table).

Everything here is pure: arrays in, numbers out. Reading folders is
:mod:`choreocam.pipelines.evaluate`'s job.

Dance protocols (:data:`DANCE_PROTOCOLS`; every rule is a field, not a hidden constant):

* ``"bailando"`` (spec §7.1): joints y-up at 60 fps (other rates are resampled, z-up is rotated);
  "zero start"; features on the **first 1200 frames** of each prediction, the reference set full
  length; BAS on the full-length prediction (σ = 3 frames at 60 fps, music → dance); the FID
  reference set is every AIST++ sequence (1363); the GT row's FID/Div/BAS/PFC are those of the
  ground-truth dances of the test music (crossmodal test + val, 40 dances, treated like predictions):
  on the real data this reproduces the published row (FID_k 16.94, FID_g 10.49, Div_k 8.27, Div_g 7.51
  against 17.10 / 10.60 / 8.19 / 7.45). The spec's §7.5 reads the GT row's Div as the 1363 sequences'
  diversity (9.48 / 7.32 here), which does not reproduce it: that value is the extra column
  ``Div_k_reference`` / ``Div_g_reference``.
* ``"edge"`` (spec §6.7, §8.2): EDGE's 5-s clips — every sequence (prediction and GT) is cut into
  300-frame windows at 60 fps every 150 frames (2.5 s); the features, BAS and PFC are per clip.
* ``"enchantdance"`` (spec §1.5, §5.8; paper only, our reading): 240-frame windows every 40 frames
  at 60 fps; PFC at 60 fps with y up (the paper changes Δt and the axis without saying how).

PFC is always EDGE's term (z-up, 30 fps unless the protocol says otherwise) × 10⁴, averaged over
sequences (or clips). Where a set lacks music beats, BAS is ``None``.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from choreocam.core.errors import ConfigError

__all__ = [
    "CAMERA_COLUMNS",
    "DANCE_COLUMNS",
    "DANCE_PROTOCOLS",
    "GT_LABEL",
    "CameraPiece",
    "DanceProtocol",
    "DanceSequence",
    "MetricReport",
    "aggregate_runs",
    "clip_windows",
    "evaluate_camera",
    "evaluate_dance",
    "markdown_table",
    "resample_joints",
]

#: The columns of the papers' dance table (Bailando Table 1 + EDGE's PFC).
DANCE_COLUMNS: tuple[str, ...] = ("FID_k", "FID_g", "Div_k", "Div_g", "BAS", "PFC")
#: The columns of DanceCamera3D's Table 2.
CAMERA_COLUMNS: tuple[str, ...] = ("FID_k", "FID_s", "Dist_k", "Dist_s", "DMR", "LCD")
#: The label of the ground-truth row.
GT_LABEL = "Ground Truth"
#: Which way is better, shown in the table header: lower, higher, or closer to the GT row.
_DIRECTION = {"FID_k": "↓", "FID_g": "↓", "FID_s": "↓", "Div_k": "→", "Div_g": "→", "Dist_k": "→", "Dist_s": "→",
              "BAS": "↑", "PFC": "↓", "DMR": "↓", "LCD": "↓"}
_PFC_SCALE = 1e4


# -- reports ---------------------------------------------------------------------------------------------------
@dataclass
class MetricReport:
    """The result of one suite run (or of several, aggregated).

    Attributes:
        kind: ``"dance"`` or ``"camera"``.
        protocol: the protocol's name (``"bailando"``, ``"edge"``, ``"enchantdance"``, ``"dancecamera3d"``).
        description: one line stating the protocol, printed under the table.
        columns: the paper's metric columns, in table order.
        rows: label → metric → value (``None`` where the paper leaves the cell empty); the GT row first.
        extras: label → further metric → value (issue #8 §3; not in the paper's table).
        std: label → metric → standard deviation over runs (empty for a single run).
        n_runs: how many runs the values average.
        counts: sizes of the sets (sequences, clips, pieces, feature samples).
        features: label → feature name → (N, D) array (for the plots; not serialised by :meth:`to_dict`).
        meta: free-form run information (e.g. ``{"guidance": 2.0}``), serialised as is.
    """

    kind: str
    protocol: str
    description: str
    columns: tuple[str, ...]
    rows: dict[str, dict[str, float | None]]
    extras: dict[str, dict[str, float | None]] = field(default_factory=dict)
    std: dict[str, dict[str, float | None]] = field(default_factory=dict)
    n_runs: int = 1
    counts: dict[str, int] = field(default_factory=dict)
    features: dict[str, dict[str, np.ndarray]] = field(default_factory=dict, repr=False)
    meta: dict[str, Any] = field(default_factory=dict)

    @property
    def labels(self) -> list[str]:
        """Row labels, GT first."""
        return list(self.rows)

    @property
    def prediction_label(self) -> str:
        """The (first) row that is not the GT row."""
        return next(k for k in self.rows if k != GT_LABEL)

    def value(self, metric: str, label: str | None = None) -> float | None:
        """A cell of the table or of the extras (``label`` defaults to the prediction row).

        Raises:
            ConfigError: unknown label or metric.
        """
        lab = self.prediction_label if label is None else label
        if lab not in self.rows:
            raise ConfigError(f"no row {lab!r} in the report (rows: {', '.join(self.rows)})")
        if metric in self.rows[lab]:
            return self.rows[lab][metric]
        if metric in self.extras.get(lab, {}):
            return self.extras[lab][metric]
        raise ConfigError(f"no metric {metric!r} in row {lab!r} (have {', '.join(self.rows[lab])}"
                          f"{', ' + ', '.join(self.extras.get(lab, {})) if self.extras.get(lab) else ''})")

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dict (floats, None, lists); features are left out.

        For camera reports ``"dancecamera3d"`` repeats the values under the reference's
        ``metrics_new.json`` keys (spec dancecamera3d.md §8.4).
        """
        out: dict[str, Any] = {
            "kind": self.kind, "protocol": self.protocol, "description": self.description,
            "columns": list(self.columns), "rows": _jsonable(self.rows), "extras": _jsonable(self.extras),
            "n_runs": self.n_runs, "counts": dict(self.counts), "meta": _jsonable(self.meta),
        }
        if self.std:
            out["std"] = _jsonable(self.std)
        if self.kind == "camera" and GT_LABEL in self.rows and len(self.rows) > 1:
            p, g = self.rows[self.prediction_label], self.rows[GT_LABEL]
            out["dancecamera3d"] = {
                "result": {"fid_k_res": p.get("FID_k"), "div_k_res": p.get("Dist_k"), "fid_s_res": p.get("FID_s"),
                           "div_s_res": p.get("Dist_s"), "res_dmr": p.get("DMR"), "lcd": p.get("LCD")},
                "test": {"div_k_test": g.get("Dist_k"), "div_s_test": g.get("Dist_s"), "test_dmr": g.get("DMR")},
            }
        return out


def _jsonable(x: Any) -> Any:
    if isinstance(x, Mapping):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return _jsonable(x.tolist())
    if isinstance(x, np.generic):
        return _jsonable(x.item())
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x


def _fmt(v: float | None, s: float | None = None) -> str:
    if v is None or not math.isfinite(v):
        return "–"
    if abs(v) >= 1e5:
        text = f"{v:.3e}"
        return text + (f" ± {s:.2e}" if s is not None and math.isfinite(s) else "")
    digits = 4 if abs(v) < 1 else 3 if abs(v) < 100 else 2
    text = f"{v:.{digits}f}"
    if s is not None and math.isfinite(s):
        text += f" ± {s:.{digits}f}"
    return text


def markdown_table(report: MetricReport, *, extras: bool = True) -> str:
    """The report as a Markdown table shaped like the paper's: GT row first, the protocol stated under it.

    Metric headers carry the paper's direction marks (↓ lower is better, ↑ higher, → closer to GT).
    Aggregated reports show ``mean ± std``. With ``extras``, a second table lists the extra metrics.

    Raises:
        ConfigError: ``report`` is not a :class:`MetricReport`.
    """
    if not isinstance(report, MetricReport):
        raise ConfigError(f"markdown_table needs a MetricReport, got {type(report).__name__}")

    def table(cols: Sequence[str], source: dict[str, dict[str, float | None]], std_key: str) -> list[str]:
        head = "| Method | " + " | ".join(f"{c}{_DIRECTION.get(c, '')}" for c in cols) + " |"
        lines = [head, "|" + "---|" * (len(cols) + 1)]
        for label in report.rows:
            vals = source.get(label, {})
            stds = report.std.get(label, {}) if report.n_runs > 1 else {}
            cells = [_fmt(vals.get(c), stds.get(f"{std_key}{c}")) for c in cols]
            lines.append(f"| {label} | " + " | ".join(cells) + " |")
        return lines

    lines = table(report.columns, report.rows, "")
    extra_cols: list[str] = []
    for label in report.rows:
        for k in report.extras.get(label, {}):
            if k not in extra_cols:
                extra_cols.append(k)
    if extras and extra_cols:
        lines += ["", *table(extra_cols, report.extras, "")]
    counts = ", ".join(f"{k} {v}" for k, v in report.counts.items())
    runs = f"; mean ± std over {report.n_runs} runs" if report.n_runs > 1 else ""
    lines += ["", f"Protocol: {report.protocol} — {report.description}{runs}."]
    if counts:
        lines.append(f"Counts: {counts}.")
    return "\n".join(lines) + "\n"


def aggregate_runs(reports: Sequence[MetricReport], *, ddof: int = 1) -> MetricReport:
    """Mean ± std of several runs (seeds) of the same evaluation.

    Every cell becomes the mean over the runs where it is defined (``None`` if in none); ``std``
    holds the standard deviation (``ddof=1``, the sample std, by default; 0 for a single run).
    Prediction features are concatenated over the runs, the GT features are the first run's.

    Raises:
        ConfigError: no report, or reports of different kinds, protocols, columns or rows.
    """
    items = list(reports) if not isinstance(reports, MetricReport) else [reports]
    if not items:
        raise ConfigError("aggregate_runs needs at least one report, got none")
    for i, r in enumerate(items):
        if not isinstance(r, MetricReport):
            raise ConfigError(f"reports[{i}]: expected a MetricReport, got {type(r).__name__}")
    first = items[0]
    for i, r in enumerate(items[1:], start=1):
        if (r.kind, r.protocol, r.columns, list(r.rows)) != (first.kind, first.protocol, first.columns,
                                                               list(first.rows)):
            raise ConfigError(f"reports[{i}]: {r.kind}/{r.protocol} with rows {list(r.rows)} cannot be averaged "
                              f"with {first.kind}/{first.protocol} with rows {list(first.rows)}")
    if ddof not in (0, 1):
        raise ConfigError(f"ddof must be 0 or 1, got {ddof!r}")

    def combine(tables: list[dict[str, dict[str, float | None]]]) -> tuple[dict, dict]:
        mean: dict[str, dict[str, float | None]] = {}
        std: dict[str, dict[str, float | None]] = {}
        labels = list(dict.fromkeys(k for t in tables for k in t))
        for label in labels:
            keys = list(dict.fromkeys(k for t in tables for k in t.get(label, {})))
            mean[label], std[label] = {}, {}
            for k in keys:
                vals = [t[label][k] for t in tables if t.get(label, {}).get(k) is not None]
                vals = [float(v) for v in vals if math.isfinite(float(v))]
                if not vals:
                    mean[label][k], std[label][k] = None, None
                    continue
                arr = np.asarray(vals)
                mean[label][k] = float(arr.mean())
                std[label][k] = float(arr.std(ddof=ddof)) if len(arr) > ddof else 0.0
        return mean, std

    rows, row_std = combine([r.rows for r in items])
    extras, extra_std = combine([r.extras for r in items])
    std = {label: {**row_std.get(label, {}), **extra_std.get(label, {})} for label in rows}
    feats: dict[str, dict[str, np.ndarray]] = {}
    for label in first.features:
        if label == GT_LABEL:
            feats[label] = dict(first.features[label])
            continue
        names = first.features[label]
        feats[label] = {n: np.concatenate([r.features[label][n] for r in items if n in r.features.get(label, {})])
                        for n in names}
    n_runs = sum(r.n_runs for r in items)
    return replace(first, rows=rows, extras=extras, std=std if len(items) > 1 else {}, n_runs=n_runs,
                   features=feats, meta={**first.meta, "runs": [_jsonable(r.meta) for r in items]})


# -- shared helpers --------------------------------------------------------------------------------------------
def _positive(value: Any, name: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating) or not (
        math.isfinite(value) and value > 0
    ):
        raise ConfigError(f"{name} must be a positive number, got {value!r}")
    return float(value)


def _up(value: Any, name: str) -> str:
    if value not in ("y", "z"):
        raise ConfigError(f"{name} must be 'y' or 'z', got {value!r}")
    return str(value)


def resample_joints(joints: np.ndarray, *, fps: float, target_fps: float) -> np.ndarray:
    """Resample ``(T, J, 3)`` joints from ``fps`` to ``target_fps`` by linear interpolation in time.

    Output frame ``k`` samples time ``k / target_fps``; there are ``round(T · target_fps / fps)``
    frames, times past the last input frame hold it. Integer down-sampling (60 → 30) therefore keeps
    every 2nd frame exactly, and 30 → 60 doubles the frame count (LODGE's convention, spec §7.1).

    Raises:
        ConfigError: not a (T, J, 3) array with T ≥ 1, or a non-positive rate.
    """
    j = np.asarray(joints, dtype=np.float64)
    if j.ndim != 3 or j.shape[2] != 3 or j.shape[0] < 1:
        raise ConfigError(f"joints must have shape (T, J, 3) with T >= 1, got {j.shape}")
    src, dst = _positive(fps, "fps"), _positive(target_fps, "target_fps")
    if src == dst:
        return j
    n = max(1, int(round(j.shape[0] * dst / src)))
    u = np.minimum(np.arange(n) * (src / dst), j.shape[0] - 1)
    lo = np.floor(u + 1e-9).astype(np.int64)
    lo = np.minimum(lo, j.shape[0] - 1)
    hi = np.minimum(lo + 1, j.shape[0] - 1)
    w = np.clip(u - lo, 0.0, 1.0)[:, None, None]
    return j[lo] * (1.0 - w) + j[hi] * w


def clip_windows(n_frames: int, *, length: int | None, stride: int | None) -> list[tuple[int, int]]:
    """``(start, stop)`` windows of ``length`` frames every ``stride`` while they fit (partial tails dropped).

    A sequence shorter than one window is kept whole (one window); ``length=None`` keeps every
    sequence whole.

    Raises:
        ConfigError: a non-positive length or stride.
    """
    if length is None:
        return [(0, int(n_frames))]
    if int(length) < 1 or stride is None or int(stride) < 1:
        raise ConfigError(f"clip length and stride must be positive integers, got {length!r} and {stride!r}")
    if n_frames <= length:
        return [(0, int(n_frames))]
    starts = range(0, int(n_frames) - int(length) + 1, int(stride))
    return [(s, s + int(length)) for s in starts]


def _check_set(items: Any, name: str) -> list[Any]:
    if isinstance(items, np.ndarray) and items.ndim == 3:
        raise ConfigError(f"{name}: expected a list of sequences, got one {items.shape} array")
    try:
        out = list(items)
    except TypeError:
        raise ConfigError(f"{name}: expected a list of sequences, got {type(items).__name__}") from None
    if not out:
        raise ConfigError(f"{name}: expected at least one sequence, got none")
    return out


def _min_samples(feats: np.ndarray, what: str) -> None:
    if len(feats) < 2:
        raise ConfigError(f"{what}: {len(feats)} feature sample(s); FID and diversity need at least 2 "
                          "(evaluate more sequences or longer ones)")


# -- dance -----------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class DanceProtocol:
    """How one paper turns joint sequences into its dance table.

    Attributes:
        name: the protocol's name.
        description: the line printed under the table.
        fps: the frame rate of every feature (sequences are resampled to it).
        pred_frames: features of predictions (and of the GT row's test dances) use only the first
            ``pred_frames`` frames at ``fps`` (Bailando's ``[:1200]``); ``None`` keeps all.
        clip_frames, clip_stride: cut every sequence into windows of ``clip_frames`` every ``clip_stride``
            frames at ``fps`` (EDGE's 5-s clips); ``None`` keeps whole sequences.
        bas_full_length: BAS on the un-truncated prediction (Bailando) instead of the truncated one.
        kinetic_variant: ``dance_kinetic_features`` variant (``"bailando"`` keeps the reference's quirk).
        bas_direction, bas_sigma: ``beat_align_score`` options (σ in frames at ``fps``).
        pfc_fps, pfc_up: frame rate and up axis of EDGE's PFC term.
        gt_split: AIST++ split of the FID reference set (``None`` = every sequence not ignored) —
            used by the folder pipeline.
        gt_test_splits: AIST++ splits whose GT dances form the GT row (treated like predictions).
    """

    name: str
    description: str
    fps: float = 60.0
    pred_frames: int | None = None
    clip_frames: int | None = None
    clip_stride: int | None = None
    bas_full_length: bool = False
    kinetic_variant: str = "bailando"
    bas_direction: str = "music_to_dance"
    bas_sigma: float = 3.0
    pfc_fps: float = 30.0
    pfc_up: str = "z"
    gt_split: str | None = None
    gt_test_splits: tuple[str, ...] = ("test",)


#: The named dance protocols (module docstring).
DANCE_PROTOCOLS: dict[str, DanceProtocol] = {
    "bailando": DanceProtocol(
        "bailando",
        "Bailando (metrics_new.py): y-up, 60 fps, zero start, predictions' first 1200 frames; FID/Div against "
        "every AIST++ sequence (GT statistics); BAS music→dance, σ 3 frames, full-length predictions; "
        "PFC as EDGE (z-up, 30 fps, ×10⁴)",
        pred_frames=1200, bas_full_length=True, gt_split=None, gt_test_splits=("test", "val"),
    ),
    "edge": DanceProtocol(
        "edge",
        "EDGE: 5-s clips every 2.5 s (300 frames every 150 at 60 fps) of predictions and GT; Bailando features "
        "per clip, FID/Div against the clips of every AIST++ sequence; BAS music→dance, σ 3 frames; "
        "PFC z-up, 30 fps, ×10⁴",
        clip_frames=300, clip_stride=150, gt_split=None, gt_test_splits=("test",),
    ),
    "enchantdance": DanceProtocol(
        "enchantdance",
        "EnchantDance (paper only; our reading): 240-frame windows every 40 at 60 fps; Bailando features per "
        "window, FID/Div against the windows of every AIST++ sequence; BAS music→dance, σ 3 frames; "
        "PFC y-up at 60 fps, ×10⁴",
        clip_frames=240, clip_stride=40, pfc_fps=60.0, pfc_up="y", gt_split=None, gt_test_splits=("test",),
    ),
}


@dataclass
class DanceSequence:
    """One dance: joint positions and, optionally, the music beats it should hit.

    Attributes:
        joints: (T, 24, 3) SMPL joint positions, metres.
        fps: frame rate of ``joints``.
        up: ``"y"`` (AIST++, Bailando) or ``"z"`` (EDGE's ``full_pose``).
        beats: music beat frame indices at ``fps`` (for BAS), or None.
        name: where it came from (file stem, sequence name).
    """

    joints: np.ndarray
    fps: float = 60.0
    up: str = "y"
    beats: np.ndarray | None = None
    name: str | None = None


def _protocol(protocol: str | DanceProtocol) -> DanceProtocol:
    if isinstance(protocol, DanceProtocol):
        return protocol
    if protocol not in DANCE_PROTOCOLS:
        raise ConfigError(f"dance protocol must be one of {', '.join(DANCE_PROTOCOLS)}, got {protocol!r}")
    return DANCE_PROTOCOLS[protocol]


def _as_sequence(item: Any, where: str, fps: float, up: str) -> DanceSequence:
    from choreocam.geometry.smpl import z_up_to_y_up  # noqa: PLC0415

    seq = item if isinstance(item, DanceSequence) else DanceSequence(joints=item, fps=fps, up=up)
    try:
        j = np.asarray(seq.joints, dtype=np.float64)
    except (TypeError, ValueError):
        raise ConfigError(f"{where}: joints must be a numeric (T, 24, 3) array") from None
    if j.ndim == 2 and j.shape[1] == 72:
        j = j.reshape(len(j), 24, 3)
    if j.ndim != 3 or j.shape[1:] != (24, 3) or len(j) < 3:
        raise ConfigError(f"{where}: joints must have shape (T, 24, 3) with T >= 3, got {j.shape}")
    if not np.isfinite(j).all():
        raise ConfigError(f"{where}: joints contain NaN or infinite values")
    f = _positive(seq.fps, f"{where}: fps")
    u = _up(seq.up, f"{where}: up")
    if u == "z":
        j = np.asarray(z_up_to_y_up(j))
    beats = None
    if seq.beats is not None:
        b = np.asarray(seq.beats, dtype=np.float64).reshape(-1)
        if not np.isfinite(b).all():
            raise ConfigError(f"{where}: beats must be finite frame indices")
        beats = b
    return DanceSequence(joints=j, fps=f, up="y", beats=beats, name=seq.name)


@dataclass
class _DanceSet:
    kinetic: np.ndarray
    geometric: np.ndarray
    bas: list[float]
    pfc: list[float]
    n_sequences: int
    clips: list[np.ndarray]  # the clips at the protocol's fps (for the extras; empty unless kept)
    n_with_beats: int = 0


def _dance_set(seqs: Iterable[DanceSequence], proto: DanceProtocol, *, truncate: bool, with_bas: bool,
               keep_clips: bool = True) -> _DanceSet:
    from choreocam.evaluation.beat_align import beat_align_score  # noqa: PLC0415
    from choreocam.evaluation.foot_contact import physical_foot_contact  # noqa: PLC0415
    from choreocam.evaluation.motion_features import (  # noqa: PLC0415
        dance_geometric_features,
        dance_kinetic_features,
    )
    from choreocam.geometry.smpl import y_up_to_z_up  # noqa: PLC0415

    kin, geo, bas, pfc, clips = [], [], [], [], []
    n_seqs = n_beats = 0
    for s in seqs:
        n_seqs += 1
        n_beats += s.beats is not None
        full = resample_joints(s.joints, fps=s.fps, target_fps=proto.fps)
        full = full - full[:1, :1, :]  # "zero start": subtract the frame-0 root from every joint and frame
        feat = full[: proto.pred_frames] if (truncate and proto.pred_frames is not None) else full
        beats = None if s.beats is None else np.round(s.beats * proto.fps / s.fps).astype(np.int64)
        windows = clip_windows(len(feat), length=proto.clip_frames, stride=proto.clip_stride)
        for a, b in windows:
            clip = feat[a:b] - feat[a:a + 1, :1, :]
            if keep_clips:
                clips.append(clip)
            kin.append(dance_kinetic_features(clip, fps=proto.fps, variant=proto.kinetic_variant))
            geo.append(dance_geometric_features(clip, fps=proto.fps))
            p = resample_joints(clip, fps=proto.fps, target_fps=proto.pfc_fps)
            if proto.pfc_up == "z":
                p = np.asarray(y_up_to_z_up(p))
            pfc.append(float(physical_foot_contact(p, fps=proto.pfc_fps, up=proto.pfc_up)))
            if with_bas and beats is not None and not proto.bas_full_length:
                bas.append(_bas(beat_align_score, clip, beats - a, proto))
        if with_bas and beats is not None and proto.bas_full_length:
            bas.append(_bas(beat_align_score, full, beats, proto))
    return _DanceSet(kinetic=np.asarray(kin, np.float64), geometric=np.asarray(geo, np.float64), bas=bas, pfc=pfc,
                     n_sequences=n_seqs, clips=clips, n_with_beats=n_beats)


def _bas(fn: Any, joints: np.ndarray, beats: np.ndarray, proto: DanceProtocol) -> float:
    """BAS of one sequence, NaN (left out of the mean) when it has no music beat or no kinematic beat."""
    inside = beats[(beats >= 0) & (beats < len(joints) - 1)]
    if inside.size == 0:
        return float("nan")
    try:
        return float(fn(joints, inside, direction=proto.bas_direction, sigma=proto.bas_sigma, fps=proto.fps))
    except ConfigError as exc:  # e.g. a motion without any kinematic beat: the reference would crash
        warnings.warn(f"BAS left out for one sequence: {exc}", stacklevel=4)
        return float("nan")


def _nanmean(values: list[float], scale: float = 1.0) -> float | None:
    vals = [v for v in values if math.isfinite(v)]
    return float(np.mean(vals)) * scale if vals else None


def evaluate_dance(
    pred: Sequence[DanceSequence | np.ndarray],
    gt: Sequence[DanceSequence | np.ndarray],
    *,
    protocol: str | DanceProtocol = "bailando",
    gt_test: Sequence[DanceSequence | np.ndarray] | None = None,
    fps: float = 60.0,
    up: str = "y",
    label: str = "Prediction",
    extras: bool = True,
) -> MetricReport:
    """The dance table (FID_k, FID_g, Div_k, Div_g, BAS, PFC) of a set of generated dances.

    Protocol: :data:`DANCE_PROTOCOLS` (module docstring; spec dance.md §7, §6.7). Features are
    ``dance_kinetic_features`` / ``dance_geometric_features`` per sequence (or clip) after the
    protocol's resampling, zero start, truncation and clipping; FID with both sets standardised by
    the ``gt`` statistics, Div the mean pairwise distance (standardised the same way); BAS the mean
    over predictions that have beats; PFC = 10⁴ × the mean per-sequence term.

    Args:
        pred: generated dances: :class:`DanceSequence` or (T, 24, 3) arrays (at ``fps``, ``up``).
        gt: the FID reference set (Bailando: every AIST++ sequence); items may also be zero-argument callables
            returning a sequence, loaded one at a time (the set is streamed). Its own diversity is reported as the GT
            row's extras ``Div_k_reference`` / ``Div_g_reference``, and as the GT row's Div when ``gt_test`` is
            not given.
        protocol: a name of :data:`DANCE_PROTOCOLS` or a :class:`DanceProtocol`.
        gt_test: the ground-truth dances of the evaluated music, processed like ``pred``: the GT
            row's FID/Div/BAS/PFC, as the published GT rows are computed (Bailando's 8.19 / 7.45 are the
            diversity of its 40 test + val dances); without it, the GT row's FID is empty and its Div/BAS/PFC
            come from ``gt``.
        fps, up: frame rate and up axis of plain arrays in the three sets.
        label: the prediction row's label.
        extras: add ``dance_extras`` (foot skating, freezing, jitter) per row.

    Returns:
        A :class:`MetricReport` with rows ``"Ground Truth"`` and ``label``; features
        ``"kinetic"`` (N, 72) and ``"geometric"`` (N, 32) per row.

    Raises:
        ConfigError: an unknown protocol, empty or malformed sets, or fewer than 2 feature samples.
    """
    from choreocam.evaluation.fid import average_pairwise_distance, frechet_distance  # noqa: PLC0415

    proto = _protocol(protocol)
    fps_f, up_s = _positive(fps, "fps"), _up(up, "up")
    if not isinstance(label, str) or not label or label == GT_LABEL:
        raise ConfigError(f"label must be a non-empty string other than {GT_LABEL!r}, got {label!r}")
    p_items, g_items = _check_set(pred, "pred"), _check_set(gt, "gt")
    t_items = None if gt_test is None else _check_set(gt_test, "gt_test")

    def dance_set(items: list[Any], name: str, **kw: Any) -> _DanceSet:
        seqs = (_as_sequence(x() if callable(x) else x, f"{name}[{i}]", fps_f, up_s) for i, x in enumerate(items))
        return _dance_set(seqs, proto, **kw)

    p_set = dance_set(p_items, "pred", truncate=True, with_bas=True)
    # the reference set is streamed: one sequence in memory at a time, its features kept, its clips only when
    # they make the GT row's extras
    g_set = dance_set(g_items, "gt", truncate=False, with_bas=t_items is None, keep_clips=t_items is None)
    t_set = None if t_items is None else dance_set(t_items, "gt_test", truncate=True, with_bas=True)
    for name, s in (("pred", p_set), ("gt", g_set), ("gt_test", t_set)):
        if s is not None:
            _min_samples(s.kinetic, name)

    def row(s: _DanceSet, *, fid: bool, div_set: _DanceSet) -> dict[str, float | None]:
        return {
            "FID_k": frechet_distance(s.kinetic, g_set.kinetic) if fid else None,
            "FID_g": frechet_distance(s.geometric, g_set.geometric) if fid else None,
            "Div_k": average_pairwise_distance(div_set.kinetic, reference=g_set.kinetic),
            "Div_g": average_pairwise_distance(div_set.geometric, reference=g_set.geometric),
            "BAS": _nanmean(s.bas),
            "PFC": _nanmean(s.pfc, _PFC_SCALE),
        }

    gt_set = t_set if t_set is not None else g_set
    gt_row = row(gt_set, fid=t_set is not None, div_set=gt_set)
    rows = {GT_LABEL: gt_row, label: row(p_set, fid=True, div_set=p_set)}
    reference_div = {"Div_k_reference": average_pairwise_distance(g_set.kinetic, reference=g_set.kinetic),
                     "Div_g_reference": average_pairwise_distance(g_set.geometric, reference=g_set.geometric)}
    extra_rows: dict[str, dict[str, float | None]] = {GT_LABEL: dict(reference_div)}
    if extras:
        extra_rows = {GT_LABEL: {**_dance_extras(gt_set, proto), **reference_div}, label: _dance_extras(p_set, proto)}
    counts = {"pred_sequences": p_set.n_sequences, "pred_samples": len(p_set.kinetic),
              "gt_sequences": g_set.n_sequences, "gt_samples": len(g_set.kinetic)}
    if t_set is not None:
        counts.update(gt_test_sequences=t_set.n_sequences, gt_test_samples=len(t_set.kinetic))
    counts["pred_with_beats"] = p_set.n_with_beats
    feats = {GT_LABEL: {"kinetic": g_set.kinetic, "geometric": g_set.geometric},
             label: {"kinetic": p_set.kinetic, "geometric": p_set.geometric}}
    return MetricReport(kind="dance", protocol=proto.name, description=proto.description, columns=DANCE_COLUMNS,
                        rows=rows, extras=extra_rows, counts=counts, features=feats)


def _dance_extras(s: _DanceSet, proto: DanceProtocol) -> dict[str, float | None]:
    """choreocam's extra dance metrics, averaged over the set's sequences (or clips) at the protocol's fps."""
    from choreocam.evaluation.dance_extras import freezing_score, motion_jitter  # noqa: PLC0415
    from choreocam.evaluation.foot_contact import foot_skating_ratio  # noqa: PLC0415

    per = []
    for c in s.clips:
        row: dict[str, float] = {"foot_skating": float(foot_skating_ratio(c, fps=proto.fps, up="y"))}
        try:
            row["freezing"] = float(freezing_score(c, fps=proto.fps))
        except ConfigError:  # a clip shorter than one freezing window
            pass
        if len(c) >= 4:
            row["jitter"] = float(motion_jitter(c, fps=proto.fps))
        per.append(row)
    return _mean_dicts(per)


def _mean_dicts(per: list[Any]) -> dict[str, float | None]:
    dicts = [p.to_dict() if hasattr(p, "to_dict") else dict(p) for p in per]
    keys = list(dict.fromkeys(k for d in dicts for k in d))
    out: dict[str, float | None] = {}
    for k in keys:
        vals = [float(d[k]) for d in dicts if isinstance(d.get(k), int | float | np.number) and d[k] is not None]
        vals = [v for v in vals if math.isfinite(v)]
        out[k] = float(np.mean(vals)) if vals else None
    return out


# -- camera ----------------------------------------------------------------------------------------------------
@dataclass
class CameraPiece:
    """One camera track with the dance it films (DCM camera-centric layout, spec dancecamera3d.md §3.2).

    Attributes:
        eye, x_axis, y_axis, z_axis: (T, 3) right-handed eye and unit right / up / facing axes (30 fps).
        fov: (T,) vertical view angle, degrees.
        joints: (F, 60, 3) DCM joint positions, F ≥ T (the first T frames are used).
        mask: (T, 60) visibility (None: computed with the DCM rule from the camera and joints).
        name: the piece's name (``"C_66_6"``); predictions are paired with GT pieces by name.
    """

    eye: np.ndarray
    x_axis: np.ndarray
    y_axis: np.ndarray
    z_axis: np.ndarray
    fov: np.ndarray
    joints: np.ndarray
    mask: np.ndarray | None = None
    name: str | None = None

    @property
    def n_frames(self) -> int:
        return int(np.shape(self.fov)[0])

    def camera(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        return self.eye, self.x_axis, self.y_axis, self.z_axis, self.fov


@dataclass
class _CameraSet:
    kinetic: list[np.ndarray]
    shot: list[np.ndarray]
    masks: list[np.ndarray]


def _camera_set(pieces: list[CameraPiece], name: str) -> _CameraSet:
    from choreocam.evaluation.camera_features import (  # noqa: PLC0415
        camera_kinetic_features,
        camera_shot_features,
        camera_visibility,
    )

    kin, shot, masks = [], [], []
    for i, p in enumerate(pieces):
        if not isinstance(p, CameraPiece):
            raise ConfigError(f"{name}[{i}]: expected a CameraPiece, got {type(p).__name__}")
        where = f"{name}[{i}]" + (f" ({p.name})" if p.name else "")
        try:
            mask = p.mask if p.mask is not None else camera_visibility(*p.camera(), p.joints)
            kin.append(camera_kinetic_features(*p.camera()))
            shot.append(camera_shot_features(*p.camera(), p.joints, mask))
        except ConfigError as exc:
            raise ConfigError(f"{where}: {exc}") from None
        masks.append(np.asarray(mask))
    return _CameraSet(kinetic=kin, shot=shot, masks=masks)


def _pairing(pred: list[CameraPiece], gt: list[CameraPiece]) -> list[int]:
    names = [g.name for g in gt]
    if all(p.name is not None for p in pred) and all(n is not None for n in names):
        if len(set(names)) != len(names):
            raise ConfigError("gt: piece names must be unique to pair predictions by name")
        index = {n: k for k, n in enumerate(names)}
        missing = [p.name for p in pred if p.name not in index]
        if missing:
            raise ConfigError(f"pred: no ground-truth piece named {', '.join(map(str, missing))}")
        return [index[p.name] for p in pred]  # type: ignore[index]
    if len(pred) != len(gt):
        raise ConfigError(f"pred has {len(pred)} pieces but gt has {len(gt)}; without names they pair by order")
    return list(range(len(pred)))


def evaluate_camera(
    pred: Sequence[CameraPiece],
    gt: Sequence[CameraPiece],
    *,
    label: str = "Prediction",
    extras: bool = True,
) -> MetricReport:
    """DanceCamera3D's Table 2 (FID_k, FID_s, Dist_k, Dist_s, DMR, LCD) of generated camera tracks.

    Protocol (spec dancecamera3d.md §8): kinetic features on non-overlapping 75-frame chunks, shot
    features per frame (last frame of each piece dropped), both pooled over pieces and standardised
    with the GT statistics; DMR over all frames of the set's masks; LCD pairs each prediction with
    the GT piece of the same name (or position), truncated to the prediction's length. The GT row
    has Dist_k, Dist_s and DMR (the paper leaves FID and LCD empty).

    Args:
        pred: the generated cameras (each with the GT joints of its piece and its own mask).
        gt: the ground-truth cameras of the test pieces.
        label: the prediction row's label.
        extras: add ``camera_extras`` (cuts per minute, shot-size histogram distance, on-screen time
            of face and hands, jerk) per row.

    Returns:
        A :class:`MetricReport` with rows ``"Ground Truth"`` and ``label``; features ``"kinetic"``
        (N, 10) and ``"shot"`` (N, 2) per row.

    Raises:
        ConfigError: empty or malformed sets, predictions without a GT piece, a prediction longer
            than its GT mask, or fewer than 2 feature samples.
    """
    from choreocam.evaluation.camera_features import (  # noqa: PLC0415
        dancer_missing_rate,
        dist_k,
        dist_s,
        fid_k,
        fid_s,
        limbs_capture_difference,
    )

    if not isinstance(label, str) or not label or label == GT_LABEL:
        raise ConfigError(f"label must be a non-empty string other than {GT_LABEL!r}, got {label!r}")
    p_list, g_list = _check_set(pred, "pred"), _check_set(gt, "gt")
    p_set, g_set = _camera_set(p_list, "pred"), _camera_set(g_list, "gt")
    pairs = _pairing(p_list, g_list)
    pk, gk = np.concatenate(p_set.kinetic), np.concatenate(g_set.kinetic)
    ps, gs = np.concatenate(p_set.shot), np.concatenate(g_set.shot)
    for what, arr in (("pred kinetic chunks", pk), ("gt kinetic chunks", gk), ("pred shot frames", ps),
                      ("gt shot frames", gs)):
        _min_samples(arr, what)
    gt_row: dict[str, float | None] = {
        "FID_k": None, "FID_s": None, "Dist_k": dist_k(gk, reference=gk), "Dist_s": dist_s(gs, reference=gs),
        "DMR": dancer_missing_rate(g_set.masks), "LCD": None,
    }
    try:
        lcd = limbs_capture_difference(p_set.masks, [g_set.masks[k] for k in pairs])
    except ConfigError as exc:
        raise ConfigError(f"LCD pairing: {exc}") from None
    pred_row: dict[str, float | None] = {
        "FID_k": fid_k(pk, gk), "FID_s": fid_s(ps, gs), "Dist_k": dist_k(pk, reference=gk),
        "Dist_s": dist_s(ps, reference=gs), "DMR": dancer_missing_rate(p_set.masks), "LCD": lcd,
    }
    extra_rows: dict[str, dict[str, float | None]] = {}
    hists: dict[str, np.ndarray] = {}
    if extras:
        extra_rows, hists = _camera_extras(p_list, g_list, p_set, g_set, label)
    counts = {"pred_pieces": len(p_list), "gt_pieces": len(g_list), "pred_frames": sum(p.n_frames for p in p_list),
              "gt_frames": sum(g.n_frames for g in g_list), "pred_chunks": len(pk), "gt_chunks": len(gk)}
    feats = {GT_LABEL: {"kinetic": gk, "shot": gs}, label: {"kinetic": pk, "shot": ps}}
    meta: dict[str, Any] = {}
    if hists:
        from choreocam.evaluation.camera_extras import SHOT_SIZES  # noqa: PLC0415

        for lab, h in hists.items():
            feats[lab]["shot_sizes"] = np.asarray(h, np.float64)[None, :]
        meta["shot_size_histogram"] = {lab: dict(zip(SHOT_SIZES, map(float, h), strict=True))
                                       for lab, h in hists.items()}
    return MetricReport(kind="camera", protocol="dancecamera3d",
                        description="DanceCamera3D (scripts/evaluate.py): 30 fps; kinetic features on 75-frame "
                                    "chunks, shot features per frame, FID/Dist standardised by the GT (test) set; "
                                    "DMR over all frames; LCD against the GT mask of the same piece",
                        columns=CAMERA_COLUMNS, rows={GT_LABEL: gt_row, label: pred_row}, extras=extra_rows,
                        counts=counts, features=feats, meta=meta)


def _camera_extras(p_list: list[CameraPiece], g_list: list[CameraPiece], p_set: _CameraSet, g_set: _CameraSet,
                   label: str) -> tuple[dict[str, dict[str, float | None]], dict[str, np.ndarray]]:
    """Extras per row, and the shot-size histograms (label → (5,) fractions)."""
    from choreocam.evaluation import camera_extras as ce  # noqa: PLC0415

    def row(pieces: list[CameraPiece], cams: _CameraSet) -> tuple[dict[str, float | None], np.ndarray]:
        cuts = [ce.detect_camera_cuts(*p.camera()) for p in pieces]
        cpm = ce.cuts_per_minute(cuts, [p.n_frames for p in pieces])
        ost = ce.on_screen_time(cams.masks)
        jit = [ce.camera_jitter(p.eye, p.x_axis, p.y_axis, p.z_axis, cut_frames=c)
               for p, c in zip(pieces, cuts, strict=True) if p.n_frames >= 4]
        n = sum(j.samples for j in jit)
        eye = sum(j.eye * j.samples for j in jit if j.samples) / n if n else None
        axes = sum(j.axes * j.samples for j in jit if j.samples) / n if n else None
        vals: dict[str, float | None] = {
            "cuts_per_min": cpm, "shot_size_tv": ce.shot_size_distance(cams.shot, g_set.shot),
            "face_on_screen": ost.face, "hands_on_screen": ost.any_hand, "jerk_eye": eye, "jerk_axes": axes,
        }
        return vals, ce.shot_size_histogram(cams.shot)

    g_vals, g_hist = row(g_list, g_set)
    p_vals, p_hist = row(p_list, p_set)
    return {GT_LABEL: g_vals, label: p_vals}, {GT_LABEL: g_hist, label: p_hist}
