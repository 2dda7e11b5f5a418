"""Measuring a camera against a dance: dancer-missing rate, shot sizes of any camera, the 180-degree rule, statistics.

Works on any camera track — the director's or an animator's camera VMD — so that both can be
compared with the same ruler. Visibility is DanceCamera3D's (spec dancecamera3d.md §6.2, the square
pyramid of the vertical view angle, no near plane) and a frame counts as *dancer missing* when none
of the dancer's joints is visible (§8.4, DMR).

Shot sizes of a camera (:func:`classify_shots`): in each frame, where the bottom edge of the
(square) frame crosses the vertical line through the dancer is compared with where the director's
framing targets (:data:`~choreocam.director.shots.FRAMING`) put the bottom edge for this dancer in
this frame: the target of a size frames its part (body level .. head top) at ``fill`` with
``headroom``, so its bottom edge lies ``(1 − fill − headroom) / fill`` part-heights below the
part's bottom level. The frame takes the size whose target bottom edge is nearest (boundaries half-way
between neighbours); a ``full`` frame whose body fills less than 60 % of the frame height (half-way
between the long and full targets, which both show the feet) is ``long``. A shot takes its most
frequent frame size. The move is estimated from how the camera's azimuth, elevation,
distance and position relative to the dancer change between the shot's first and last frame.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from choreocam.convert.mmd_playback import CameraTrack, sample_camera_track
from choreocam.core.errors import ConfigError
from choreocam.director.framing import camera_sides, line_of_action
from choreocam.director.shots import FRAMING, MOVES, SHOT_SIZES, Body, Shot, resolve_body, tan_half
from choreocam.formats.vmd import VmdMotion, camera_cuts
from choreocam.geometry.camera import CameraPose, joint_visibility

__all__ = [
    "classify_shots",
    "cut_starts",
    "dancer_missing_rate",
    "rule_of_180_violations",
    "shot_statistics",
    "visibility",
]

_LONG_FILL = 0.6


def _pose_slice(pose: CameraPose, n: int) -> CameraPose:
    return CameraPose(eye=np.asarray(pose.eye)[:n], x_axis=np.asarray(pose.x_axis)[:n],
                      y_axis=np.asarray(pose.y_axis)[:n], z_axis=np.asarray(pose.z_axis)[:n])


def visibility(track: CameraTrack, joints: np.ndarray) -> np.ndarray:
    """(n, J) DCM visibility of every joint, n = the shorter of the track and the joints."""
    j = np.asarray(joints, dtype=np.float64)
    n = min(len(track.samples.fov), j.shape[0])
    return np.asarray(joint_visibility(j[:n], _pose_slice(track.pose, n), np.asarray(track.samples.fov)[:n],
                                       rule="dcm"))


def dancer_missing_rate(track: CameraTrack, joints: np.ndarray, *, min_visible: float = 0.0) -> float:
    """Fraction of frames in which the dancer is missing (DCM DMR: no joint visible).

    Args:
        track: the camera.
        joints: (F, J, 3) the dancer.
        min_visible: with 0 (default) a frame is missing when no joint is visible (DCM); with a
            fraction in (0, 1] when fewer than that fraction of the joints are visible.
    """
    vis = visibility(track, joints)
    if vis.shape[0] == 0:
        return 0.0
    counts = vis.sum(axis=1)
    missing = counts == 0 if min_visible <= 0 else counts < min_visible * vis.shape[1]
    return float(missing.mean())


def cut_starts(motion: VmdMotion) -> np.ndarray:
    """Frames at which a new shot starts: ``f + 1`` for every cut key pair (f, f + 1) of a camera VMD."""
    return camera_cuts(motion.cameras) + 1


def frame_sizes(track: CameraTrack, body: Body, n: int) -> np.ndarray:
    """(n,) int64 index into SHOT_SIZES of each frame's shot size, from the dancer's projected height (module
    docstring)."""
    eye = np.asarray(track.pose.eye, dtype=np.float64)[:n]
    y = np.asarray(track.pose.y_axis, dtype=np.float64)[:n]
    z = np.asarray(track.pose.z_axis, dtype=np.float64)[:n]
    t = tan_half(np.asarray(track.samples.fov)[:n])
    xz = body.core_xz()[:n]
    p0 = np.column_stack([xz[:, 0], np.zeros(n), xz[:, 1]]) - eye
    py, pz = (p0 * y).sum(axis=1), (p0 * z).sum(axis=1)

    def height_at(v: float) -> np.ndarray:
        den = y[:, 1] - v * t * z[:, 1]
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.where(np.abs(den) > 1e-9, (v * t * pz - py) / den, np.nan)

    bottom, top = height_at(-1.0), height_at(1.0)
    feet, head = body.level("feet")[:n], body.level("head_top")[:n]
    with np.errstate(invalid="ignore", divide="ignore"):
        fill = (head - feet) / (top - bottom)
    # the bottom edge each size's target would give this dancer in this frame (module docstring)
    edges = []
    for size in SHOT_SIZES[1:]:
        fr = FRAMING[size]
        level = body.level(fr.bottom)[:n]
        edges.append(level - (1.0 - fr.fill - fr.headroom) / fr.fill * (head - level))
    edges_a = np.stack(edges)  # (4, n): full, medium, closeup, face — rising
    size = np.ones(n, np.int64)  # full
    for k in range(1, edges_a.shape[0]):
        size[bottom >= 0.5 * (edges_a[k - 1] + edges_a[k])] = k + 1
    size[(size == 1) & (fill < _LONG_FILL)] = 0
    size[~np.isfinite(bottom) | ~np.isfinite(fill)] = 0  # looking straight down or up: treat as wide
    return size


def _move_of(eye: np.ndarray, body: Body, a: int, b: int, heading: np.ndarray) -> str:
    if b - a < 2:
        return "static"
    ends = np.array([a, b - 1])
    centre = np.column_stack([body.core_xz()[ends][:, 0], 0.5 * (body.level("feet") + body.level("head_top"))[ends],
                              body.core_xz()[ends][:, 1]])
    rel = eye[ends] - centre
    dist = np.linalg.norm(rel, axis=1)
    yaw = np.degrees(np.arctan2(rel[:, 0], rel[:, 2]))
    elev = np.degrees(np.arcsin(np.clip(rel[:, 1] / np.maximum(dist, 1e-9), -1, 1)))
    travel = np.linalg.norm(eye[a:b] - eye[a], axis=1).max()
    d_yaw = abs(((yaw[1] - yaw[0]) + 180.0) % 360.0 - 180.0)
    if d_yaw > 15.0:
        return "orbit"
    if abs(elev[1] - elev[0]) > 8.0:
        return "crane"
    ratio = dist[1] / max(dist[0], 1e-9)
    if ratio < 1 / 1.12:
        return "dolly_in"
    if ratio > 1.12:
        return "dolly_out"
    if travel > 0.1 * body.height:
        return "follow"
    return "static"


def classify_shots(
    track: CameraTrack, joints: np.ndarray, cuts: Sequence[int] | np.ndarray, *,
    joint_map: Mapping[str, int] | None = None, fps: float = 30.0, neutral_degrees: float = 15.0,
) -> tuple[Shot, ...]:
    """Estimate the shots of any camera (module docstring).

    Args:
        track: the camera (e.g. ``sample_camera_track`` of an animator's camera VMD).
        joints: (F, J, 3) the dancer it films (DCM order, or any skeleton with ``joint_map``).
        cuts: frames at which a new shot starts (:func:`cut_starts`); frames beyond the shorter of
            the track and the joints are ignored.
        joint_map: DCM joint name → index for other skeletons.
        fps: frame rate of the track and the joints.
        neutral_degrees: the neutral zone of the 180-degree rule for the reported sides.

    Returns:
        One :class:`Shot` per segment between cuts, over frames 0 .. n − 1.

    Raises:
        ConfigError: bad joints or joint map.
    """
    body = resolve_body(joints, joint_map)
    n = min(len(track.samples.fov), body.n_frames)
    starts = np.unique(np.concatenate([[0], np.asarray(cuts, dtype=np.int64)]))
    starts = starts[(starts >= 0) & (starts < n)]
    ends = np.concatenate([starts[1:], [n]])
    sizes = frame_sizes(track, body, n)
    eye = np.asarray(track.pose.eye, dtype=np.float64)[:n]
    heading = line_of_action(body, fps=fps)
    az, side = camera_sides(eye[starts], body, starts, heading, neutral_degrees=neutral_degrees)
    out = []
    for k, (a, b) in enumerate(zip(starts.tolist(), ends.tolist(), strict=True)):
        size = SHOT_SIZES[int(np.bincount(sizes[a:b], minlength=len(SHOT_SIZES)).argmax())]
        rel = eye[a] - np.array([body.core_xz()[a][0], body.level("hips")[a], body.core_xz()[a][1]])
        elev = float(np.degrees(np.arcsin(np.clip(rel[1] / max(np.linalg.norm(rel), 1e-9), -1, 1))))
        out.append(Shot(start_frame=a, end_frame=b, size=size, move=_move_of(eye, body, a, b, heading),
                        azimuth=float(az[k]), side=int(side[k]), fov=int(round(float(track.samples.fov[a]))),
                        elevation=elev))
    return tuple(out)


def rule_of_180_violations(
    track: CameraTrack, joints: np.ndarray, cuts: Sequence[int] | np.ndarray, *,
    joint_map: Mapping[str, int] | None = None, fps: float = 30.0, neutral_degrees: float = 15.0,
) -> list[int]:
    """Cuts that jump the line of action: the cameras before and after are on opposite sides.

    At a cut starting frame c, the side of the outgoing camera (frame c − 1) and of the incoming one
    (frame c) are both measured against the dancer's line of action at c (module ``framing``); a
    neutral camera (within ``neutral_degrees`` of the line, front or back) breaks nothing.

    Returns:
        The cut frames c that break the rule (empty when the edit keeps it).
    """
    body = resolve_body(joints, joint_map)
    n = min(len(track.samples.fov), body.n_frames)
    c = np.asarray(cuts, dtype=np.int64)
    c = c[(c >= 1) & (c < n)]
    if c.size == 0:
        return []
    heading = line_of_action(body, fps=fps)
    eye = np.asarray(track.pose.eye, dtype=np.float64)
    _, before = camera_sides(eye[c - 1], body, c, heading, neutral_degrees=neutral_degrees)
    _, after = camera_sides(eye[c], body, c, heading, neutral_degrees=neutral_degrees)
    return c[before * after < 0].tolist()


def shot_statistics(
    camera: Any, *, joints: np.ndarray | None = None, fps: float = 30.0, joint_map: Mapping[str, int] | None = None,
) -> dict[str, Any]:
    """Edit statistics of a camera, for report.json and for comparing cameras.

    Args:
        camera: a :class:`~choreocam.director.direct.DirectedCamera`, a camera :class:`VmdMotion`
            (shots are then classified from the camera and ``joints``) or a sequence of :class:`Shot`.
        joints: (F, J, 3) the dancer; needed for a VMD, and for the dancer-missing rate and the
            classified sizes.
        fps: frame rate.
        joint_map: DCM joint name → index for other skeletons.

    Returns:
        A JSON-ready dict: ``n_shots``, ``duration_seconds``, ``shots_per_minute``, ``mean_shot_seconds``,
        ``median_shot_seconds``, ``min_shot_seconds``, ``max_shot_seconds``, ``shot_size_histogram``,
        ``shot_size_fraction`` (of the frames), ``move_histogram``, ``cut_frames``, ``cut_times``,
        ``mean_fov``; with a track: ``n_keys``, ``keys_per_minute``; with joints and a track:
        ``dancer_missing_rate`` (DCM), ``dancer_half_missing_rate`` (fewer than half the joints),
        ``mean_visible_joint_fraction``, ``classified_size_histogram``, ``rule_of_180_violations``.

    Raises:
        ConfigError: an unsupported ``camera`` or a VMD without ``joints``.
    """
    track: CameraTrack | None = None
    motion: VmdMotion | None = None
    shots: tuple[Shot, ...]
    if isinstance(camera, VmdMotion):
        if joints is None:
            raise ConfigError("shot_statistics of a camera VMD needs the dancer's joints to classify its shots")
        motion = camera
        track = sample_camera_track(camera, fps=fps)
        shots = classify_shots(track, joints, cut_starts(camera), joint_map=joint_map, fps=fps)
    elif hasattr(camera, "shots") and hasattr(camera, "track") and hasattr(camera, "motion"):
        motion, track, shots = camera.motion, camera.track, tuple(camera.shots)
    elif isinstance(camera, Sequence) and all(isinstance(s, Shot) for s in camera):
        shots = tuple(camera)
    else:
        raise ConfigError(f"camera must be a DirectedCamera, a camera VmdMotion or a sequence of Shot, "
                          f"got {type(camera).__name__}")
    if not shots:
        raise ConfigError("shot_statistics needs at least one shot")
    lengths = np.array([s.n_frames for s in shots], dtype=np.float64) / fps
    n_frames = int(shots[-1].end_frame - shots[0].start_frame)
    duration = n_frames / fps
    cuts = [int(s.start_frame) for s in shots[1:]]
    frames_by_size = {k: 0 for k in SHOT_SIZES}
    for s in shots:
        frames_by_size[s.size] = frames_by_size.get(s.size, 0) + s.n_frames
    stats: dict[str, Any] = {
        "n_shots": len(shots),
        "duration_seconds": duration,
        "shots_per_minute": len(shots) / duration * 60.0 if duration > 0 else 0.0,
        "mean_shot_seconds": float(lengths.mean()),
        "median_shot_seconds": float(np.median(lengths)),
        "min_shot_seconds": float(lengths.min()),
        "max_shot_seconds": float(lengths.max()),
        "shot_size_histogram": {k: sum(s.size == k for s in shots) for k in SHOT_SIZES},
        "shot_size_fraction": {k: frames_by_size[k] / max(n_frames, 1) for k in SHOT_SIZES},
        "move_histogram": {k: sum(s.move == k for s in shots) for k in (*MOVES, "kept", "unknown")
                           if k not in ("kept", "unknown") or any(s.move == k for s in shots)},
        "cut_frames": cuts,
        "cut_times": [c / fps for c in cuts],
        "mean_fov": float(np.mean([s.fov for s in shots])),
    }
    if motion is not None:
        stats["n_keys"] = len(motion.cameras)
        stats["keys_per_minute"] = len(motion.cameras) / duration * 60.0 if duration > 0 else 0.0
    if track is not None and joints is not None:
        body = resolve_body(joints, joint_map)
        vis = visibility(track, body.dancer)
        counts = vis.sum(axis=1)
        stats["dancer_missing_rate"] = float((counts == 0).mean())
        stats["dancer_half_missing_rate"] = float((counts < 0.5 * vis.shape[1]).mean())
        stats["mean_visible_joint_fraction"] = float(vis.mean())
        classified = classify_shots(track, joints, cuts, joint_map=joint_map, fps=fps)
        stats["classified_size_histogram"] = {k: sum(s.size == k for s in classified) for k in SHOT_SIZES}
        stats["rule_of_180_violations"] = len(rule_of_180_violations(track, joints, cuts, joint_map=joint_map,
                                                                     fps=fps))
    return stats
