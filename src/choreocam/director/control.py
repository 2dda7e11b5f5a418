"""Camera control: a shot list the user edits, and spans of an existing camera the director keeps.

**Shot list** (``shots.json``, :func:`shots_to_json` / :func:`shots_from_json`). ``film`` and ``camera generate``
write every shot's resolved choices; ``--shots`` directs from such a file. Each shot is one JSON object::

    {"start": 12.4, "end": 15.6, "size": "medium", "angle": 4.5, "roll": 0.0, "move": "orbit",
     "orbit_degrees": -28.0, "fov": 27, "azimuth": 38.0, "target": "auto"}

``start``/``end`` are seconds on the motion timeline (frame = round(seconds × 30); end exclusive). The other
fields are optional; a field left out (or ``null``) is chosen by the style, as the director would:

- ``size``: long, full, medium, closeup or face; ``fov``: integer vertical view angle (degrees);
- ``angle``: camera elevation in degrees (positive looks down), or ``"low"``, ``"eye"``, ``"high"`` (drawn in
  that range); ``roll``, ``roll_end``: Dutch angle in degrees at the start and the end (default: held);
- ``move``: one of :data:`~choreocam.director.shots.MOVES`, with its parameter: ``orbit_degrees`` (orbit),
  ``crane_to`` (crane: the end elevation), ``dolly_ratio`` (dolly_in / dolly_out: start / end distance
  ratio), ``fov_end`` (zoom_in, zoom_out, dolly_zoom); ``whip`` (whip: degrees the camera pans in the shot's
  last beat) and ``push_in`` (a push-in on the shot's beats: the distance shrinks by this fraction per beat);
- ``azimuth``: degrees around the dancer from the line of action at the shot start (0 frontal, positive on the
  dancer's left); ``target``: ``"auto"`` (the size's own framing) or the joint the camera aims at, a DCM name
  or one of :data:`TARGET_ALIASES`.

A shot whose every field is given is solved from those values alone, so a changed line changes only that shot
(the 180-degree rule is then the user's call). Frames no shot covers are planned and filmed by the style.
Entries written with ``"kept": true`` describe a kept span (below); they are skipped when read.

**Kept spans** (:class:`KeptCamera`): frames ``[a, b]`` (inclusive) whose camera is an existing camera's. Its keys
inside the span are copied record for record (bytes equal); where a span edge falls between two of its keys, a
key is added on the edge with the camera's value there, and the key segment the edge cuts is re-eased with the
piece of its curve that remains (:func:`~choreocam.geometry.interpolation.split_curves`), so the kept frames
replay as before (within MMD's curve grid and its whole-degree view angle). The director cuts at the seams.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from choreocam.core.errors import ConfigError
from choreocam.director.shots import MOVES, SHOT_SIZES
from choreocam.formats.vmd import VmdMotion, camera_curves
from choreocam.geometry.interpolation import MMD_FPS, split_curves

__all__ = [
    "SHOTS_FORMAT",
    "SHOTS_VERSION",
    "TARGET_ALIASES",
    "KeptCamera",
    "ShotSpec",
    "keep_camera",
    "parse_span",
    "shots_from_json",
    "shots_to_json",
]

SHOTS_FORMAT = "choreocam-shots"
SHOTS_VERSION = 1
ANGLES = ("low", "eye", "high")
#: English names accepted for ``target``.
TARGET_ALIASES: dict[str, str] = {
    "head": "頭", "neck": "首", "chest": "上半身2", "hips": "下半身", "left_hand": "左手首", "right_hand": "右手首",
    "left_elbow": "左ひじ", "right_elbow": "右ひじ", "left_foot": "左足首", "right_foot": "右足首",
    "left_knee": "左ひざ", "right_knee": "右ひざ",
}
_MOVE_PARAMETER = {"orbit": "orbit_degrees", "crane": "crane_to", "dolly_in": "dolly_ratio",
                   "dolly_out": "dolly_ratio", "zoom_in": "fov_end", "zoom_out": "fov_end", "dolly_zoom": "fov_end",
                   "whip": "whip_degrees", "push_in": "push_in"}
_FIELDS = ("start", "end", "size", "angle", "roll", "roll_end", "move", "orbit_degrees", "crane_to", "dolly_ratio",
           "fov", "fov_end", "whip_degrees", "push_in", "azimuth", "target", "kept")


@dataclass(frozen=True)
class ShotSpec:
    """One shot's choices; None = left to the style. Frames are on the motion timeline (end exclusive).

    ``angle`` is an elevation in degrees or one of ``low``/``eye``/``high``; the move parameters are those of
    :class:`~choreocam.director.plan.MovePlan` (``orbit_degrees`` = yaw_delta, ``crane_to`` = elevation_end).
    """

    start: int
    end: int
    size: str | None = None
    angle: float | str | None = None
    roll: float | None = None
    roll_end: float | None = None
    move: str | None = None
    orbit_degrees: float | None = None
    crane_to: float | None = None
    dolly_ratio: float | None = None
    fov: int | None = None
    fov_end: float | None = None
    whip_degrees: float | None = None
    push_in: float | None = None
    azimuth: float | None = None
    target: str | None = None

    @property
    def complete(self) -> bool:
        """Every choice is given (the shot is solved from these values alone)."""
        need = [self.size, self.angle, self.roll, self.move, self.fov, self.azimuth]
        if self.move in _MOVE_PARAMETER:
            need.append(getattr(self, _MOVE_PARAMETER[self.move]))
        return all(v is not None for v in need) and not isinstance(self.angle, str)


def _seconds(frame: int, fps: float) -> float:
    return round(frame / fps, 4)


def shots_to_json(specs: Sequence[ShotSpec], *, fps: float = MMD_FPS, kept: Sequence[tuple[int, int]] = (),
                  meta: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """The shots file's content: ``specs`` (in order) and the kept spans ``(a, b)`` inclusive, sorted by start."""
    rows: list[tuple[int, dict[str, Any]]] = []
    for s in specs:
        row: dict[str, Any] = {"start": _seconds(s.start, fps), "end": _seconds(s.end, fps)}
        for name in ("size", "angle", "roll", "roll_end", "move"):
            v = getattr(s, name)
            if v is not None and not (name == "roll_end" and v == s.roll):
                row[name] = v
        if s.move in _MOVE_PARAMETER and getattr(s, _MOVE_PARAMETER[s.move]) is not None:
            row[_MOVE_PARAMETER[s.move]] = getattr(s, _MOVE_PARAMETER[s.move])
        for name in ("fov", "azimuth", "target"):
            if getattr(s, name) is not None:
                row[name] = getattr(s, name)
        rows.append((s.start, row))
    for a, b in kept:
        rows.append((a, {"start": _seconds(a, fps), "end": _seconds(b + 1, fps), "kept": True}))
    rows.sort(key=lambda r: r[0])
    return {"format": SHOTS_FORMAT, "version": SHOTS_VERSION, "fps": fps, **(meta or {}),
            "shots": [r for _, r in rows]}


