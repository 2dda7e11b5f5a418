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
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from choreocam.audio.beats import BeatInfo
from choreocam.audio.structure import onset_energy, phrase_boundaries
from choreocam.convert.mmd_playback import CameraTrack, sample_camera_track
from choreocam.core.errors import ConfigError
from choreocam.director.analysis import frame_sizes
from choreocam.director.config import DirectorConfig
from choreocam.director.control import TARGET_ALIASES, KeptCamera, ShotSpec
from choreocam.director.framing import ShotCamera, camera_sides, ease_weights, line_of_action, smooth, solve_shot
from choreocam.director.keys import camera_motion, fit_keys
from choreocam.director.plan import (
    HIGH_ANGLE,
    LOW_ANGLE,
    MAX_AZIMUTH,
    WHIP_FRAMES,
    MovePlan,
    choose_azimuth,
    choose_move,
    choose_size,
    choose_special,
    choose_style,
    face_azimuth,
    plan_cuts,
)
from choreocam.director.shots import FRAMING, MOVES, SHOT_SIZES, TIGHT_SIZES, Shot, resolve_body, wrap_degrees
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
    if plan.move not in ("orbit", "orbit_crane"):
        return 0.0
    return -plan.yaw_delta if abs(azimuth + plan.yaw_delta) > MAX_AZIMUTH[size] else plan.yaw_delta


