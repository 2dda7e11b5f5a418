"""The classical director: dancer joints + music beats → an editable MMD camera VMD, its shots and its replay.

Steps (each in its own module): cut planning on beats/downbeats/phrases/energy (:mod:`.plan`); per
shot a size, a move, a side of the line of action and a view angle (:mod:`.plan`); the framing
solve with look-ahead smoothing (:mod:`.framing`); sparse keys with fitted Bezier curves, cuts as key
pairs one frame apart (:mod:`.keys`). The reported track is ``sample_camera_track`` of the written
motion, so what the director reports is exactly what the VMD replays.

Shots are solved in order because of the 180-degree rule: the side the previous camera ends on,
measured against the dancer's line of action at the cut, constrains the next azimuth, and the next
camera's actual side is measured after its solve (a frontal shot is forced when it still disagrees).
"""

from __future__ import annotations

import dataclasses
import math
import numbers
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from choreocam.audio.beats import BeatInfo
from choreocam.audio.structure import onset_energy, phrase_boundaries
from choreocam.convert.mmd_playback import CameraTrack, sample_camera_track
from choreocam.core.errors import ConfigError
from choreocam.director.config import DirectorConfig
from choreocam.director.framing import ShotCamera, camera_sides, ease_weights, line_of_action, smooth, solve_shot
from choreocam.director.keys import camera_motion, fit_keys
from choreocam.director.plan import (
    MAX_AZIMUTH,
    MovePlan,
    choose_azimuth,
    choose_move,
    choose_size,
    choose_style,
    face_azimuth,
    plan_cuts,
)
from choreocam.director.shots import FRAMING, MOVES, TIGHT_SIZES, Shot, resolve_body, wrap_degrees
from choreocam.formats.vmd import VmdMotion
from choreocam.geometry.interpolation import MMD_FPS

__all__ = ["DirectedCamera", "direct_camera"]

#: A static shot whose dancer needs more than this × the composition distance gets another move.
STATIC_SLACK = 1.35
#: A tight size is kept only when some allowed azimuth sees the face this well on average (plan.face_view).
FACE_MIN = 0.7
#: The camera's eye stays at least this fraction of the dancer's height above the floor.
FLOOR_CLEARANCE = 0.05
#: Moves whose camera holds its place (the static-slack rule applies to them).
_HOLDING = ("static", "zoom_in", "zoom_out")
#: Seconds of smoothing of the head's facing used to aim tight shots at the face.
HEAD_SMOOTHING_SECONDS = 0.3


def _orbit_delta(plan: MovePlan, azimuth: float, size: str) -> float:
    """The orbit's yaw change, turned toward the front when it would pass the size's largest azimuth."""
    if plan.move != "orbit":
        return 0.0
    return -plan.yaw_delta if abs(azimuth + plan.yaw_delta) > MAX_AZIMUTH[size] else plan.yaw_delta


def _move_args(plan: MovePlan, azimuth: float, size: str) -> dict[str, object]:
    return dict(move=plan.move, yaw_delta=_orbit_delta(plan, azimuth, size), elevation_end=plan.elevation_end,
                dolly_ratio=plan.dolly_ratio, fov_end=plan.fov_end)


@dataclass(frozen=True, eq=False)
class DirectedCamera:
    """The director's camera.

    Attributes:
        motion: the camera VMD (``VmdMotion.new_camera()``): sparse keys with fitted curves, cuts as key
            pairs one frame apart, integer view angles, one key on the last frame.
        shots: the shots in order, covering frames 0 .. n_frames − 1.
        track: ``sample_camera_track(motion, fps=fps)`` — the replay of the written keys, (n_frames) samples.
        cuts: int64 frames at which a new shot starts (keys at ``c − 1`` and ``c``), i.e. every shot start but 0.
        energy: float32 (n_frames,) the energy curve used.
        phrase_frames: int64 phrase starts used.
        config: the configuration.
    """

    motion: VmdMotion
    shots: tuple[Shot, ...]
    track: CameraTrack
    cuts: np.ndarray
    energy: np.ndarray
    phrase_frames: np.ndarray
    config: DirectorConfig

    @property
    def n_frames(self) -> int:
        return int(self.shots[-1].end_frame)


