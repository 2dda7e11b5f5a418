"""A camera for a dance and its song, with the creator's controls: ``camera generate`` and ``camera regenerate``.

:func:`camera_generate` plays the dance on the model, analyses the song on the motion timeline and films it with
the classical director (or the learned camera), honouring :class:`CameraControl`: ``keep`` (a camera VMD whose keys
are kept, all of them or the spans ``keep_ranges``), ``shots`` (a shots file to direct from,
:mod:`choreocam.director.control`). Next to the camera it writes its shot list (``CAMERA.shots.json``), which
``--shots`` reads back. :func:`camera_regenerate` replaces one span of an existing camera and keeps every key
outside it (a kept camera whose spans are the rest of the timeline).

With the learned camera, kept spans (and the listed shots, solved by the director) are in-painting constraints of
the diffusion loop (:func:`choreocam.pipelines.camera.generate_camera` ``known``): the model leads into and out of
them; the VMD then carries the kept keys themselves, cut at the seams.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from choreocam.core.errors import ConfigError, UsageError
from choreocam.core.paths import PathLike, atomic_write_text, check_output, require_file

__all__ = ["CameraControl", "DanceOnSong", "camera_generate", "camera_regenerate", "listed_as_kept",
           "load_dance_on_song", "resolve_control", "shots_path", "write_shots"]

FPS = 30.0


@dataclass(frozen=True)
class CameraControl:
    """What the user fixes: ``keep`` (a camera VMD) with ``keep_ranges`` (``"30-45s"``, …; none = all its keys),
    and ``shots`` (a shots file)."""

    keep: Path | None = None
    keep_ranges: tuple[str, ...] = ()
    shots: Path | None = None

    def __post_init__(self) -> None:
        if self.keep_ranges and self.keep is None:
            raise UsageError("--keep-range needs --keep CAMERA.vmd (the camera whose span is kept)")

    @property
    def empty(self) -> bool:
        return self.keep is None and self.shots is None

    def inputs(self) -> list[Path]:
        return [p for p in (self.keep, self.shots) if p is not None]


def resolve_control(control: CameraControl | None, n_frames: int) -> tuple[Any, Any]:
    """``(KeptCamera | None, shot specs | None)`` of a control on a timeline of ``n_frames`` frames.

    Raises:
        ConfigError, FormatError, UsageError: unreadable files, spans outside the dance, a bad shots file.
    """
    if control is None or control.empty:
        return None, None
    from choreocam.director.control import keep_camera, parse_span, shots_from_json
    from choreocam.formats.vmd import read_vmd

    keep = None
    if control.keep is not None:
        motion = read_vmd(require_file(control.keep, what="kept camera"))
        if len(motion.cameras) == 0:
            raise ConfigError(f"{control.keep}: --keep needs a camera VMD (it has no camera keys)")
        spans = [parse_span(r, n_frames=n_frames, fps=FPS) for r in control.keep_ranges] or None
        keep = keep_camera(motion, spans, n_frames=n_frames)
    specs = None
    if control.shots is not None:
        path = require_file(control.shots, what="shots file")
        try:
            doc = json.loads(path.read_text(encoding="utf-8"))
        except (UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise ConfigError(f"{path}: not a JSON shots file ({exc})") from None
        specs = shots_from_json(doc, n_frames=n_frames, source=str(path))
    return keep, specs


def shots_path(camera_path: PathLike) -> Path:
    """Where ``camera generate`` writes the shot list of ``camera_path``: ``NAME.shots.json`` beside it."""
    p = Path(camera_path)
    return p.with_name(p.stem + ".shots.json")


def write_shots(path: PathLike, camera: Any, *, meta: dict[str, Any] | None = None) -> Path:
    """Write a directed camera's shot list (:func:`choreocam.director.control.shots_to_json`) atomically."""
    from choreocam.director.control import shots_to_json

    doc = shots_to_json(camera.specs, fps=FPS, kept=camera.kept_spans, meta=meta)
    return atomic_write_text(path, json.dumps(doc, indent=1, ensure_ascii=False) + "\n")