def _move_args(plan: MovePlan) -> dict[str, object]:
    return dict(move=plan.move, yaw_delta=plan.yaw_delta, elevation_end=plan.elevation_end,
                dolly_ratio=plan.dolly_ratio, fov_end=plan.fov_end, push_in=plan.push_in,
                whip_degrees=plan.whip_degrees, whip_frames=WHIP_FRAMES)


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
        specs: the resolved choices of every directed shot (kept spans excluded), in order: the shots file.
        kept_spans: the kept spans (a, b), inclusive frames.
    """

    motion: VmdMotion
    shots: tuple[Shot, ...]
    track: CameraTrack
    cuts: np.ndarray
    energy: np.ndarray
    phrase_frames: np.ndarray
    config: DirectorConfig
    specs: tuple[ShotSpec, ...] = ()
    kept_spans: tuple[tuple[int, int], ...] = ()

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


def _plan_gap(g0: int, g1: int, *, beats: BeatInfo, phrase_frames: np.ndarray, energy: np.ndarray, fps: float,
              config: DirectorConfig, rng: np.random.Generator) -> list[int]:
    """Shot starts inside the free frames ``g0 .. g1 − 1`` (plan_cuts on the shifted timeline)."""
    starts = plan_cuts(g1 - g0, beat_frames=np.asarray(beats.beat_frames, np.int64) - g0,
                       downbeat_frames=np.asarray(beats.downbeat_frames, np.int64) - g0,
                       phrase_frames=phrase_frames - g0, energy=energy[g0:g1], fps=fps, config=config, rng=rng)
    return (starts + g0).tolist()


def _check_listed(shots: Sequence[ShotSpec], n: int, keep: KeptCamera | None) -> list[ShotSpec]:
    listed = sorted(shots, key=lambda x: x.start)
    for spec in listed:
        if not isinstance(spec, ShotSpec):
            raise ConfigError(f"shots must be ShotSpec records, got {type(spec).__name__}")
        if not 0 <= spec.start < spec.end <= n:
            raise ConfigError(f"the shot at frames {spec.start}..{spec.end} must lie inside the dance's frames "
                              f"0..{n} (end exclusive)")
        if keep is not None and any(spec.start <= b and a < spec.end for a, b in keep.spans):
            raise ConfigError(f"the shot at {spec.start / MMD_FPS:g}–{spec.end / MMD_FPS:g} s overlaps a kept span "
                              f"of {keep.source}")
    for prev, cur in zip(listed, listed[1:], strict=False):
        if cur.start < prev.end:
            raise ConfigError(f"the shot at frames {cur.start}..{cur.end} overlaps the shot at "
                              f"{prev.start}..{prev.end}")
    return listed


def _segments(n: int, listed: list[ShotSpec], keep: KeptCamera | None, plan: Any) -> list[ShotSpec | tuple[int, int]]:
    """Every shot in time order: the listed shots, the kept spans (as (a, b) inclusive) and the planned free shots."""
    taken = [(s.start, s.end) for s in listed] + [(a, b + 1) for a, b in (keep.spans if keep else ())]
    taken.sort()
    out: list[ShotSpec | tuple[int, int]] = [*listed, *(keep.spans if keep else ())]
    pos = 0
    for a, b in [*taken, (n, n)]:
        if a > pos:
            starts = plan(pos, a)
            out += [ShotSpec(start=s, end=e) for s, e in zip(starts, [*starts[1:], a], strict=True)]
        pos = max(pos, b)
    out.sort(key=lambda x: x.start if isinstance(x, ShotSpec) else x[0])
    return out


def _angle_range(angle: str, size: str) -> tuple[float, float]:
    if angle == "low":
        return LOW_ANGLE
    if angle == "high":
        return HIGH_ANGLE if size not in ("closeup", "face") else (12.0, 25.0)
    return FRAMING[size].elevation


def _listed_move(spec: ShotSpec, size: str, fov: int, elevation: float, energy: float, *, config: DirectorConfig,
                 rng: np.random.Generator) -> MovePlan:
    """The move a shot lists, its parameters from the list or else drawn as the style would draw them."""
    move = spec.move
    assert move is not None
    if move in ("zoom_in", "zoom_out", "dolly_zoom"):
        ratio = float(rng.uniform(1.25, 1.6))
        end = spec.fov_end if spec.fov_end is not None else float(
            np.clip(fov / ratio if move == "zoom_in" else fov * ratio, 8.0, 70.0))
        return MovePlan(move, fov_end=float(end))
    if move in ("orbit_crane", "push_in", "whip"):
        drawn = None
        for _ in range(32):  # the style's parameters for this move
            cfg = dataclasses.replace(config, zoom_probability=0.0, dolly_zoom_probability=0.0,
                                      orbit_crane_probability=float(move == "orbit_crane"),
                                      push_in_probability=float(move == "push_in"),
                                      whip_probability=float(move == "whip"))
            drawn = choose_special(size, fov, elevation, energy, config=cfg, rng=rng)
            if drawn is not None:
                break
        assert drawn is not None
        return dataclasses.replace(
            drawn, yaw_delta=spec.orbit_degrees if spec.orbit_degrees is not None else drawn.yaw_delta,
            elevation_end=spec.crane_to if spec.crane_to is not None else drawn.elevation_end,
            push_in=spec.push_in if spec.push_in is not None else drawn.push_in,
            whip_degrees=spec.whip_degrees if spec.whip_degrees is not None else drawn.whip_degrees)
    others = set(MOVES) - {move}
    drawn = choose_move(size, energy, elevation, config=dataclasses.replace(config, motion_intensity=1.0), rng=rng,
                        exclude=others)
    if drawn.move != move:  # a move the size does not draw by itself
        drawn = MovePlan(move, yaw_delta=float(rng.choice([-1.0, 1.0]) * 30.0),
                         elevation_end=elevation + 15.0 if move == "crane" else None,
                         dolly_ratio=1.3 if move in ("dolly_in", "dolly_out") else 1.0)
    return dataclasses.replace(
        drawn, yaw_delta=spec.orbit_degrees if spec.orbit_degrees is not None else drawn.yaw_delta,
        elevation_end=spec.crane_to if spec.crane_to is not None else drawn.elevation_end,
        dolly_ratio=spec.dolly_ratio if spec.dolly_ratio is not None else drawn.dolly_ratio)


def _rounded(plan: MovePlan) -> MovePlan:
    """Parameters on the shots file's grid (what is written is what was solved)."""
    return dataclasses.replace(
        plan, yaw_delta=round(plan.yaw_delta, 1), dolly_ratio=round(plan.dolly_ratio, 3),
        elevation_end=None if plan.elevation_end is None else round(plan.elevation_end, 1),
        fov_end=None if plan.fov_end is None else round(plan.fov_end, 1), push_in=round(plan.push_in, 3),
        whip_degrees=round(plan.whip_degrees, 1))


def _spec_of(s: int, t: int, size: str, elevation: float, roll: float, roll_end: float | None, plan: MovePlan,
             fov: int, azimuth: float, target: str | None) -> ShotSpec:
    m = plan.move
    return ShotSpec(
        start=s, end=t, size=size, angle=elevation, roll=roll,
        roll_end=None if roll_end is None or roll_end == roll else roll_end,
        move=m, orbit_degrees=plan.yaw_delta if m in ("orbit", "orbit_crane") else None,
        crane_to=plan.elevation_end if m in ("crane", "orbit_crane") else None,
        dolly_ratio=plan.dolly_ratio if m in ("dolly_in", "dolly_out") else None, fov=fov,
        fov_end=plan.fov_end if m in ("zoom_in", "zoom_out", "dolly_zoom") else None,
        whip_degrees=plan.whip_degrees if m == "whip" else None, push_in=plan.push_in if m == "push_in" else None,
        azimuth=azimuth, target=target)