def _check_inputs(n: int, beats: object, fps: object, energy: object) -> np.ndarray | None:
    if isinstance(fps, bool) or not isinstance(fps, numbers.Real) or not math.isfinite(fps) or fps <= 0:
        raise ConfigError(f"fps must be a positive number, got {fps!r}")
    if fps != MMD_FPS:
        raise ConfigError(f"the director works at MMD's {MMD_FPS:g} fps (VMD key frames); resample the joints "
                          f"and beats to 30 fps, got fps={fps!r}")
    if not isinstance(beats, BeatInfo):
        raise ConfigError(f"beats must be a BeatInfo (choreocam.audio.beats.beats), got {type(beats).__name__}")
    if beats.fps != fps:
        raise ConfigError(f"beats are at {beats.fps:g} fps but the joints at {fps:g} fps")
    if beats.n_frames != n:
        raise ConfigError(f"beats cover {beats.n_frames} frames but the joints have {n}; align them "
                          f"(choreocam.audio.structure.offset_beats(beats, offset, n_frames={n}))")
    if np.asarray(beats.beat_frames).size == 0:
        raise ConfigError("the music has no beats to cut on (beats.beat_frames is empty)")
    if energy is None:
        return None
    e = np.asarray(energy, dtype=np.float64)
    if e.shape != (n,):
        raise ConfigError(f"energy must have shape ({n},) like the joints, got {e.shape}")
    if not np.isfinite(e).all():
        raise ConfigError("energy contains NaN or infinite values")
    return np.clip(e, 0.0, 1.0)


