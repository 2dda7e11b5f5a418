"""Camera style, measured: a profile of any camera filming a dance, pooled profiles (a style), their distance.

:func:`camera_profile` measures a camera track (an animator's camera VMD or the director's) against the dancer's
joints (DCM order), optionally against the music's beats. Every statistic is kept as **counts** in bins, so
profiles pool by adding counts (:func:`pool_profiles`) and a pooled profile is the same kind of object.

Statistics (frame-weighted unless said otherwise):

* ``shot_seconds`` (per shot): shot lengths in bins ``SHOT_SECONDS_BINS``;
* ``size``: the director's shot sizes of each frame (:func:`choreocam.director.analysis.classify_shots`'s rule);
* ``vertical``: the view's pitch: ``low`` (looking up more than 8°), ``eye``, ``high`` (looking down more than 15°);
* ``roll``: |roll| of the camera (its right axis out of the horizontal plane): ``level`` < 3°, ``slight`` < 10°,
  ``dutch`` < 25°, ``strong``;
* ``fov``: the vertical view angle in bins ``FOV_BINS``;
* ``move`` (per shot): ``whip`` (the view turns faster than 360°/s inside the shot), ``dolly_zoom`` (the view
  angle changes by 3° or more while the distance changes the other way by 10 % or more), ``zoom`` (view angle
  change ≥ 3°), ``orbit`` (azimuth about the dancer changes > 15°), ``crane`` (elevation changes > 8°),
  ``dolly`` (distance ratio beyond 1.12), ``truck`` (the eye travels > 10 % of the dancer's height otherwise),
  ``static`` — the first that applies;
* ``facing``: the camera in ``front`` of the dancer (within 60° of the line of action), at the ``side``, or
  at the ``back`` (beyond 120°);
* ``cut_on`` (per cut, with music): ``phrase`` (within :data:`CUT_TOLERANCE` frames of a phrase start),
  ``downbeat``, ``beat``, ``half_beat`` (half-way between two beats), ``off``;
* scalars: ``zooms_per_minute`` (shots with a view-angle change of 3° or more), ``dancer_missing`` (DCM DMR),
  ``head_on_screen`` and ``hands_on_screen`` (fraction of frames the head joint, and either wrist, is visible).

**Distance** (:func:`profile_distance`): per histogram the total-variation distance ``½ Σ |p − q|`` (0 = the
same distribution, 1 = disjoint); per scalar ``min(1, |a − b| / scale)`` with the scales of
:data:`SCALAR_SCALES`; shots per minute as a scalar with scale 10. The total is the mean over the statistics
both profiles have (``cut_on`` only when both were measured with music).
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from choreocam.convert.mmd_playback import CameraTrack
from choreocam.core.errors import ConfigError
from choreocam.director.analysis import _pose_slice, classify_shots, frame_sizes
from choreocam.director.framing import camera_sides, line_of_action
from choreocam.director.shots import SHOT_SIZES, resolve_body
from choreocam.geometry.camera import joint_visibility

__all__ = [
    "FOV_BINS",
    "HISTOGRAMS",
    "PROFILE_FORMAT",
    "PROFILE_VERSION",
    "SCALAR_SCALES",
    "SHOT_SECONDS_BINS",
    "STYLES",
    "CUT_TOLERANCE",
    "CameraProfile",
    "bundled_style_path",
    "camera_profile",
    "load_style",
    "pool_profiles",
    "profile_distance",
    "profile_from_json",
    "profile_table",
    "style_config",
]

PROFILE_FORMAT = "choreocam.camera-profile"
PROFILE_VERSION = 1
#: Upper edges (s) of the shot-length bins (the last bin is open).
SHOT_SECONDS_BINS = (1.0, 2.0, 3.0, 5.0, 8.0, 13.0)
#: Upper edges (degrees) of the view-angle bins (the last bin is open).
FOV_BINS = (15.0, 20.0, 25.0, 30.0, 40.0, 60.0)
MOVES = ("static", "truck", "dolly", "crane", "orbit", "zoom", "dolly_zoom", "whip")
#: Every histogram: name → its bin labels.
HISTOGRAMS: Mapping[str, tuple[str, ...]] = {
    "shot_seconds": tuple([f"<{b:g}" for b in SHOT_SECONDS_BINS] + [f">={SHOT_SECONDS_BINS[-1]:g}"]),
    "size": SHOT_SIZES,
    "vertical": ("low", "eye", "high"),
    "roll": ("level", "slight", "dutch", "strong"),
    "fov": tuple([f"<{b:g}" for b in FOV_BINS] + [f">={FOV_BINS[-1]:g}"]),
    "move": MOVES,
    "facing": ("front", "side", "back"),
    "cut_on": ("phrase", "downbeat", "beat", "half_beat", "off"),
}
#: Scale of each scalar in the distance: a difference of this much counts as 1.
SCALAR_SCALES: Mapping[str, float] = {"shots_per_minute": 10.0, "zooms_per_minute": 4.0, "dancer_missing": 0.05,
                                      "head_on_screen": 0.25, "hands_on_screen": 0.25}
_ZOOM_DEGREES = 3.0
#: A cut this many frames from a beat (at 30 fps: 67 ms) is on it.
CUT_TOLERANCE = 2


@dataclass
class CameraProfile:
    """A camera's style statistics (module docstring): bin counts per histogram, and frame-weighted scalars.

    Attributes:
        seconds: filmed seconds; n_shots: shots; n_cuts: cuts.
        counts: histogram name → bin label → count (frames, shots or cuts).
        sums: scalar name → frame-weighted sum (the scalar is ``sums[k] / frames``; ``zooms`` is a shot count).
        frames: frames measured.
        sources: what was measured (file names), pooled ones listed together.
        shots: one camera's shots (``start_s``, ``end_s``, ``size``, ``move``); empty for a pooled profile.
    """

    seconds: float
    n_shots: int
    n_cuts: int
    frames: int
    counts: dict[str, dict[str, float]]
    sums: dict[str, float]
    sources: list[str] = field(default_factory=list)
    shots: list[dict[str, Any]] = field(default_factory=list)

    @property
    def shots_per_minute(self) -> float:
        return 60.0 * self.n_shots / self.seconds if self.seconds > 0 else 0.0

    def scalar(self, name: str) -> float:
        if name == "shots_per_minute":
            return self.shots_per_minute
        if name == "zooms_per_minute":
            return 60.0 * self.sums["zooms"] / self.seconds if self.seconds > 0 else 0.0
        return self.sums[name] / max(self.frames, 1)

    def distribution(self, name: str) -> dict[str, float] | None:
        """The histogram as fractions (None when it has no count, e.g. ``cut_on`` without music)."""
        c = self.counts.get(name)
        if not c:
            return None
        total = sum(c.values())
        return {k: v / total for k, v in c.items()} if total > 0 else None

    def to_json(self) -> dict[str, Any]:
        return {"format": PROFILE_FORMAT, "version": PROFILE_VERSION, "sources": self.sources,
                "seconds": round(self.seconds, 4), "n_shots": self.n_shots, "n_cuts": self.n_cuts,
                "frames": self.frames, "counts": self.counts, "sums": {k: round(v, 6) for k, v in self.sums.items()},
                "shots": self.shots,
                "summary": {**{k: round(self.scalar(k), 4) for k in SCALAR_SCALES},
                            **{k: {b: round(x, 4) for b, x in (self.distribution(k) or {}).items()}
                               for k in HISTOGRAMS}}}


def profile_from_json(doc: Any, *, source: str = "profile") -> CameraProfile:
    """A profile from its JSON form (``to_json``).

    Raises:
        ConfigError: not a camera profile, another version, or missing/malformed fields (named).
    """
    if not isinstance(doc, dict) or doc.get("format") != PROFILE_FORMAT:
        fmt = doc.get("format") if isinstance(doc, dict) else None
        raise ConfigError(f"{source}: not a choreocam camera profile (format {fmt!r}, expected {PROFILE_FORMAT!r})")
    if doc.get("version") != PROFILE_VERSION:
        raise ConfigError(f"{source}: camera profile version {doc.get('version')!r}, this choreocam reads version "
                          f"{PROFILE_VERSION}")
    try:
        counts = {k: {b: float(v) for b, v in doc["counts"][k].items()} for k in doc["counts"]}
        sums = {k: float(v) for k, v in doc["sums"].items()}
        prof = CameraProfile(seconds=float(doc["seconds"]), n_shots=int(doc["n_shots"]), n_cuts=int(doc["n_cuts"]),
                             frames=int(doc["frames"]), counts=counts, sums=sums, sources=list(doc.get("sources", [])),
                             shots=[dict(s) for s in doc.get("shots", [])])
    except (KeyError, TypeError, ValueError, AttributeError) as exc:
        raise ConfigError(f"{source}: malformed camera profile ({type(exc).__name__}: {exc})") from None
    for k, labels in HISTOGRAMS.items():
        if k in prof.counts and set(prof.counts[k]) != set(labels):
            raise ConfigError(f"{source}: counts.{k} must have the bins {', '.join(labels)}")
    missing = [k for k in ("zooms", "dancer_missing", "head_on_screen", "hands_on_screen") if k not in prof.sums]
    if missing:
        raise ConfigError(f"{source}: sums lacks {', '.join(missing)}")
    return prof


def _bin(values: np.ndarray, edges: Sequence[float], labels: Sequence[str]) -> dict[str, float]:
    idx = np.searchsorted(np.asarray(edges), values, side="right")
    counts = np.bincount(idx, minlength=len(labels))
    return {lab: float(c) for lab, c in zip(labels, counts, strict=True)}


def _labels(values: np.ndarray, labels: Sequence[str]) -> dict[str, float]:
    return {lab: float(np.sum(values == i)) for i, lab in enumerate(labels)}


def _shot_move(eye: np.ndarray, z: np.ndarray, fov: np.ndarray, centre: np.ndarray, height: float, a: int, b: int,
               fps: float) -> str:
    if b - a < 2:
        return "static"
    rel = eye[[a, b - 1]] - centre[[a, b - 1]]
    dist = np.linalg.norm(rel, axis=1)
    ratio = dist[1] / max(dist[0], 1e-9)
    d_fov = float(fov[b - 1] - fov[a])
    turn = np.degrees(np.arccos(np.clip(np.sum(z[a + 1:b] * z[a:b - 1], axis=1), -1.0, 1.0))) * fps
    if turn.size and float(turn.max()) > 360.0:
        return "whip"
    if abs(d_fov) >= _ZOOM_DEGREES and ((d_fov > 0) == (ratio < 1.0)) and abs(math.log(ratio)) >= math.log(1.1):
        return "dolly_zoom"
    if float(fov[a:b].max() - fov[a:b].min()) >= _ZOOM_DEGREES:
        return "zoom"
    yaw = np.degrees(np.arctan2(rel[:, 0], rel[:, 2]))
    if abs(((yaw[1] - yaw[0]) + 180.0) % 360.0 - 180.0) > 15.0:
        return "orbit"
    elev = np.degrees(np.arcsin(np.clip(rel[:, 1] / np.maximum(dist, 1e-9), -1, 1)))
    if abs(elev[1] - elev[0]) > 8.0:
        return "crane"
    if ratio < 1 / 1.12 or ratio > 1.12:
        return "dolly"
    if float(np.linalg.norm(eye[a:b] - eye[a], axis=1).max()) > 0.1 * height:
        return "truck"
    return "static"


def camera_profile(track: CameraTrack, joints: np.ndarray, cuts: Sequence[int] | np.ndarray, *, fps: float = 30.0,
                   beats: Any = None, phrase_frames: Sequence[int] | None = None, source: str = "camera",
                   joint_map: Mapping[str, int] | None = None) -> CameraProfile:
    """Measure a camera (module docstring).

    Args:
        track: the sampled camera (:func:`choreocam.convert.mmd_playback.sample_camera_track`).
        joints: (F, J, 3) the dancer (DCM order, or any skeleton with ``joint_map``), on the camera's timeline.
        cuts: frames at which shots start (:func:`choreocam.director.analysis.cut_starts`).
        fps: frame rate.
        beats: a :class:`choreocam.audio.beats.BeatInfo` on the same timeline (for ``cut_on``), or None.
        phrase_frames: phrase starts on that timeline (with ``beats``).
        source: the name recorded in :attr:`CameraProfile.sources`.

    Raises:
        ConfigError: bad joints, or fewer than two frames.
    """
    body = resolve_body(joints, joint_map)
    n = min(len(track.samples.fov), body.n_frames)
    if n < 2:
        raise ConfigError(f"{source}: a camera profile needs at least 2 frames of camera and dance, got {n}")
    shots = classify_shots(track, joints, cuts, joint_map=joint_map, fps=fps)
    eye = np.asarray(track.pose.eye, np.float64)[:n]
    x = np.asarray(track.pose.x_axis, np.float64)[:n]
    z = np.asarray(track.pose.z_axis, np.float64)[:n]
    fov = np.asarray(track.samples.fov, np.float64)[:n]
    xz = body.core_xz()[:n]
    centre = np.column_stack([xz[:, 0], 0.5 * (body.level("feet") + body.level("head_top"))[:n], xz[:, 1]])
    starts = np.array([s.start_frame for s in shots], np.int64)
    ends = np.array([s.end_frame for s in shots], np.int64)
    lengths = (ends - starts) / fps
    moves = [_shot_move(eye, z, fov, centre, body.height, int(a), int(b), fps) for a, b in zip(starts, ends,
                                                                                             strict=True)]
    zooms = sum(float(fov[a:b].max() - fov[a:b].min()) >= _ZOOM_DEGREES for a, b in zip(starts, ends, strict=True))
    pitch = np.degrees(np.arcsin(np.clip(z[:, 1], -1.0, 1.0)))
    vertical = np.where(pitch > 8.0, 0, np.where(pitch < -15.0, 2, 1))
    roll = np.abs(np.degrees(np.arcsin(np.clip(x[:, 1], -1.0, 1.0))))
    heading = line_of_action(body, fps=fps)[:n]
    az, _ = camera_sides(eye, body, np.arange(n), heading, neutral_degrees=15.0)
    facing = np.where(np.abs(az) <= 60.0, 0, np.where(np.abs(az) >= 120.0, 2, 1))
    sizes = frame_sizes(track, body, n)
    vis = np.asarray(joint_visibility(np.asarray(joints, np.float64)[:n], _pose_slice(track.pose, n), fov))
    head = body.index["頭"]
    hands = [body.index.get(k) for k in ("左手首", "右手首")]
    hands = [h for h in hands if h is not None] or [body.index["左腕"], body.index["右腕"]]
    counts = {
        "shot_seconds": _bin(lengths, SHOT_SECONDS_BINS, HISTOGRAMS["shot_seconds"]),
        "size": _labels(sizes, SHOT_SIZES),
        "vertical": _labels(vertical, HISTOGRAMS["vertical"]),
        "roll": _bin(roll, (3.0, 10.0, 25.0), HISTOGRAMS["roll"]),
        "fov": _bin(fov, FOV_BINS, HISTOGRAMS["fov"]),
        "move": {m: float(moves.count(m)) for m in MOVES},
        "facing": _labels(facing, HISTOGRAMS["facing"]),
    }
    cut_frames = starts[1:]
    if beats is not None:
        counts["cut_on"] = _cut_timing(cut_frames, beats, phrase_frames)
    sums = {"zooms": float(zooms), "dancer_missing": float((~vis.any(axis=1)).sum()),
            "head_on_screen": float(vis[:, head].sum()), "hands_on_screen": float(vis[:, hands].any(axis=1).sum())}
    listed = [{"start_s": round(int(a) / fps, 4), "end_s": round(int(b) / fps, 4), "size": s.size, "move": m}
              for a, b, s, m in zip(starts, ends, shots, moves, strict=True)]
    return CameraProfile(seconds=n / fps, n_shots=len(shots), n_cuts=int(cut_frames.size), frames=n, counts=counts,
                         sums=sums, sources=[source], shots=listed)


def _cut_timing(cuts: np.ndarray, beats: Any, phrase_frames: Sequence[int] | None) -> dict[str, float]:
    b = np.asarray(beats.beat_frames, np.float64)
    d = np.asarray(beats.downbeat_frames, np.float64)
    p = np.asarray(phrase_frames if phrase_frames is not None else [], np.float64)
    p = p[p > 0]
    half = 0.5 * (b[1:] + b[:-1]) if b.size > 1 else np.zeros(0)

    def near(grid: np.ndarray) -> np.ndarray:
        if grid.size == 0 or cuts.size == 0:
            return np.zeros(cuts.size, bool)
        return np.abs(cuts[:, None] - grid[None, :]).min(axis=1) <= CUT_TOLERANCE

    kind = np.select([near(p), near(d), near(b), near(half)], [0, 1, 2, 3], default=4)
    return _labels(kind, HISTOGRAMS["cut_on"])


def pool_profiles(profiles: Sequence[CameraProfile]) -> CameraProfile:
    """One profile from several (a style): counts and sums added; ``cut_on`` from those that have it.

    Raises:
        ConfigError: no profile.
    """
    if not profiles:
        raise ConfigError("pooling needs at least one camera profile")
    counts: dict[str, dict[str, float]] = {}
    for k, labels in HISTOGRAMS.items():
        have = [p.counts[k] for p in profiles if p.counts.get(k)]
        if have:
            counts[k] = {lab: float(sum(c.get(lab, 0.0) for c in have)) for lab in labels}
    sums = {k: float(sum(p.sums[k] for p in profiles)) for k in profiles[0].sums}
    return CameraProfile(seconds=float(sum(p.seconds for p in profiles)), n_shots=sum(p.n_shots for p in profiles),
                         n_cuts=sum(p.n_cuts for p in profiles), frames=sum(p.frames for p in profiles),
                         counts=counts, sums=sums, sources=[s for p in profiles for s in p.sources])


def profile_distance(a: CameraProfile, b: CameraProfile) -> dict[str, float]:
    """Per-statistic distances in [0, 1] and their mean under ``"total"`` (module docstring)."""
    out: dict[str, float] = {}
    for k in HISTOGRAMS:
        p, q = a.distribution(k), b.distribution(k)
        if p is None or q is None:
            continue
        out[k] = 0.5 * sum(abs(p[lab] - q[lab]) for lab in HISTOGRAMS[k])
    for k, scale in SCALAR_SCALES.items():
        out[k] = min(1.0, abs(a.scalar(k) - b.scalar(k)) / scale)
    out["total"] = float(np.mean(list(out.values())))
    return out


def profile_table(profile: CameraProfile) -> str:
    """A readable Markdown summary of a profile."""
    lines = [f"{' + '.join(profile.sources)}: {profile.seconds:.1f} s, {profile.n_shots} shots "
             f"({profile.shots_per_minute:.1f} per minute), {profile.scalar('zooms_per_minute'):.1f} zooms per "
             f"minute; dancer missing {100 * profile.scalar('dancer_missing'):.1f} %, head on screen "
             f"{100 * profile.scalar('head_on_screen'):.0f} %, hands {100 * profile.scalar('hands_on_screen'):.0f} %",
             "", "| statistic | distribution |", "|---|---|"]
    for k in HISTOGRAMS:
        dist = profile.distribution(k)
        if dist is None:
            continue
        lines.append(f"| {k} | " + ", ".join(f"{lab} {100 * v:.0f} %" for lab, v in dist.items()) + " |")
    return "\n".join(lines)


_CLASSIC_FOV = 30.0  # about the classical director's median view angle (degrees)


def _median_of_bins(dist: dict[str, float] | None, edges: Sequence[float]) -> float | None:
    """The median of a histogram over the bins ``<e0, <e1, …, >=e_last`` (linear inside a bin; the open ends are
    taken as wide as their neighbours)."""
    if not dist:
        return None
    lo = [2 * edges[0] - edges[1], *edges]
    hi = [*edges, 2 * edges[-1] - edges[-2]]
    acc = 0.0
    for share, a, b in zip(dist.values(), lo, hi, strict=True):
        if acc + share >= 0.5 and share > 0:
            return float(a + (b - a) * (0.5 - acc) / share)
        acc += share
    return float(hi[-1])


def style_config(profile: CameraProfile, *, seed: int = 0, base: Any = None) -> Any:
    """The director's knobs (a :class:`~choreocam.director.config.DirectorConfig`) that film in a profile's style.

    The mapping: mean shot length = 60 / shots per minute (1–12 s); the size mix = the profile's size fractions
    (+0.02 each); Dutch probability = the fraction of frames rolled 10° or more, its range (8, 22)° or (10, 30)° when
    strong rolls dominate; low / high angle probabilities = the vertical fractions; zoom probability = zoomed shots
    per shot, dolly-zoom probability = the dolly-zoom share of the moves; whip probability = the whip share;
    orbit-with-crane probability = 0.3 × the orbit share (at most 4 × the crane share); push-in probability =
    0.3 × the dolly share (the profile sees a push-in as a dolly); motion intensity = 1 − the static share;
    view-angle scale = the profile's median view angle / 30° (0.6–1.8); shortest shot 0.5 s when more than a
    tenth of the profile's shots are under a second.
    Everything else is ``base``'s (default: the classical director's).
    """
    import dataclasses

    from choreocam.director.config import DirectorConfig

    cfg = base if base is not None else DirectorConfig(seed=seed)
    mean = float(np.clip(60.0 / profile.shots_per_minute if profile.shots_per_minute > 0 else 4.0, 1.0, 12.0))
    size = profile.distribution("size") or {k: 1.0 for k in SHOT_SIZES}
    roll = profile.distribution("roll") or {"level": 1.0, "slight": 0.0, "dutch": 0.0, "strong": 0.0}
    vert = profile.distribution("vertical") or {"low": 0.0, "eye": 1.0, "high": 0.0}
    moves = profile.distribution("move") or {"static": 1.0}
    zoom = float(np.clip(profile.sums.get("zooms", 0.0) / max(profile.n_shots, 1), 0.0, 0.9))
    dolly_zoom = float(min(moves.get("dolly_zoom", 0.0), 0.9 - zoom))
    dutch = float(np.clip(roll["dutch"] + roll["strong"], 0.0, 1.0))
    left = max(0.0, 0.95 - zoom - max(dolly_zoom, 0.0))
    fov_median = _median_of_bins(profile.distribution("fov"), FOV_BINS)
    fov_scale = 1.0 if fov_median is None else float(np.clip(fov_median / _CLASSIC_FOV, 0.6, 1.8))
    lengths = profile.distribution("shot_seconds") or {}
    min_shot = 0.5 if lengths.get("<1", 0.0) > 0.1 else cfg.min_shot_seconds
    whip = float(min(moves.get("whip", 0.0), left))
    orbit_crane = float(min(0.3 * min(moves.get("orbit", 0.0), 4.0 * moves.get("crane", 0.0)), left - whip))
    push_in = float(min(0.3 * moves.get("dolly", 0.0), left - whip - orbit_crane))
    return dataclasses.replace(
        cfg, seed=int(seed), mean_shot_seconds=mean, min_shot_seconds=min(min_shot, 0.5 * mean), fov_scale=fov_scale,
        max_shot_seconds=max(cfg.max_shot_seconds, 2.0 * mean),
        size_mix=tuple(float(size[k]) + 0.02 for k in SHOT_SIZES), dutch_probability=dutch,
        dutch_degrees=(10.0, 30.0) if roll["strong"] > roll["dutch"] else (8.0, 22.0),
        low_angle_probability=float(vert["low"]), high_angle_probability=float(min(vert["high"], 1.0 - vert["low"])),
        zoom_probability=zoom, dolly_zoom_probability=max(dolly_zoom, 0.0), whip_probability=whip,
        orbit_crane_probability=max(orbit_crane, 0.0), push_in_probability=max(push_in, 0.0),
        motion_intensity=float(np.clip(1.0 - moves.get("static", 0.0), 0.1, 1.0)))


#: Styles by name: ``classic`` (the classical director's own knobs) and ``animator`` (shipped, pooled profile).
STYLES = ("classic", "animator")


def bundled_style_path(name: str = "animator") -> Any:
    """The shipped style profile ``name`` (``styles/<name>.json`` in this package)."""
    from importlib import resources
    from pathlib import Path

    return Path(str(resources.files("choreocam.director") / "styles" / f"{name}.json"))


def load_style(style: Any) -> CameraProfile | None:
    """``--style``: ``"classic"`` → None (the classical director), ``"animator"`` → the shipped animator profile,
    else the path of a profile JSON (``camera profile -o`` / ``camera pool -o``).

    Raises:
        UsageError: a path that is not a file. ConfigError: not a camera profile of this version, not JSON.
    """
    from pathlib import Path

    from choreocam.core.paths import require_file

    if style == "classic":
        return None
    path = bundled_style_path(style) if style in STYLES else require_file(Path(style), what="style profile")
    try:
        doc = json.loads(Path(path).read_text(encoding="utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ConfigError(f"{path}: not a JSON camera profile ({exc})") from None
    return profile_from_json(doc, source=str(path))