def _number(v: Any, where: str, name: str, lo: float, hi: float) -> float:
    if isinstance(v, bool) or not isinstance(v, numbers.Real) or not math.isfinite(v) or not lo <= v <= hi:
        raise ConfigError(f"{where}: {name!r} must be a number in {lo:g}..{hi:g}, got {v!r}")
    return float(v)


def shots_from_json(doc: Any, *, n_frames: int, source: str = "shots file") -> tuple[ShotSpec, ...]:
    """Read and check a shots file's content (module docstring) against a timeline of ``n_frames`` frames.

    Returns:
        The listed shots in time order (kept-span entries left out).

    Raises:
        ConfigError: not a shots file, another version, an unknown field or value, a shot outside the timeline,
            empty or reversed, or shots that overlap — naming the file, the shot and the field.
    """
    if not isinstance(doc, dict) or doc.get("format") != SHOTS_FORMAT:
        raise ConfigError(f"{source}: not a choreocam shots file (expected \"format\": \"{SHOTS_FORMAT}\")")
    if doc.get("version") != SHOTS_VERSION:
        raise ConfigError(f"{source}: shots file version {doc.get('version')!r} is not supported (this choreocam "
                          f"reads version {SHOTS_VERSION})")
    fps = doc.get("fps", MMD_FPS)
    if fps != MMD_FPS:
        raise ConfigError(f"{source}: 'fps' must be {MMD_FPS:g} (VMD frames), got {fps!r}")
    rows = doc.get("shots")
    if not isinstance(rows, list):
        raise ConfigError(f"{source}: 'shots' must be a list of shots")
    out: list[ShotSpec] = []
    end_s = n_frames / fps
    for i, row in enumerate(rows):
        where = f"{source}: shot {i + 1}"
        if not isinstance(row, dict):
            raise ConfigError(f"{where}: must be an object with 'start' and 'end', got {type(row).__name__}")
        unknown = sorted(set(row) - set(_FIELDS))
        if unknown:
            raise ConfigError(f"{where}: unknown field {unknown[0]!r} (fields: {', '.join(_FIELDS)})")
        if row.get("kept"):
            continue
        for name in ("start", "end"):
            if name not in row:
                raise ConfigError(f"{where}: {name!r} (seconds) is missing")
        start = _number(row["start"], where, "start", 0.0, math.inf)
        end = _number(row["end"], where, "end", 0.0, math.inf)
        a, b = int(round(start * fps)), int(round(end * fps))
        if b <= a:
            raise ConfigError(f"{where}: 'end' ({end:g} s) must come after 'start' ({start:g} s)")
        if b > n_frames:
            raise ConfigError(f"{where}: ends at {end:g} s, after the dance's end ({end_s:.3f} s)")
        kw: dict[str, Any] = {}
        v = row.get("size")
        if v is not None:
            if v not in SHOT_SIZES:
                raise ConfigError(f"{where}: 'size' must be one of {', '.join(SHOT_SIZES)}, got {v!r}")
            kw["size"] = v
        v = row.get("angle")
        if v is not None:
            kw["angle"] = v if isinstance(v, str) and v in ANGLES else _number(v, where, "angle (or low/eye/high)",
                                                                               -80.0, 80.0)
        v = row.get("move")
        if v is not None:
            if v not in MOVES:
                raise ConfigError(f"{where}: 'move' must be one of {', '.join(MOVES)}, got {v!r}")
            kw["move"] = v
        limits = {"roll": (-60.0, 60.0), "roll_end": (-60.0, 60.0), "orbit_degrees": (-180.0, 180.0),
                  "crane_to": (-80.0, 80.0), "dolly_ratio": (0.2, 5.0), "fov": (1, 120), "fov_end": (1.0, 120.0),
                  "whip_degrees": (-180.0, 180.0), "push_in": (0.0, 0.3), "azimuth": (-180.0, 180.0)}
        for name, (lo, hi) in limits.items():
            if row.get(name) is not None:
                kw[name] = _number(row[name], where, name, lo, hi)
        if "fov" in kw:
            if kw["fov"] != int(kw["fov"]):
                raise ConfigError(f"{where}: 'fov' must be a whole number of degrees, got {row['fov']!r}")
            kw["fov"] = int(kw["fov"])
        v = row.get("target")
        if v is not None:
            if not isinstance(v, str) or not v:
                raise ConfigError(f"{where}: 'target' must be 'auto' or a joint name, got {v!r}")
            kw["target"] = v
        out.append(ShotSpec(start=a, end=b, **kw))
    out.sort(key=lambda s: s.start)
    for prev, cur in zip(out, out[1:], strict=False):
        if cur.start < prev.end:
            raise ConfigError(f"{source}: the shot at {cur.start / fps:g}–{cur.end / fps:g} s overlaps the shot at "
                              f"{prev.start / fps:g}–{prev.end / fps:g} s")
    return tuple(out)