@dataclass(frozen=True, eq=False)
class DanceOnSong:
    """A dance played on its model, with the song on the motion timeline."""

    joints: np.ndarray
    song: Any  # pipelines.film.SongAnalysis
    n_frames: int
    extra: dict[str, Any] = field(default_factory=dict)


def load_dance_on_song(music: PathLike, motion: PathLike, *, model: PathLike | None, music_offset: int
                       ) -> DanceOnSong:
    """Read the dance, play it on the model (default the mannequin), and analyse the song on its timeline.

    Raises:
        UsageError: the motion has no bone keys.
        ChoreocamError: unreadable files.
    """
    from choreocam.convert.mannequin import build_mannequin
    from choreocam.convert.mmd_playback import bake_motion, dcm_joint_positions, warn_unmatched_bones
    from choreocam.formats.model import read_model
    from choreocam.formats.vmd import read_vmd
    from choreocam.pipelines.film import analyse_song

    vmd = read_vmd(motion)
    if len(vmd.bones) == 0:
        raise UsageError(f"{motion}: not a dance motion (it has no bone keys)")
    mmd_model = read_model(model) if model is not None else build_mannequin()
    song = analyse_song(music, offset=int(music_offset), n_frames=int(vmd.bones["frame"].max()) + 1)
    baked = bake_motion(mmd_model, vmd, fps=FPS, n_frames=song.n_frames)
    warn_unmatched_bones(baked, motion)
    return DanceOnSong(joints=dcm_joint_positions(baked, warn=False), song=song, n_frames=song.n_frames)


def _check_paths(music: PathLike, motion: PathLike, output: PathLike, *, model: PathLike | None, force: bool,
                 control: CameraControl | None, extra_inputs: tuple[PathLike, ...] = ()) -> Path:
    out = Path(output)
    if out.suffix.lower() != ".vmd":
        raise UsageError(f"{out}: the camera must be written as a .vmd file")
    inputs = [music, motion, model, *(control.inputs() if control else []), *extra_inputs]
    check_output(out, force=force, inputs=inputs)
    check_output(shots_path(out), force=force, inputs=inputs, what="shot list")
    for path, what in ((music, "song"), (motion, "dance"), (model, "model")):
        if path is not None:
            require_file(path, what=what)
    return out


def camera_generate(music: PathLike, motion: PathLike, output: PathLike, *, model: PathLike | None = None,
                    config: Any = None, music_offset: int = 0, control: CameraControl | None = None,
                    learned: Any = None, force: bool = False, label: str = "") -> str:
    """Write a camera VMD (and its shot list) for a dance and its song; returns the summary line.

    Args:
        music, motion, model: the song, the dance VMD, the model it is played on (default the mannequin).
        output: the camera .vmd to write; the shot list goes to :func:`shots_path` of it.
        config: the director's :class:`~choreocam.director.DirectorConfig` (default: classic with seed 0).
        music_offset: motion frame at which the song starts.
        control: kept keys and a shots file.
        learned: a learned camera maker, ``(song, joints, known) → (VMD, camera)``
            (:func:`choreocam.training.camera_run.learned_camera`; default: the classical director).
        force: replace existing outputs.
        label: what the summary calls the learned camera.

    Raises:
        UsageError: bad paths; ChoreocamError: unreadable inputs or controls.
    """
    from choreocam.director import shot_statistics
    from choreocam.formats.vmd import write_vmd
    from choreocam.pipelines.film import direct_song

    out = _check_paths(music, motion, output, model=model, force=force, control=control)
    dance = load_dance_on_song(music, motion, model=model, music_offset=music_offset)
    keep, specs = resolve_control(control, dance.n_frames)
    if learned is not None:
        known = keep
        if specs:
            known = listed_as_kept(dance.joints, dance.song, config, specs, keep)
        motion_out, cam = learned(dance.song, dance.joints, known)
        write_vmd(motion_out, out)
        honoured = f"; in-painted {len(known.spans)} span(s) and kept their keys" if known is not None else ""
        return (f"wrote {out}: {len(motion_out.cameras)} camera keys over {dance.n_frames / FPS:.1f} s "
                f"({label or 'learned camera'}{honoured})")
    camera = direct_song(dance.joints, dance.song, config=config, keep=keep, shots=specs)
    write_vmd(camera.motion, out)
    write_shots(shots_path(out), camera, meta={"camera": out.name, "seed": int(camera.config.seed)})
    stats = shot_statistics(camera, joints=dance.joints, fps=FPS)
    kept = f"; kept {keep.copied} keys of {keep.source} in {len(keep.spans)} span(s)" if keep is not None else ""
    listed = f"; {len(specs)} shot(s) from {control.shots}" if specs else ""
    return (f"wrote {out}: {len(camera.motion.cameras)} camera keys, {stats['n_shots']} shots "
            f"({stats['shots_per_minute']:.1f} per minute) over {dance.n_frames / FPS:.1f} s; dancer missing in "
            f"{100 * stats['dancer_missing_rate']:.1f} % of frames{kept}{listed}\n"
            f"wrote {shots_path(out)}: the shot list (edit it and pass --shots to direct from it)")