def direct_camera(
    joints: np.ndarray,
    *,
    beats: BeatInfo,
    fps: float = 30.0,
    config: DirectorConfig = DirectorConfig(),  # noqa: B008 - frozen, immutable default
    joint_map: Mapping[str, int] | None = None,
    energy: np.ndarray | None = None,
    phrases: np.ndarray | None = None,
) -> DirectedCamera:
    """Film a dance: plan the cuts and shots, solve the framing and write the camera as sparse MMD keys.

    Args:
        joints: (F, J, 3) dancer joints per frame, right-handed MMD units; J = 60 in
            :data:`~choreocam.geometry.skeletons.DCM_JOINTS` order unless ``joint_map`` is given.
        beats: the music's beats on the same timeline (``beats.n_frames == F``; use
            :func:`choreocam.audio.structure.offset_beats` when the music starts later).
        fps: frame rate of the joints and beats (30: VMD key frames).
        config: style knobs.
        joint_map: DCM joint name → index into ``joints`` for other skeletons (see
            :func:`choreocam.director.shots.resolve_body`).
        energy: (F,) energy in [0, 1] (e.g. :func:`choreocam.audio.structure.onset_energy` with the
            audio); default: from ``beats.onset_strength``.
        phrases: phrase start frames; default :func:`choreocam.audio.structure.phrase_boundaries`.

    Returns:
        A :class:`DirectedCamera`.

    Raises:
        ConfigError: wrong joint shape, NaN joints, mismatched frame counts or rates, no beats, bad energy.
    """
    if not isinstance(config, DirectorConfig):
        raise ConfigError(f"config must be a DirectorConfig, got {type(config).__name__}")
    body = resolve_body(joints, joint_map)
    n = body.n_frames
    e = _check_inputs(n, beats, fps, energy)
    if e is None:
        e = onset_energy(beats).astype(np.float64)
    if phrases is None:
        phrase_frames = phrase_boundaries(beats, energy=e)
    else:
        phrase_frames = np.unique(np.asarray(phrases, dtype=np.int64))
        if phrase_frames.size and (phrase_frames.min() < 0 or phrase_frames.max() >= n):
            raise ConfigError(f"phrase frames must lie in [0, {n}), got {phrase_frames.min()}..{phrase_frames.max()}")
    rng = np.random.default_rng(config.seed)
    starts = plan_cuts(n, beat_frames=beats.beat_frames, downbeat_frames=beats.downbeat_frames,
                       phrase_frames=phrase_frames, energy=e, fps=fps, config=config, rng=rng)
    ends = np.concatenate([starts[1:], [n]])
    heading = line_of_action(body, fps=fps)
    hf = smooth(body.facing(part="head"), int(round(HEAD_SMOOTHING_SECONDS * fps)))
    head_heading = np.degrees(np.arctan2(hf[:, 0], hf[:, 2]))
    phrase_set = set(phrase_frames.tolist())

    # the eye stays above the floor (the lowest the feet go) by a twentieth of the dancer's height
    floor_clear = min(0.0, float(body.level("feet").min())) + FLOOR_CLEARANCE * body.height
    shots: list[Shot] = []
    cams: list[ShotCamera] = []
    counts = {m: 0 for m in MOVES}
    prev_size: str | None = None
    prev_eye: np.ndarray | None = None
    for s, t in zip(starts.tolist(), ends.tolist(), strict=True):
        energy_s = float(e[s:t].mean())
        side_in = 0
        if prev_eye is not None:
            side_in = int(camera_sides(prev_eye[None], body, np.array([s]), heading,
                                       neutral_degrees=config.neutral_degrees)[1][0])
        at_phrase = s in phrase_set or s == 0
        size = choose_size(prev_size, energy_s, at_phrase=at_phrase, config=config, rng=rng)
        if size in TIGHT_SIZES:
            # a tight shot needs the face: if no allowed azimuth sees it through the shot, film wider
            best = max(face_azimuth(0.0, side_in, heading=float(heading[s]), head_heading=head_heading[s:t],
                                    yaw_offsets=np.zeros(t - s), size=size, config=config)[1], 0.0)
            if best < FACE_MIN:
                size = choose_size(prev_size, energy_s, at_phrase=at_phrase, config=config, rng=rng,
                                   exclude=TIGHT_SIZES)
        fr = FRAMING[size]
        fov = int(rng.integers(fr.fov[0], fr.fov[1] + 1))
        elevation = float(rng.uniform(*fr.elevation))
        angle, roll, zoom = choose_style(size, fov, config=config, rng=rng)
        if angle is not None:
            elevation = float(rng.uniform(*angle))
        roll_start, roll_end = roll if roll is not None else (0.0, None)
        excluded: set[str] = set()
        plan = zoom or choose_move(size, energy_s, elevation, config=config, rng=rng, counts=counts)
        for attempt in range(3):
            drawn = choose_azimuth(side_in, config=config, rng=rng, force_neutral=attempt == 2, size=size)
            if attempt == 2 and plan.move == "orbit":  # a forced frontal shot stays frontal at its start
                excluded.add("orbit")
                plan = choose_move(size, energy_s, elevation, config=config, rng=rng, counts=counts, exclude=excluded)
            while True:
                az = drawn
                if size in TIGHT_SIZES and attempt < 2:
                    # the allowed azimuth nearest the drawn one that sees the face; an orbit turns with the head
                    best = (-1.0, drawn)
                    for sign in ((1.0, -1.0) if plan.move == "orbit" else (1.0,)):
                        trial = dataclasses.replace(plan, yaw_delta=sign * plan.yaw_delta)
                        a, score = face_azimuth(drawn, side_in, heading=float(heading[s]),
                                                head_heading=head_heading[s:t], size=size, config=config,
                                                yaw_offsets=_orbit_delta(trial, drawn, size) * ease_weights(t - s))
                        if score > best[0] + 1e-9:
                            best, plan = (score, a), trial
                    az = best[1]
                for _ in range(4):  # a low angle from afar would put the eye under the floor: lift it just enough
                    cam = solve_shot(body, s, t, size=size, yaw=float(wrap_degrees(heading[s] + az)),
                                     elevation=elevation, fov=fov,
                                     thirds_sign=float(np.sign(az)) if abs(az) >= config.neutral_degrees else 0.0,
                                     fps=fps, margin=config.margin, roll=roll_start, roll_end=roll_end,
                                     **_move_args(plan, az, size))
                    if float(cam.eye[:, 1].min()) >= floor_clear:
                        break
                    need = float(np.degrees(np.arcsin(np.clip(
                        (floor_clear - cam.channels[:, 1]) / np.maximum(cam.distance, 1e-9), -1.0, 1.0))).max()) + 1.0
                    elevation = max(elevation, need)
                    if plan.elevation_end is not None:
                        plan = dataclasses.replace(plan, elevation_end=max(plan.elevation_end, need))
                if plan.move not in _HOLDING or cam.distance[0] <= STATIC_SLACK * cam.nominal_distance:
                    break
                # the dancer travels too far for a still camera: another move, drawn the same way
                excluded.update(_HOLDING)
                plan = choose_move(size, energy_s, elevation, config=config, rng=rng, counts=counts, exclude=excluded)
            az_out, side_out = camera_sides(cam.eye[:1], body, np.array([s]), heading,
                                            neutral_degrees=config.neutral_degrees)
            if side_in * int(side_out[0]) >= 0:
                break
        counts[plan.move] += 1
        shots.append(Shot(start_frame=s, end_frame=t, size=size, move=plan.move, azimuth=float(az_out[0]),
                          side=int(side_out[0]), fov=fov, elevation=elevation, roll=roll_start))
        cams.append(cam)
        prev_size, prev_eye = size, cam.eye[-1]

    frames, values, curves = [], [], []
    for shot, cam in zip(shots, cams, strict=True):
        d = float(np.mean(cam.distance))
        scale = np.array([1.0, 1.0, 1.0, d, d, d, 1.0, 0.1])
        fitted = fit_keys(cam.channels, scale=scale, tolerance=config.key_tolerance * d)
        frames.append(shot.start_frame + fitted.index)
        values.append(cam.channels[fitted.index])
        curves.append(fitted.curves)
    motion = camera_motion(np.concatenate(frames), np.concatenate(values), np.concatenate(curves))
    track = sample_camera_track(motion, fps=fps)
    cuts = starts[1:].astype(np.int64)
    for arr in (cuts, phrase_frames):
        arr.setflags(write=False)
    energy_out = e.astype(np.float32)
    energy_out.setflags(write=False)
    return DirectedCamera(motion=motion, shots=tuple(shots), track=track, cuts=cuts, energy=energy_out,
                          phrase_frames=phrase_frames, config=config)