def direct_camera(
    joints: np.ndarray,
    *,
    beats: BeatInfo,
    fps: float = 30.0,
    config: DirectorConfig = DirectorConfig(),  # noqa: B008 - frozen, immutable default
    joint_map: Mapping[str, int] | None = None,
    energy: np.ndarray | None = None,
    phrases: np.ndarray | None = None,
    shots: Sequence[ShotSpec] | None = None,
    keep: KeptCamera | None = None,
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
        shots: a shot list (:mod:`choreocam.director.control`): these shots are filmed with the choices they give
            (the rest drawn by the style); frames they do not cover are planned as usual.
        keep: spans of an existing camera to keep (:func:`choreocam.director.control.keep_camera`): their keys
            are written as they are, the director films around them and cuts at the seams, on the side of the
            line of action and at another size than the kept camera there.

    Each shot's choices are drawn from its own generator (the seed and its start frame), so a shot the list
    gives in full, or a shot outside a changed span, is filmed the same however its neighbours change.

    Returns:
        A :class:`DirectedCamera`; its ``specs`` are every directed shot's resolved choices (a shots file).

    Raises:
        ConfigError: wrong joint shape, NaN joints, mismatched frame counts or rates, no beats, bad energy,
            shots outside the dance or overlapping each other or a kept span.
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
    if keep is not None and not isinstance(keep, KeptCamera):
        raise ConfigError(f"keep must be a KeptCamera (director.control.keep_camera), got {type(keep).__name__}")
    if keep is not None and keep.spans[-1][1] >= n:
        raise ConfigError(f"{keep.source}: a kept span ends at frame {keep.spans[-1][1]}, after the dance "
                          f"({n} frames)")
    listed = _check_listed(shots or (), n, keep)
    plan_rng = np.random.default_rng(config.seed)
    segments = _segments(n, listed, keep, lambda g0, g1: _plan_gap(
        g0, g1, beats=beats, phrase_frames=phrase_frames, energy=e, fps=fps, config=config, rng=plan_rng))
    heading = line_of_action(body, fps=fps)
    hf = smooth(body.facing(part="head"), int(round(HEAD_SMOOTHING_SECONDS * fps)))
    head_heading = np.degrees(np.arctan2(hf[:, 0], hf[:, 2]))
    phrase_set = set(phrase_frames.tolist())
    beat_grid = np.asarray(beats.beat_frames, np.int64)
    kept_eye = kept_size = kept_side = None
    if keep is not None:
        kept_motion = VmdMotion.new_camera()
        kept_motion.cameras = keep.keys
        kept_track = sample_camera_track(kept_motion, fps=fps)
        m = min(n, len(kept_track.samples.fov))
        kept_eye = np.asarray(kept_track.pose.eye, np.float64)[:m]
        kept_size = frame_sizes(kept_track, body, m)
        kept_side = camera_sides(kept_eye, body, np.arange(m), heading, neutral_degrees=config.neutral_degrees)[1]

    # the eye stays above the floor (the lowest the feet go) by a twentieth of the dancer's height
    floor_clear = min(0.0, float(body.level("feet").min())) + FLOOR_CLEARANCE * body.height
    shots_out: list[Shot] = []
    cams: list[ShotCamera | None] = []
    specs: list[ShotSpec] = []
    counts = {m: 0 for m in MOVES}
    prev_size: str | None = None
    prev_eye: np.ndarray | None = None
    prev_roll = 0.0
    history: list[tuple[str, str]] = []  # (size, move) of the directed shots so far
    for k, seg in enumerate(segments):
        if not isinstance(seg, ShotSpec):  # a kept span: the next shot cuts from its last frame
            a, b = seg
            sizes = np.bincount(kept_size[a:b + 1], minlength=len(SHOT_SIZES))
            shots_out.append(Shot(start_frame=a, end_frame=b + 1, size=SHOT_SIZES[int(sizes.argmax())], move="kept",
                                  side=int(kept_side[a]), fov=int(round(float(kept_track.samples.fov[a])))))
            cams.append(None)
            prev_size, prev_eye, prev_roll = SHOT_SIZES[int(kept_size[b])], kept_eye[b], 0.0
            continue
        spec = seg
        s, t = spec.start, spec.end
        rng = np.random.default_rng([config.seed, s])
        energy_s = float(e[s:t].mean())
        side_in = 0
        if prev_eye is not None:
            side_in = int(camera_sides(prev_eye[None], body, np.array([s]), heading,
                                       neutral_degrees=config.neutral_degrees)[1][0])
        avoid: set[str] = set()
        nxt = segments[k + 1] if k + 1 < len(segments) else None
        if kept_side is not None and nxt is not None and not isinstance(nxt, ShotSpec):
            # the cut into a kept span: this shot ends on the kept camera's side, at another size
            if int(kept_side[nxt[0]]) != 0:
                side_in = int(kept_side[nxt[0]])
            avoid.add(SHOT_SIZES[int(kept_size[nxt[0]])])
        if len(history) >= 3 and history[-1][0] == history[-3][0]:
            avoid.add(history[-2][0])  # variety: no A-B-A-B sizes
        at_phrase = s in phrase_set or s == 0
        size = spec.size
        if size is None:
            size = choose_size(prev_size, energy_s, at_phrase=at_phrase, config=config, rng=rng, exclude=avoid)
            if size in TIGHT_SIZES:
                # a tight shot needs the face: if no allowed azimuth sees it through the shot, film wider
                best = max(face_azimuth(0.0, side_in, heading=float(heading[s]), head_heading=head_heading[s:t],
                                        yaw_offsets=np.zeros(t - s), size=size, config=config)[1], 0.0)
                if best < FACE_MIN:
                    size = choose_size(prev_size, energy_s, at_phrase=at_phrase, config=config, rng=rng,
                                       exclude=set(TIGHT_SIZES) | avoid)
        fr = FRAMING[size]
        lo_fov, hi_fov = (int(round(v * config.fov_scale)) for v in fr.fov)
        fov = spec.fov if spec.fov is not None else int(rng.integers(lo_fov, hi_fov + 1))
        elevation = float(rng.uniform(*fr.elevation))
        angle, roll = choose_style(size, fov, config=config, rng=rng, previous_roll=prev_roll)
        if isinstance(spec.angle, str):
            angle = _angle_range(spec.angle, size)
        if angle is not None:
            elevation = float(rng.uniform(*angle))
        if spec.angle is not None and not isinstance(spec.angle, str):
            elevation = float(spec.angle)
        elevation = round(elevation, 1)
        roll_start, roll_end = roll if roll is not None else (0.0, None)
        if spec.roll is not None:
            roll_start, roll_end = float(spec.roll), spec.roll_end
        elif spec.roll_end is not None:
            roll_end = spec.roll_end
        roll_start = round(roll_start, 1)
        roll_end = None if roll_end is None else round(float(roll_end), 1)
        target = None
        if spec.target is not None and spec.target != "auto":
            target = TARGET_ALIASES.get(spec.target, spec.target)
            if target not in body.index:
                raise ConfigError(f"the shot at {s / fps:g} s: target {spec.target!r} is not a joint of the dancer "
                                  f"(use auto, a DCM joint name or one of {', '.join(TARGET_ALIASES)})")
        repeat = {history[-1][1]} if len(history) >= 2 and history[-1][1] == history[-2][1] else set()
        excluded: set[str] = set(repeat)
        if spec.move is not None:
            plan = _listed_move(spec, size, fov, elevation, energy_s, config=config, rng=rng)
        else:
            plan = choose_special(size, fov, elevation, energy_s, config=config, rng=rng, exclude=excluded) \
                or choose_move(size, energy_s, elevation, config=config, rng=rng, counts=counts, exclude=excluded)
            if plan.move == "push_in" and np.count_nonzero((beat_grid > s) & (beat_grid < t)) < 2:
                plan = MovePlan("dolly_in", dolly_ratio=1.3)  # too few beats to push in on
        plan = _rounded(plan)
        for attempt in range(3):
            if spec.azimuth is not None:
                drawn = float(spec.azimuth)
            else:
                drawn = choose_azimuth(side_in, config=config, rng=rng, force_neutral=attempt == 2, size=size)
            if attempt == 2 and plan.move in ("orbit", "orbit_crane") and spec.move is None:
                excluded.update(("orbit", "orbit_crane"))  # a forced frontal shot stays frontal at its start
                plan = _rounded(choose_move(size, energy_s, elevation, config=config, rng=rng, counts=counts,
                                            exclude=excluded))
            while True:
                az = drawn
                if size in TIGHT_SIZES and attempt < 2 and spec.azimuth is None:
                    # the allowed azimuth nearest the drawn one that sees the face; an orbit turns with the head
                    best = (-1.0, drawn)
                    orbits = plan.move in ("orbit", "orbit_crane") and spec.orbit_degrees is None
                    for sign in ((1.0, -1.0) if orbits else (1.0,)):
                        trial = dataclasses.replace(plan, yaw_delta=sign * plan.yaw_delta)
                        a_, score = face_azimuth(drawn, side_in, heading=float(heading[s]),
                                                 head_heading=head_heading[s:t], size=size, config=config,
                                                 yaw_offsets=_orbit_delta(trial, drawn, size) * ease_weights(t - s))
                        if score > best[0] + 1e-9:
                            best, plan = (score, a_), trial
                    az = best[1]
                az = round(float(az), 1)
                if spec.orbit_degrees is None and plan.move in ("orbit", "orbit_crane"):
                    plan = dataclasses.replace(plan, yaw_delta=_orbit_delta(plan, az, size))
                for _ in range(4):  # a low angle from afar would put the eye under the floor: lift it just enough
                    cam = solve_shot(body, s, t, size=size, yaw=float(wrap_degrees(heading[s] + az)),
                                     elevation=elevation, fov=fov,
                                     thirds_sign=float(np.sign(az)) if abs(az) >= config.neutral_degrees else 0.0,
                                     fps=fps, margin=config.margin, roll=roll_start, roll_end=roll_end,
                                     **_move_args(plan), beat_frames=beat_grid, aim=target)
                    if float(cam.eye[:, 1].min()) >= floor_clear:
                        break
                    need = float(np.degrees(np.arcsin(np.clip(
                        (floor_clear - cam.channels[:, 1]) / np.maximum(cam.distance, 1e-9), -1.0, 1.0))).max()) + 1.0
                    elevation = max(elevation, math.ceil(need * 10.0) / 10.0)
                    if plan.elevation_end is not None:
                        plan = dataclasses.replace(plan, elevation_end=max(plan.elevation_end,
                                                                           math.ceil(need * 10.0) / 10.0))
                if (plan.move not in _HOLDING or spec.move is not None
                        or cam.distance[0] <= STATIC_SLACK * cam.nominal_distance):
                    break
                # the dancer travels too far for a still camera: another move, drawn the same way
                excluded.update(_HOLDING)
                plan = _rounded(choose_move(size, energy_s, elevation, config=config, rng=rng, counts=counts,
                                            exclude=excluded))
            az_out, side_out = camera_sides(cam.eye[:1], body, np.array([s]), heading,
                                            neutral_degrees=config.neutral_degrees)
            if side_in * int(side_out[0]) >= 0 or spec.azimuth is not None:
                break
        counts[plan.move] += 1
        history.append((size, plan.move))
        shots_out.append(Shot(start_frame=s, end_frame=t, size=size, move=plan.move, azimuth=float(az_out[0]),
                              side=int(side_out[0]), fov=fov, elevation=elevation, roll=roll_start))
        specs.append(_spec_of(s, t, size, elevation, roll_start, roll_end, plan, fov, az,
                              spec.target if spec.target is not None else "auto"))
        cams.append(cam)
        prev_size, prev_eye, prev_roll = size, cam.eye[-1], roll_start

    frames, values, curves = [], [], []
    for shot, cam in zip(shots_out, cams, strict=True):
        if cam is None:
            continue
        d = float(np.mean(cam.distance))
        scale = np.array([1.0, 1.0, 1.0, d, d, d, 1.0, 0.1])
        fitted = fit_keys(cam.channels, scale=scale, tolerance=config.key_tolerance * d)
        frames.append(shot.start_frame + fitted.index)
        values.append(cam.channels[fitted.index])
        curves.append(fitted.curves)
    if frames:
        motion = camera_motion(np.concatenate(frames), np.concatenate(values), np.concatenate(curves))
    else:
        motion = VmdMotion.new_camera()
    if keep is not None:
        keys = np.concatenate([motion.cameras, keep.keys.astype(motion.cameras.dtype)])
        motion.cameras = keys[np.argsort(keys["frame"], kind="stable")]
    track = sample_camera_track(motion, fps=fps)
    cuts = np.asarray([sh.start_frame for sh in shots_out[1:]], dtype=np.int64)
    for arr in (cuts, phrase_frames):
        arr.setflags(write=False)
    energy_out = e.astype(np.float32)
    energy_out.setflags(write=False)
    return DirectedCamera(motion=motion, shots=tuple(shots_out), track=track, cuts=cuts, energy=energy_out,
                          phrase_frames=phrase_frames, config=config, specs=tuple(specs),
                          kept_spans=keep.spans if keep is not None else ())
