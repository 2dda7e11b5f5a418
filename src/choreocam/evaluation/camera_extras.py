"""Camera metrics beyond the papers: cuts per minute, shot sizes, on-screen time, jitter.

None of these is in DanceCamera3D's evaluation (spec dancecamera3d.md §8 lists the papers'
metrics; those live in :mod:`choreocam.evaluation.camera_features`); they are choreocam's own,
defined here with every threshold a parameter:

* **Cuts** — :func:`detect_camera_cuts` finds hard cuts in a sampled camera (a jump in eye, axes or
  view angle between two consecutive frames far larger than the local motion);
  :func:`key_frame_cuts` takes them from VMD key frames (keys at f and f + 1, MMD's cut idiom);
  :func:`cuts_per_minute` turns either into a rate.
* **Shot sizes** — :func:`shot_size_classes` / :func:`shot_size_histogram` classify every frame's
  shot features (S3/S2, S3/S1) of :func:`~choreocam.evaluation.camera_features.camera_shot_features`
  into :data:`SHOT_SIZES`; :func:`histogram_distance` / :func:`shot_size_distance` compare a
  result's histogram with the ground truth's.
* **On-screen time** — :func:`on_screen_time`: the fraction of frames in which the face (head and
  eyes joints) and the hands (wrists) are visible, from DCM visibility masks.
* **Jitter** — :func:`camera_jitter`: the mean squared jerk of the eye and of the camera axes.

Conventions are those of :mod:`choreocam.evaluation.camera_features`: eye/x_axis/y_axis/z_axis
(T, 3), right-handed, MMD units; fov (T,) degrees; 30 fps; (T, 60) masks in DCM joint order. A cut
"at frame f" means that frame f is the last of the old shot and f + 1 the first of the new one
(the convention of :func:`choreocam.formats.vmd.camera_cuts`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike
from scipy.ndimage import median_filter

from choreocam.core.errors import ConfigError
from choreocam.evaluation.camera_features import _as_array, _camera, _mask_list, _track, stack_features
from choreocam.geometry.skeletons import dcm_index

__all__ = [
    "FACE_JOINTS",
    "HAND_JOINTS",
    "SHOT_SIZES",
    "CameraJitter",
    "OnScreenTime",
    "ShotSizeRule",
    "camera_jitter",
    "cuts_per_minute",
    "detect_camera_cuts",
    "histogram_distance",
    "key_frame_cuts",
    "on_screen_time",
    "shot_size_classes",
    "shot_size_distance",
    "shot_size_histogram",
]

#: Shot-size classes, ordered from the tightest framing to none (the order of the histogram bins
#: and the ground distance of the earth mover's distance).
SHOT_SIZES: tuple[str, ...] = ("close_up", "medium", "long", "extreme_long", "absent")

#: DCM joints that stand for the face, and the wrists that stand for the hands.
FACE_JOINTS: tuple[str, ...] = ("頭", "両目", "左目", "右目")
HAND_JOINTS: tuple[str, ...] = ("左手首", "右手首")

_N_DCM_JOINTS = 60


# --------------------------------------------------------------------------------------------------
# cuts


def _positive(value: float, name: str, *, allow_zero: bool = False) -> float:
    ok = np.isfinite(value) and (value >= 0 if allow_zero else value > 0)
    if isinstance(value, bool) or not ok:
        raise ConfigError(f"{name}: expected a finite number {'>= 0' if allow_zero else '> 0'}, got {value!r}")
    return float(value)


def _axis_angle_steps(axis: np.ndarray) -> np.ndarray:
    """Angle (radians) between consecutive unit vectors: (T, 3) → (T − 1,)."""
    u = axis / np.maximum(np.linalg.norm(axis, axis=1, keepdims=True), 1e-12)
    return np.arccos(np.clip(np.sum(u[1:] * u[:-1], axis=1), -1.0, 1.0))


def detect_camera_cuts(
    eye: ArrayLike,
    x_axis: ArrayLike,
    y_axis: ArrayLike,
    z_axis: ArrayLike,
    fov: ArrayLike,
    *,
    ratio: float = 5.0,
    window: int = 15,
    min_eye_jump: float = 1.0,
    min_angle_jump: float = 5.0,
    min_fov_jump: float = 2.0,
) -> np.ndarray:
    """Hard cuts of a sampled camera: frame-to-frame jumps much larger than the local motion.

    choreocam's rule (not in the papers). For every pair of consecutive frames (t, t + 1) three step
    sizes are measured: the eye displacement ‖e_{t+1} − e_t‖ (MMD units), the largest angle any of
    the three axes turns (degrees), and the view-angle change |φ_{t+1} − φ_t| (degrees). A step is a
    jump when, for at least one of the three, it exceeds both

    * ``ratio`` × the median of the same step size over the ``window`` steps before and after it
      (the step itself excluded; edges repeat the first/last step), and
    * an absolute floor (``min_eye_jump``, ``min_angle_jump``, ``min_fov_jump``), so that noise on a
      still camera is not a cut.

    Consecutive jump steps (a cut spread over a blended frame) count as one cut at the first.
    DanceCamera3D cameras are 30 fps; one MMD unit is about 8 cm.

    Args:
        eye: (T, 3) eye positions.
        x_axis: (T, 3) right axes.
        y_axis: (T, 3) up axes.
        z_axis: (T, 3) facing axes.
        fov: (T,) vertical view angles in degrees.
        ratio: how many times the local median a jump must be (> 1).
        window: steps on each side of the local median (≥ 1).
        min_eye_jump: floor of the eye jump in MMD units (≥ 0).
        min_angle_jump: floor of the axis turn in degrees (≥ 0).
        min_fov_jump: floor of the view-angle change in degrees (≥ 0).

    Returns:
        (n,) int64 sorted cut frames f (frame f is the last of the old shot, f + 1 the first of
        the new one).

    Raises:
        ConfigError: mis-shaped or non-finite cameras, or a bad threshold.
    """
    e, x, y, z, f = _camera(eye, x_axis, y_axis, z_axis, fov)
    if not (np.isfinite(ratio) and ratio > 1):
        raise ConfigError(f"ratio: expected a finite number > 1, got {ratio!r}")
    if isinstance(window, bool) or not isinstance(window, (int, np.integer)) or window < 1:
        raise ConfigError(f"window: expected an integer >= 1, got {window!r}")
    floors = (
        _positive(min_eye_jump, "min_eye_jump", allow_zero=True),
        _positive(min_angle_jump, "min_angle_jump", allow_zero=True),
        _positive(min_fov_jump, "min_fov_jump", allow_zero=True),
    )
    if e.shape[0] < 2:
        return np.zeros(0, dtype=np.int64)
    eye_step = np.linalg.norm(np.diff(e, axis=0), axis=1)
    angle_step = np.degrees(np.max(np.stack([_axis_angle_steps(a) for a in (x, y, z)]), axis=0))
    fov_step = np.abs(np.diff(f))
    footprint = np.ones(2 * window + 1, dtype=bool)
    footprint[window] = False  # the local median excludes the step itself
    jump = np.zeros(eye_step.shape[0], dtype=bool)
    for step, floor in zip((eye_step, angle_step, fov_step), floors, strict=True):
        local = median_filter(step, footprint=footprint, mode="nearest")
        jump |= (step > ratio * local) & (step > floor)
    first = jump & ~np.concatenate([[False], jump[:-1]])  # the first step of each run of jumps
    return np.flatnonzero(first).astype(np.int64)


def key_frame_cuts(key_frames: ArrayLike) -> np.ndarray:
    """Cuts of a VMD camera track from its key frame numbers: keys at f and f + 1 both exist.

    MMD does not tween between keys one frame apart, so such a pair is a hard cut. The same rule
    as :func:`choreocam.formats.vmd.camera_cuts` (restated here on plain frame numbers because the
    evaluation layer does not import ``formats``).

    Args:
        key_frames: (K,) integer key frame numbers (any order; duplicates allowed).

    Returns:
        (n,) int64 sorted unique cut frames f.

    Raises:
        ConfigError: ``key_frames`` is not a 1-D array of non-negative integers.
    """
    k = np.asarray(key_frames)
    if k.ndim != 1 or (k.size and not np.issubdtype(k.dtype, np.integer)):
        raise ConfigError(f"key_frames: expected a 1-D array of integer frame numbers, got {k.dtype} {k.shape}")
    if k.size and k.min() < 0:
        raise ConfigError(f"key_frames: expected non-negative frame numbers, got {k.min()}")
    frames = np.unique(k.astype(np.int64))
    if frames.size < 2:
        return frames[:0]
    return frames[:-1][np.diff(frames) == 1]


def cuts_per_minute(
    cut_frames: ArrayLike | Sequence[ArrayLike],
    n_frames: int | Sequence[int],
    *,
    fps: float = 30.0,
) -> float:
    """Cut rate: number of cuts per minute of camera (choreocam's metric).

    For a set, pass a list of per-piece cut arrays and a list of frame counts: the rate is the total
    number of cuts over the total duration (pieces weighted by length).

    Args:
        cut_frames: (n,) cut frames of one piece (from :func:`detect_camera_cuts` or
            :func:`key_frame_cuts`), or a list of them.
        n_frames: the piece's frame count T (or a list, one per piece); cuts must lie in [0, T − 2].
        fps: frame rate.

    Returns:
        Cuts per minute (float).

    Raises:
        ConfigError: mismatched lists, a non-positive total duration, or a cut outside its piece.
    """
    fps = _positive(fps, "fps")
    if np.ndim(n_frames) == 0:
        pieces, counts = [cut_frames], [n_frames]
    else:
        pieces, counts = list(cut_frames), list(n_frames)  # type: ignore[arg-type]
        if len(pieces) != len(counts):
            raise ConfigError(f"cut_frames: has {len(pieces)} pieces but n_frames has {len(counts)}")
    total_cuts = 0
    for i, (cuts, n) in enumerate(zip(pieces, counts, strict=True)):
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 0:
            raise ConfigError(f"n_frames[{i}]: expected a non-negative integer frame count, got {n!r}")
        c = np.asarray(cuts)
        if c.ndim != 1:
            raise ConfigError(f"cut_frames[{i}]: expected a 1-D array of cut frames, got shape {c.shape}")
        if c.size and (c.min() < 0 or c.max() > n - 2):
            raise ConfigError(f"cut_frames[{i}]: must be in [0, {n - 2}] for {n} frames, got {c.min()}..{c.max()}")
        total_cuts += c.size
    minutes = sum(int(n) for n in counts) / fps / 60.0
    if minutes <= 0:
        raise ConfigError("n_frames: the total duration is 0 frames")
    return total_cuts / minutes


# --------------------------------------------------------------------------------------------------
# shot sizes


@dataclass(frozen=True)
class ShotSizeRule:
    """Thresholds that map shot features (S3/S2, S3/S1) to :data:`SHOT_SIZES` (choreocam's rule).

    S3/S2 is the fraction of the (square) screen covered by the bounding box of the visible joints,
    S3/S1 the fraction of the whole body's bounding box that is inside the shot. A frame is

    * ``"absent"`` when S3/S2 ≤ ``absent`` (no joint visible, or a degenerate box);
    * else, when the whole body is in shot (S3/S1 ≥ ``whole_body``): ``"extreme_long"`` when the
      body covers less than ``extreme_long`` of the screen, else ``"long"`` (a full shot);
    * else (the body is cropped): ``"medium"`` when S3/S1 ≥ ``medium`` (roughly waist or knees up),
      else ``"close_up"`` (head and shoulders or a detail).

    A long shot with the dancer partly off-screen is classed by its cropping (medium or close-up);
    the boxes are joint boxes, so arm poses change them.
    """

    absent: float = 1e-6
    """S3/S2 at or below which nothing of the dancer is framed."""
    whole_body: float = 0.9
    """S3/S1 at or above which the whole body counts as in shot."""
    medium: float = 0.25
    """S3/S1 at or above which a cropped body is a medium shot (below: close-up)."""
    extreme_long: float = 0.05
    """S3/S2 below which a whole-body shot is an extreme long shot."""

    def __post_init__(self) -> None:
        for name in ("absent", "whole_body", "medium", "extreme_long"):
            value = getattr(self, name)
            if not (np.isfinite(value) and 0 <= value <= 1):
                raise ConfigError(f"ShotSizeRule.{name}: expected a number in [0, 1], got {value!r}")
        if not self.medium < self.whole_body:
            raise ConfigError(
                f"ShotSizeRule.medium: expected below whole_body ({self.whole_body}), got {self.medium}"
            )


def shot_size_classes(
    shot_features: ArrayLike | Sequence[ArrayLike], *, rule: ShotSizeRule | None = None
) -> np.ndarray:
    """Shot-size class of every frame (indices into :data:`SHOT_SIZES`), choreocam's rule.

    Args:
        shot_features: (N, 2) features (S3/S2, S3/S1) or a list of per-piece arrays, from
            :func:`~choreocam.evaluation.camera_features.camera_shot_features` (spec dancecamera3d.md §8.2).
        rule: the thresholds (:class:`ShotSizeRule` defaults when None).

    Returns:
        (N,) int64 class indices.

    Raises:
        ConfigError: mis-shaped or non-finite features.
    """
    rule = ShotSizeRule() if rule is None else rule
    feats = stack_features(shot_features, width=2, name="shot_features")
    if not np.all(np.isfinite(feats)):
        raise ConfigError("shot_features: contains NaN or infinite values")
    screen, body = feats[:, 0], feats[:, 1]
    whole = body >= rule.whole_body
    cls = np.where(
        whole,
        np.where(screen < rule.extreme_long, SHOT_SIZES.index("extreme_long"), SHOT_SIZES.index("long")),
        np.where(body >= rule.medium, SHOT_SIZES.index("medium"), SHOT_SIZES.index("close_up")),
    )
    cls = np.where(screen <= rule.absent, SHOT_SIZES.index("absent"), cls)
    return cls.astype(np.int64)


def shot_size_histogram(
    shot_features: ArrayLike | Sequence[ArrayLike], *, rule: ShotSizeRule | None = None
) -> np.ndarray:
    """Fraction of frames in each shot size (bins in :data:`SHOT_SIZES` order), pooled over pieces.

    Args:
        shot_features: (N, 2) shot features or a list of per-piece arrays (spec dancecamera3d.md §8.2).
        rule: the thresholds (:class:`ShotSizeRule` defaults when None).

    Returns:
        (5,) float64 fractions summing to 1.

    Raises:
        ConfigError: mis-shaped features or no frames.
    """
    cls = shot_size_classes(shot_features, rule=rule)
    if cls.size == 0:
        raise ConfigError("shot_features: no frames to histogram")
    return np.bincount(cls, minlength=len(SHOT_SIZES)).astype(np.float64) / cls.size


def histogram_distance(
    p: ArrayLike, q: ArrayLike, *, metric: Literal["total_variation", "emd"] = "total_variation"
) -> float:
    """Distance between two histograms over the same ordered bins, in [0, 1].

    ``"total_variation"``: ½ Σ |p − q|. ``"emd"``: the earth mover's distance with ground distance
    |i − j| / (K − 1) between bins i and j (for 1-D bins Σ |CDF_p − CDF_q| / (K − 1)), so moving all
    mass from the first bin to the last costs 1. Both inputs are normalised to sum 1.

    Args:
        p: (K,) non-negative bin weights.
        q: (K,) non-negative bin weights.
        metric: ``"total_variation"`` or ``"emd"``.

    Returns:
        The distance (float, 0 for equal histograms).

    Raises:
        ConfigError: mismatched or negative histograms, an empty histogram, or an unknown metric.
    """
    if metric not in ("total_variation", "emd"):
        raise ConfigError(f"metric: expected 'total_variation' or 'emd', got {metric!r}")
    a, b = _as_array(p, "p"), _as_array(q, "q")
    for name, h in (("p", a), ("q", b)):
        if h.ndim != 1 or h.size < 2:
            raise ConfigError(f"{name}: expected a 1-D histogram with at least 2 bins, got shape {h.shape}")
        if not np.all(np.isfinite(h)) or np.any(h < 0) or h.sum() <= 0:
            raise ConfigError(f"{name}: expected finite non-negative weights with a positive sum")
    if a.shape != b.shape:
        raise ConfigError(f"q: has {b.size} bins but p has {a.size}")
    a, b = a / a.sum(), b / b.sum()
    if metric == "total_variation":
        return float(0.5 * np.abs(a - b).sum())
    return float(np.abs(np.cumsum(a - b)[:-1]).sum() / (a.size - 1))


def shot_size_distance(
    pred_features: ArrayLike | Sequence[ArrayLike],
    gt_features: ArrayLike | Sequence[ArrayLike],
    *,
    metric: Literal["total_variation", "emd"] = "total_variation",
    rule: ShotSizeRule | None = None,
) -> float:
    """Distance between the shot-size histograms of a result set and the ground truth.

    Args:
        pred_features: result shot features, (N, 2) or per-piece.
        gt_features: ground-truth shot features, (M, 2) or per-piece.
        metric: ``"total_variation"`` or ``"emd"`` (see :func:`histogram_distance`).
        rule: the thresholds (:class:`ShotSizeRule` defaults when None).

    Returns:
        The histogram distance in [0, 1].

    Raises:
        ConfigError: mis-shaped features or an unknown metric.
    """
    return histogram_distance(
        shot_size_histogram(pred_features, rule=rule), shot_size_histogram(gt_features, rule=rule), metric=metric
    )


# --------------------------------------------------------------------------------------------------
# on-screen time


@dataclass(frozen=True)
class OnScreenTime:
    """Fractions of frames (pooled over pieces) in which body parts are visible."""

    face: float
    """The face is visible (see :func:`on_screen_time` for the rule)."""
    left_hand: float
    """The left wrist (左手首) is visible."""
    right_hand: float
    """The right wrist (右手首) is visible."""
    any_hand: float
    """At least one wrist is visible."""
    both_hands: float
    """Both wrists are visible."""

    def to_dict(self) -> dict[str, float]:
        """The fields as a plain dict."""
        return {
            "face": self.face, "left_hand": self.left_hand, "right_hand": self.right_hand,
            "any_hand": self.any_hand, "both_hands": self.both_hands,
        }


def on_screen_time(masks: Sequence[ArrayLike], *, face_rule: Literal["any", "all"] = "any") -> OnScreenTime:
    """On-screen time of the face and the hands from DCM visibility masks (choreocam's metric).

    The face counts as on screen in a frame when any (``face_rule="any"``) or all (``"all"``) of
    :data:`FACE_JOINTS` (頭, 両目, 左目, 右目) are visible; a hand when its wrist (左手首 / 右手首) is.
    The masks are those of spec dancecamera3d.md §6.2 (:func:`camera_visibility`).

    Args:
        masks: per-piece (T_i, 60) masks in DCM joint order (bool or 0/1).
        face_rule: ``"any"`` or ``"all"``.

    Returns:
        :class:`OnScreenTime` with fractions in [0, 1] over all frames of all pieces.

    Raises:
        ConfigError: masks that are not (T, 60) binary, no frames, or an unknown ``face_rule``.
    """
    if face_rule not in ("any", "all"):
        raise ConfigError(f"face_rule: expected 'any' or 'all', got {face_rule!r}")
    ms = _mask_list(masks, "masks")
    if ms[0].shape[1] != _N_DCM_JOINTS:
        raise ConfigError(f"masks: expected {_N_DCM_JOINTS} DCM joints per frame, got {ms[0].shape[1]}")
    m = np.concatenate(ms, axis=0)
    if m.shape[0] == 0:
        raise ConfigError("masks: the pieces contain no frames")
    face_cols = m[:, [dcm_index(n) for n in FACE_JOINTS]]
    face = face_cols.any(axis=1) if face_rule == "any" else face_cols.all(axis=1)
    left, right = m[:, dcm_index(HAND_JOINTS[0])], m[:, dcm_index(HAND_JOINTS[1])]
    return OnScreenTime(
        face=float(face.mean()), left_hand=float(left.mean()), right_hand=float(right.mean()),
        any_hand=float((left | right).mean()), both_hands=float((left & right).mean()),
    )


# --------------------------------------------------------------------------------------------------
# jitter


@dataclass(frozen=True)
class CameraJitter:
    """Mean squared jerk of a camera (choreocam's smoothness metric; lower is smoother)."""

    eye: float
    """Mean of ‖d³e/dt³‖² over the jerk samples, (MMD units / s³)²."""
    axes: float
    """Mean over the three unit axes of their mean ‖d³a/dt³‖², (1 / s³)²."""
    samples: int
    """Jerk samples used (T − 3 minus those whose stencil crosses a cut); 0 gives NaN values."""


def camera_jitter(
    eye: ArrayLike,
    x_axis: ArrayLike,
    y_axis: ArrayLike,
    z_axis: ArrayLike,
    *,
    fps: float = 30.0,
    cut_frames: ArrayLike | None = None,
) -> CameraJitter:
    """Camera jitter: the mean squared jerk of the eye and of the axes (choreocam's metric).

    The jerk at sample t is the third finite difference (s_{t+3} − 3s_{t+2} + 3s_{t+1} − s_t)·fps³,
    t = 0 … T − 4. A cut is a jump by design, not jitter: samples whose stencil t … t + 3 contains a
    cut (a cut f with t ≤ f < t + 3) are left out when ``cut_frames`` is given.

    Args:
        eye: (T, 3) eye positions, T ≥ 4.
        x_axis: (T, 3) right axes.
        y_axis: (T, 3) up axes.
        z_axis: (T, 3) facing axes.
        fps: frame rate.
        cut_frames: (n,) cut frames (:func:`detect_camera_cuts`, :func:`key_frame_cuts`) to leave out.

    Returns:
        :class:`CameraJitter`.

    Raises:
        ConfigError: mis-shaped or non-finite inputs, fewer than 4 frames, or cuts outside the piece.
    """
    fps = _positive(fps, "fps")
    e, x, y, z = _track(eye, x_axis, y_axis, z_axis)
    n = e.shape[0]
    if n < 4:
        raise ConfigError(f"eye: jerk needs at least 4 frames, got {n}")
    keep = np.ones(n - 3, dtype=bool)
    if cut_frames is not None:
        c = np.asarray(cut_frames)
        if c.ndim != 1 or (c.size and not np.issubdtype(c.dtype, np.integer)):
            raise ConfigError(f"cut_frames: expected a 1-D integer array, got {c.dtype} {c.shape}")
        if c.size and (c.min() < 0 or c.max() > n - 2):
            raise ConfigError(f"cut_frames: cuts must lie in [0, {n - 2}] for {n} frames, got {c.min()}..{c.max()}")
        crossing = np.zeros(n + 1, dtype=np.int64)  # difference array: cut f removes samples f − 2 … f
        np.add.at(crossing, np.maximum(c - 2, 0), 1)
        np.add.at(crossing, c + 1, -1)
        keep = np.cumsum(crossing)[: n - 3] == 0
    samples = int(keep.sum())
    if samples == 0:
        return CameraJitter(eye=float("nan"), axes=float("nan"), samples=0)
    scale = fps**3

    def msj(s: np.ndarray) -> float:
        jerk = np.diff(s, n=3, axis=0)[keep] * scale
        return float(np.mean(np.sum(jerk**2, axis=1)))

    return CameraJitter(eye=msj(e), axes=float(np.mean([msj(a) for a in (x, y, z)])), samples=samples)