def parse_span(text: str, *, n_frames: int, fps: float = MMD_FPS, what: str = "--keep-range") -> tuple[int, int]:
    """``"30-45s"`` / ``"30-45"`` (seconds) or ``"900-1350f"`` (frames) → frames ``(a, b)`` inclusive, ``b`` the
    last frame before the span's end (``45 s`` → frame 1349).

    Raises:
        ConfigError: not ``A-B``, ``B <= A``, or a span outside the timeline of ``n_frames`` frames.
    """
    t = str(text).strip().lower().replace("–", "-")
    unit = "s"
    if t.endswith(("s", "f")):
        unit, t = t[-1], t[:-1]
    lo, sep, hi = t.partition("-")
    try:
        x, y = float(lo), float(hi)
    except ValueError:
        x = y = math.nan
    if not sep or not (math.isfinite(x) and math.isfinite(y)):
        raise ConfigError(f"{what}: {text!r} must be START-END in seconds (30-45s) or frames (900-1350f)")
    a, b = (int(round(x * fps)), int(round(y * fps))) if unit == "s" else (int(round(x)), int(round(y)))
    if b <= a or a < 0:
        raise ConfigError(f"{what}: {text!r} must start at 0 or later and end after it starts")
    if a >= n_frames:
        raise ConfigError(f"{what}: {text!r} starts after the dance's end ({n_frames / fps:.3f} s, "
                          f"{n_frames} frames)")
    if b > n_frames:
        raise ConfigError(f"{what}: {text!r} ends after the dance's end ({n_frames / fps:.3f} s, {n_frames} frames)")
    return a, b - 1


@dataclass(frozen=True, eq=False)
class KeptCamera:
    """Spans of an existing camera that a directed camera keeps (module docstring).

    Attributes:
        spans: ((a, b), …) inclusive frame spans, sorted, disjoint and not touching.
        keys: the camera key records to write (``formats.vmd.CAMERA_KEY_DTYPE``), frames inside the spans: the
            source's records as they are, plus a key on each span edge that is not a key of the source.
        copied: how many of ``keys`` are the source's own records (bytes equal).
        source: the camera's name (its file).
    """

    spans: tuple[tuple[int, int], ...]
    keys: np.ndarray
    copied: int
    source: str

    def covers(self, frame: int) -> bool:
        return any(a <= frame <= b for a, b in self.spans)