def listed_as_kept(joints: np.ndarray, song: Any, config: Any, specs: Any, keep: Any) -> Any:
    """The listed shots, solved by the director, as spans the learned camera is in-painted with (with ``keep``):
    a size, angle or move a shot asks for reaches the learned camera this way."""
    from choreocam.director.control import keep_camera
    from choreocam.formats.vmd import VmdMotion
    from choreocam.pipelines.film import direct_song

    directed = direct_song(joints, song, config=config, keep=keep, shots=specs)
    spans = [(s.start, s.end - 1) for s in specs] + list(keep.spans if keep is not None else ())
    merged = VmdMotion.new_camera()
    merged.cameras = directed.motion.cameras
    merged.source = "the listed shots"
    return keep_camera(merged, spans, n_frames=song.n_frames)


def camera_regenerate(camera: PathLike, music: PathLike, motion: PathLike, output: PathLike, *, span: str,
                      model: PathLike | None = None, config: Any = None, music_offset: int = 0,
                      force: bool = False) -> str:
    """Replace the span ``span`` (``"30-45s"``) of ``camera`` with a newly directed one; every key outside it stays.

    Raises:
        UsageError: bad paths; ConfigError: a span outside the dance, a camera without keys.
    """
    from choreocam.director import shot_statistics
    from choreocam.director.control import keep_camera, parse_span
    from choreocam.formats.vmd import read_vmd, write_vmd
    from choreocam.pipelines.film import direct_song

    out = _check_paths(music, motion, output, model=model, force=force, control=None, extra_inputs=(camera,))
    old = read_vmd(require_file(camera, what="camera"))
    if len(old.cameras) == 0:
        raise ConfigError(f"{camera}: not a camera VMD (it has no camera keys)")
    dance = load_dance_on_song(music, motion, model=model, music_offset=music_offset)
    a, b = parse_span(span, n_frames=dance.n_frames, fps=FPS, what="--from/--to")
    rest = [(0, a - 1)] if a > 0 else []
    if b + 1 <= dance.n_frames - 1:
        rest.append((b + 1, dance.n_frames - 1))
    if not rest:
        raise ConfigError(f"--from/--to {span} covers the whole dance: use camera generate instead")
    keep = keep_camera(old, rest, n_frames=dance.n_frames)
    directed = direct_song(dance.joints, dance.song, config=config, keep=keep)
    write_vmd(directed.motion, out)
    write_shots(shots_path(out), directed, meta={"camera": out.name, "seed": int(directed.config.seed),
                                                 "regenerated": [round(a / FPS, 4), round((b + 1) / FPS, 4)]})
    inside = [s for s in directed.shots if s.move != "kept"]
    stats = shot_statistics(directed, joints=dance.joints, fps=FPS)
    return (f"wrote {out}: frames {a}..{b} ({a / FPS:.2f}–{(b + 1) / FPS:.2f} s) directed anew in {len(inside)} "
            f"shot(s); {keep.copied} keys of {camera} kept outside it; dancer missing in "
            f"{100 * stats['dancer_missing_rate']:.1f} % of frames\nwrote {shots_path(out)}: the shot list")