def _merge(spans: Sequence[tuple[int, int]]) -> list[tuple[int, int]]:
    out: list[tuple[int, int]] = []
    for a, b in sorted(spans):
        if out and a <= out[-1][1] + 1:
            out[-1] = (out[-1][0], max(out[-1][1], b))
        else:
            out.append((a, b))
    return out


def _key_at(keys: np.ndarray, frame: int, curves_split: np.ndarray | None, sample: Any) -> np.ndarray:
    """A key record at ``frame`` with the camera's sampled value there."""
    from choreocam.formats.vmd import CAMERA_KEY_DTYPE, LINEAR_CURVE, encode_camera_curves

    k = np.zeros(1, CAMERA_KEY_DTYPE)
    k["frame"] = frame
    k["distance"] = sample.distance[frame]
    k["target"] = sample.target[frame]
    k["rotation"] = sample.rotation[frame]
    k["fov"] = int(round(float(sample.fov[frame])))
    k["perspective"] = sample.perspective[frame]
    curves = np.tile(np.array(LINEAR_CURVE, np.uint8), (1, 6, 1)) if curves_split is None else curves_split[None]
    k["interpolation"] = encode_camera_curves(curves)
    return k


def keep_camera(motion: VmdMotion, spans: Sequence[tuple[int, int]] | None = None, *, n_frames: int) -> KeptCamera:
    """The kept spans of ``motion``'s camera (module docstring).

    Args:
        motion: a camera VMD.
        spans: inclusive frame spans to keep; default: from its first key to its last (all its keys), cut at the
            timeline's end.
        n_frames: the timeline's length (the dance's frames).

    Raises:
        ConfigError: no camera keys, a span outside the timeline.
    """
    from choreocam.convert.mmd_playback import camera_keys
    from choreocam.geometry.interpolation import sample_camera

    source = motion.source or "the kept camera"
    cams = motion.cameras
    if len(cams) == 0:
        raise ConfigError(f"{source}: has no camera keys to keep (is it a camera VMD?)")
    order = np.argsort(cams["frame"], kind="stable")
    cams = cams[order]
    frames = cams["frame"].astype(np.int64)
    if spans is None:
        if int(frames[0]) >= n_frames:
            raise ConfigError(f"{source}: its first key (frame {int(frames[0])}) is after the dance's end "
                              f"({n_frames} frames)")
        spans = [(int(frames[0]), min(int(frames[-1]), n_frames - 1))]
    for a, b in spans:
        if not 0 <= a <= b < n_frames:
            raise ConfigError(f"{source}: kept span {a}..{b} must lie inside the dance's frames 0..{n_frames - 1}")
    merged = _merge(spans)
    last = max(int(frames[-1]), max(b for _, b in merged))
    sample = sample_camera(camera_keys(motion), fps=MMD_FPS, mode="mmd")
    if len(sample.distance) <= last:  # the camera holds its last key after it
        pad = last + 1 - len(sample.distance)

        def held(v: np.ndarray) -> np.ndarray:
            return np.concatenate([v, np.repeat(v[-1:], pad, axis=0)])

        sample = type(sample)(fps=sample.fps, times=np.arange(last + 1, dtype=np.float64),
                              distance=held(sample.distance), target=held(sample.target),
                              rotation=held(sample.rotation), fov=held(sample.fov),
                              perspective=held(sample.perspective))
    curves = camera_curves(cams)
    parts: list[np.ndarray] = []
    copied = 0
    for a, b in merged:
        inside = np.flatnonzero((frames >= a) & (frames <= b))
        body = cams[inside].copy()
        copied += len(body)
        before = np.flatnonzero(frames < a)
        after = np.flatnonzero(frames > b)
        head = tail = None
        if not np.isin(a, frames):
            head = _key_at(cams, a, None, sample)
            if before.size and inside.size:  # the first kept key's segment starts at a now
                k0, k1 = int(frames[before[-1]]), int(frames[inside[0]])
                body["interpolation"][0] = split_curves(curves[inside[0]], (a - k0) / (k1 - k0), 1.0).reshape(24)
        if not np.isin(b, frames) and b != a:
            split = None
            k_prev = int(frames[before[-1]]) if before.size else None
            base = int(frames[inside[-1]]) if inside.size else k_prev
            if after.size and base is not None:  # b falls inside the segment base → k_next
                k_next = int(frames[after[0]])
                lo = 0.0 if inside.size else (a - base) / (k_next - base)
                split = split_curves(curves[after[0]], lo, (b - base) / (k_next - base))
            tail = _key_at(cams, b, split, sample)
        parts += [p for p in (head, body, tail) if p is not None and len(p)]
    keys = np.concatenate(parts) if parts else cams[:0]
    keys = keys[np.argsort(keys["frame"], kind="stable")]
    return KeptCamera(spans=tuple(merged), keys=keys, copied=copied, source=source)
