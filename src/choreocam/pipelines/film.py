"""From a song to a filmed dance: beats → dance → playback → the classical director → files, preview, storyboard.

:func:`film` is the work behind ``choreocam film`` (and ``demo``); :func:`direct_song` is the camera
part alone (``choreocam camera generate``). Timeline: motion frame ``f`` is VMD frame ``f`` (30 fps);
the song starts at motion frame ``music_offset`` (WAVEFILE's music starts at 160), so its beats are
moved there before the director cuts on them. Without a dance, a dance is generated on the song's beats
and phrases (its sections are the song's phrases, their energy the mean onset energy), covering the song
from frame 0 to its end: by default the library dancer (:mod:`choreocam.synth.library_dancer`, real AIST++
motion retargeted onto the model with planted legs), or the procedural dance of :mod:`choreocam.synth.dance`.

Outputs in the folder: ``camera.vmd`` (the director's camera), ``dance.vmd`` (the dance used: the
input's bytes, or the generated dance), ``dance.bvh`` (the dance on the model's skeleton, metres),
``model.pmx`` (only when the built-in mannequin danced), ``preview.mp4`` (shot and overview side by
side, with the song), ``storyboard.png`` and ``report.json``.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from choreocam.core.errors import ConfigError
from choreocam.core.limits import check_frame_offset, check_vmd_frame
from choreocam.core.paths import (
    PathLike,
    StagedFolder,
    atomic_write_bytes,
    atomic_write_text,
    check_output_folder,
    require_file,
)

__all__ = [
    "FILM_OUTPUTS",
    "FilmOptions",
    "FilmResult",
    "SongAnalysis",
    "analyse_song",
    "check_film_outputs",
    "direct_song",
    "film",
    "phrase_sections",
]

FPS = 30.0
#: Every file :func:`film` may write, in the order it writes them.
FILM_OUTPUTS = ("dance.vmd", "dance.bvh", "model.pmx", "camera.vmd", "shots.json", "preview.mp4", "storyboard.png",
                "report.json", "viewer.json")
#: BVH length unit: metres (1 MMD unit = 8 cm).
BVH_SCALE = 0.08
#: (stage, done, total): called as a stage progresses (total 0 for a stage without steps).
Progress = Callable[[str, int, int], None]


@dataclass(frozen=True)
class FilmOptions:
    """What :func:`film` makes.

    Attributes:
        music_offset: motion frame at which the song starts (integer frames, may be 0).
        seed: seed of the generated dance and of the director.
        director: the director's style knobs (:class:`choreocam.director.DirectorConfig`), ``None`` = defaults
            with ``seed``.
        render: write ``preview.mp4`` (and ``storyboard.png``).
        width, height: one preview panel (the video is twice as wide: shot and overview).
        force: overwrite existing outputs.
        dancer: without a dance: ``"library"`` (the motion-library dancer, :mod:`choreocam.synth.library_dancer`)
            or ``"procedural"`` (:mod:`choreocam.synth.dance`).
        library: the library dancer's library file (default: the shipped AIST++ library).
        dance_genre: the library dancer's ``--genre`` (:func:`~choreocam.pipelines.library_dance.library_genre`).
        genre_probs: the genre network's probabilities for ``dance_genre="auto"`` (None: the tempo decides).
        dance_intensity: the library dancer's intensity, 0..1.
        control: the camera controls (:class:`~choreocam.pipelines.camera_direct.CameraControl`: ``--keep``,
            ``--keep-range``, ``--shots``).
    """

    music_offset: int = 0
    seed: int = 0
    director: Any = None
    render: bool = True
    width: int = 640
    height: int = 360
    force: bool = False
    dancer: str = "library"
    library: Path | None = None
    dance_genre: str = "auto"
    genre_probs: Any = None
    dance_intensity: float = 0.5
    control: Any = None

    def __post_init__(self) -> None:
        check_frame_offset(self.music_offset)
        from choreocam.pipelines.library_dance import DANCERS

        if self.dancer not in DANCERS:
            raise ConfigError(f"dancer must be one of {', '.join(DANCERS)}, got {self.dancer!r}")
        if isinstance(self.dance_intensity, bool) or not isinstance(self.dance_intensity, int | float) \
                or not 0.0 <= float(self.dance_intensity) <= 1.0:
            raise ConfigError(f"dance intensity must be a number in [0, 1], got {self.dance_intensity!r}")
        if isinstance(self.seed, bool) or int(self.seed) != self.seed or self.seed < 0:
            raise ConfigError(f"seed must be a non-negative integer, got {self.seed!r}")


@dataclass(frozen=True, eq=False)
class SongAnalysis:
    """A song on the motion timeline: its samples, beats (moved by the offset), energy and phrases."""

    path: Path
    y: np.ndarray
    sr: float
    duration: float
    offset: int
    n_frames: int
    beats: Any  # BeatInfo on the motion timeline
    energy: np.ndarray
    phrase_frames: np.ndarray


def _shift(curve: np.ndarray, offset: int, n: int) -> np.ndarray:
    out = np.zeros(n, np.float32)
    src = np.arange(n) - offset
    ok = (src >= 0) & (src < len(curve))
    out[ok] = np.asarray(curve)[src[ok]]
    return out


def analyse_song(song: PathLike, *, offset: int = 0, n_frames: int | None = None) -> SongAnalysis:
    """Load a song and put its beats, energy and phrases on the motion timeline.

    Args:
        song: an audio file.
        offset: motion frame at which the song starts.
        n_frames: length of the motion timeline; default: until the song ends.

    Raises:
        FormatError, UsageError: unreadable or missing audio.
        ConfigError: a song without beats, or a timeline that misses the song.
    """
    from choreocam.audio.beats import beats as track_beats
    from choreocam.audio.features import feature_rate
    from choreocam.audio.features import n_frames as frames_of
    from choreocam.audio.io import load_audio
    from choreocam.audio.structure import music_structure, offset_beats

    path = require_file(song, what="song")
    offset = check_frame_offset(offset)
    if n_frames is not None:
        check_vmd_frame(int(n_frames) - 1, source=str(path))
    y, sr = load_audio(path, sr=feature_rate(FPS), min_duration=1.0 / FPS)  # the beat tracker's own rate
    duration = len(y) / sr
    info = track_beats(y, sr=sr, fps=FPS)
    if info.beat_frames.size < 2:
        raise ConfigError(f"{path}: no beat found in the song (is it silent?)")
    structure = music_structure(info, y, sr=sr)
    n = frames_of(duration, FPS) + int(offset) if n_frames is None else int(n_frames)
    if n < 1:
        raise ConfigError(f"{path}: the song starts at frame {offset}, after the motion's end")
    moved = offset_beats(info, int(offset), n_frames=n)
    if moved.beat_frames.size < 2:
        raise ConfigError(f"{path}: with the music offset {offset}, no beat of the song falls inside the motion "
                          f"(frames 0..{n - 1})")
    phrases = np.asarray(structure.phrase_frames, np.int64) + int(offset)
    phrases = np.unique(np.concatenate([[0], phrases[(phrases >= 0) & (phrases < n)]]))
    return SongAnalysis(path=path, y=y, sr=float(sr), duration=duration, offset=int(offset), n_frames=n,
                        beats=moved, energy=_shift(structure.energy, int(offset), n), phrase_frames=phrases)


def phrase_sections(song: SongAnalysis) -> list[tuple[float, float, float]]:
    """(start s, end s, energy 0..1) per phrase, from 0 to the timeline's last frame: the dance's sections."""
    from choreocam.audio.structure import phrase_energy

    n = song.n_frames
    bounds = [*song.phrase_frames.tolist(), n]
    energy = phrase_energy(bounds, song.energy)
    end = (n - 1) / FPS  # the motion's last frame (the dance's last key)
    out = [(a / FPS, min(b / FPS, end), float(e)) for a, b, e in zip(bounds[:-1], bounds[1:], energy, strict=True)]
    return [sec for sec in out if sec[1] > sec[0]]


def _director_config(options: FilmOptions) -> Any:
    from choreocam.director import DirectorConfig

    if options.director is None:
        return DirectorConfig(seed=int(options.seed))
    if not isinstance(options.director, DirectorConfig):
        raise ConfigError(f"director must be a DirectorConfig, got {type(options.director).__name__}")
    return options.director


def direct_song(joints: np.ndarray, song: SongAnalysis, *, config: Any = None, keep: Any = None,
                shots: Any = None) -> Any:
    """The classical director's camera (a :class:`~choreocam.director.DirectedCamera`) on ``song``'s timeline,
    with kept spans and a shot list (:func:`choreocam.director.direct_camera`).

    Raises:
        ConfigError: the joints and the song's timeline differ in length.
    """
    from choreocam.director import DirectorConfig, direct_camera

    if joints.shape[0] != song.n_frames:
        raise ConfigError(f"the dance has {joints.shape[0]} frames but the song's timeline {song.n_frames}")
    return direct_camera(joints, beats=song.beats, fps=FPS, config=config or DirectorConfig(),
                         energy=np.clip(song.energy, 0.0, 1.0), phrases=song.phrase_frames, keep=keep, shots=shots)


@dataclass
class FilmResult:
    """What :func:`film` wrote (``files``: name → path) and its report (the content of report.json)."""

    out_dir: Path
    files: dict[str, Path] = field(default_factory=dict)
    report: dict[str, Any] = field(default_factory=dict)


class _Stages:
    def __init__(self, progress: Progress | None) -> None:
        self.progress = progress
        self.seconds: dict[str, float] = {}
        self._name = ""
        self._t0 = 0.0

    def start(self, name: str) -> None:
        self._name, self._t0 = name, time.perf_counter()
        if self.progress is not None:
            self.progress(name, 0, 0)

    def step(self, done: int, total: int) -> None:
        if self.progress is not None:
            self.progress(self._name, done, total)

    def stop(self) -> None:
        self.seconds[self._name] = round(time.perf_counter() - self._t0, 3)


def film_output_names(*, model_given: bool, render: bool, song: bool = False) -> list[str]:
    """The files :func:`film` (``song``: :func:`demo`) writes for these options, in writing order."""
    names = [n for n in FILM_OUTPUTS if n != "model.pmx" or not model_given]
    if not render:
        names = [n for n in names if n not in ("preview.mp4", "storyboard.png")]
    return (["song.wav"] if song else []) + names


def check_film_outputs(out_dir: PathLike, *, model_given: bool, render: bool, force: bool,
                       inputs: Iterable[PathLike | None] = (), song: bool = False) -> Path:
    """Check the output folder of :func:`film` / :func:`demo` before any work (see
    :func:`choreocam.core.paths.check_output_folder`: the folder may be new, its parent must exist).

    Raises:
        UsageError: an output exists (without ``force``) or is an input; the path is a file; no parent folder.
        WriteError: the folder cannot be written into.
    """
    return check_output_folder(out_dir, names=film_output_names(model_given=model_given, render=render, song=song),
                               force=force, inputs=inputs)


def film(
    song: PathLike,
    out_dir: PathLike,
    *,
    dance: PathLike | None = None,
    model: PathLike | None = None,
    options: FilmOptions = FilmOptions(),
    progress: Progress | None = None,
    extra_report: dict[str, Any] | None = None,
    camera_fn: Callable[[np.ndarray, SongAnalysis], Any] | None = None,
    camera_name: str = "classic",
    dance_fn: Callable[[SongAnalysis, Any], tuple[Any, dict[str, Any]]] | None = None,
) -> FilmResult:
    """Film a dance to a song: write the camera, the dance, the preview, the storyboard and a report.

    Args:
        song: the music.
        out_dir: the folder to write into (created if needed).
        dance: a motion VMD; default: a generated dance on the song's beats (``options.dancer``).
        model: the model (PMD/PMX); default: the built-in mannequin (also written as model.pmx).
        options: offset, seed, director style, preview size, ``force``.
        progress: per-stage progress callback.
        extra_report: more entries for report.json (e.g. how a generated song was made).
        camera_fn: another camera maker (e.g. the learned camera): ``(joints (F, 60, 3), song) →``
            camera :class:`~choreocam.formats.vmd.VmdMotion`; default the classical director. With camera
            controls (``options.control``) it is called with a third argument, the
            :class:`~choreocam.director.control.KeptCamera` to in-paint and keep.
        camera_name: what ``report.json`` calls the camera maker.
        dance_fn: another dance maker when ``dance`` is None (e.g. a learned dance model):
            ``(song, MMD model) → (dance VMD on the song's timeline, report.json's "dance" entry)``.

    Raises:
        UsageError: outputs exist (without ``force``) or would overwrite an input.
        ChoreocamError: unreadable inputs, bad options; no output is left half-written.
    """
    out = Path(out_dir)
    song_path = require_file(song, what="song")
    inputs = [song_path] + [require_file(p, what=w) for p, w in ((dance, "dance"), (model, "model")) if p is not None]
    if options.control is not None:
        inputs += [require_file(p, what="camera control file") for p in options.control.inputs()]
    check_film_outputs(out, model_given=model is not None, render=options.render, force=options.force,
                       inputs=inputs)
    with StagedFolder(out, replaces=FILM_OUTPUTS) as staged:
        report = _film_into(staged.dir, song_path, dance=dance, model=model, options=options, progress=progress,
                            extra_report=extra_report, camera_fn=camera_fn, camera_name=camera_name,
                            inputs=inputs, dance_fn=dance_fn)
    files = {name: out / name for name in report["files"]}
    return FilmResult(out_dir=out, files=files, report=report)


def _film_into(stage: Path, song_path: Path, *, dance: PathLike | None, model: PathLike | None,
               options: FilmOptions, progress: Progress | None, extra_report: dict[str, Any] | None,
               camera_fn: Callable[[np.ndarray, SongAnalysis], Any] | None, camera_name: str,
               inputs: list[Path], song_name: str | None = None,
               dance_fn: Callable[[SongAnalysis, Any], tuple[Any, dict[str, Any]]] | None = None) -> dict[str, Any]:
    """The work of :func:`film`, writing into the staging folder ``stage``; returns the report (its ``files``:
    the names written, ``report.json`` included)."""
    from choreocam.convert.bvh_export import baked_to_bvh
    from choreocam.convert.mannequin import build_mannequin
    from choreocam.convert.mmd_playback import bake_motion, dcm_joint_positions
    from choreocam.director import shot_statistics
    from choreocam.formats.bvh import write_bvh
    from choreocam.formats.model import read_model
    from choreocam.formats.pmx import write_pmx
    from choreocam.formats.vmd import read_vmd, write_vmd

    out = stage
    stages = _Stages(progress)
    files: dict[str, Path] = {}

    stages.start("model")
    mmd_model = read_model(model) if model is not None else build_mannequin()
    stages.stop()

    stages.start("music")
    if dance is not None:
        vmd = read_vmd(dance)
        if vmd.is_camera_file() or len(vmd.bones) == 0:
            raise ConfigError(f"{dance}: not a dance motion (it has no bone keys)")
        last = int(vmd.bones["frame"].max())
        analysis = analyse_song(song_path, offset=options.music_offset, n_frames=last + 1)
        stages.stop()
        dance_source = {"dance": str(dance)}
        baked = None
    else:
        analysis = analyse_song(song_path, offset=options.music_offset)
        stages.stop()
        stages.start("dance")
        vmd, dance_source = (dance_fn or _generated_dance_fn(options))(analysis, mmd_model)
        stages.stop()

    stages.start("playback")
    baked = bake_motion(mmd_model, vmd, fps=FPS, n_frames=analysis.n_frames)
    if dance is not None:
        from choreocam.convert.mmd_playback import warn_unmatched_bones

        warn_unmatched_bones(baked, dance)
    joints = dcm_joint_positions(baked, warn=False)
    stages.stop()

    stages.start("director")
    from choreocam.pipelines.camera_direct import resolve_control

    keep, specs = resolve_control(options.control, analysis.n_frames)
    if camera_fn is None:
        camera = direct_song(joints, analysis, config=_director_config(options), keep=keep, shots=specs)
        camera_motion = camera.motion
    elif keep is None and not specs:
        camera = camera_motion = camera_fn(joints, analysis)
    else:  # the learned camera, in-painted with the kept spans and the listed shots (solved by the director)
        from choreocam.pipelines.camera_direct import listed_as_kept

        known = listed_as_kept(joints, analysis, _director_config(options), specs, keep) if specs else keep
        camera = camera_motion = camera_fn(joints, analysis, known)
    stages.stop()

    stages.start("export")
    files["camera.vmd"] = out / "camera.vmd"
    write_vmd(camera_motion, files["camera.vmd"])
    if camera_fn is None:
        from choreocam.pipelines.camera_direct import write_shots

        files["shots.json"] = out / "shots.json"
        write_shots(files["shots.json"], camera, meta={"camera": "camera.vmd", "seed": int(camera.config.seed)})
    files["dance.vmd"] = out / "dance.vmd"
    if dance is not None:
        atomic_write_bytes(files["dance.vmd"], Path(dance).read_bytes())  # the input's bytes, the umask's mode
    else:
        write_vmd(vmd, files["dance.vmd"])
    files["dance.bvh"] = out / "dance.bvh"
    write_bvh(baked_to_bvh(baked.world, mmd_model, fps=FPS, scale=BVH_SCALE), files["dance.bvh"], precision=5)
    if model is None:
        files["model.pmx"] = out / "model.pmx"
        write_pmx(mmd_model, files["model.pmx"])
    stages.stop()

    if options.render:
        from choreocam.render.assets import MeshAsset
        from choreocam.render.preview import Dancer, RenderOptions, load_camera, render_preview, render_storyboard
        from choreocam.render.video import AudioTrack

        shot = load_camera(files["camera.vmd"], fps=FPS)
        asset = MeshAsset.from_model(mmd_model, texture_dir=Path(model).parent if model is not None else None)
        dancer = Dancer(asset=asset, fps=FPS, points=baked.positions, world=baked.world, name=song_path.name)
        stages.start("preview")
        files["preview.mp4"] = out / "preview.mp4"
        render_preview(dancer, files["preview.mp4"], shot=shot,
                       music=AudioTrack(song_path, offset=options.music_offset / FPS),
                       options=RenderOptions(width=options.width, height=options.height, view="both"),
                       progress=stages.step, inputs=tuple(inputs))
        stages.stop()
        stages.start("storyboard")
        files["storyboard.png"] = out / "storyboard.png"
        render_storyboard(dancer, files["storyboard.png"], shot=shot, title=f"{song_path.name}: classical director",
                          options=RenderOptions(width=320, height=180), inputs=tuple(inputs))
        stages.stop()

    stats = shot_statistics(camera, joints=joints, fps=FPS)
    report = {
        "song": {"file": song_name or str(song_path), "seconds": round(analysis.duration, 3),
                 "tempo_bpm": round(analysis.beats.tempo, 2),
                 "music_offset_frames": analysis.offset, "beats": int(analysis.beats.beat_frames.size),
                 "phrases": int(analysis.phrase_frames.size)},
        "dance": {**dance_source, "frames": int(baked.n_frames), "seconds": round(baked.n_frames / FPS, 3),
                  "model": str(model) if model is not None else "built-in mannequin (model.pmx)"},
        "camera": {"director": camera_name, "seed": int(options.seed), "n_shots": stats["n_shots"],
                   "shots_per_minute": round(stats["shots_per_minute"], 2),
                   "shot_size_histogram": stats["shot_size_histogram"],
                   "shot_size_fraction": {k: round(v, 4) for k, v in stats["shot_size_fraction"].items()},
                   "move_histogram": stats["move_histogram"],
                   "cut_frames": stats["cut_frames"], "cut_times": [round(t, 3) for t in stats["cut_times"]],
                   "n_keys": stats.get("n_keys"), "mean_fov": round(stats["mean_fov"], 2),
                   "dancer_missing_rate": stats.get("dancer_missing_rate"),
                   "dancer_half_missing_rate": stats.get("dancer_half_missing_rate"),
                   "rule_of_180_violations": stats.get("rule_of_180_violations"),
                   **({"kept": {"camera": keep.source, "spans_frames": [list(x) for x in keep.spans],
                                "keys_copied": keep.copied}} if keep is not None else {}),
                   **({"shots_listed": len(specs), "shots_file": str(options.control.shots)} if specs else {})},
        "timings_seconds": stages.seconds,
        "files": sorted([*files, "report.json", "viewer.json"]),
        **(extra_report or {}),
    }
    files["report.json"] = out / "report.json"
    atomic_write_text(files["report.json"], json.dumps(_jsonable(report), indent=2, ensure_ascii=False) + "\n")
    from choreocam.pipelines.view import write_viewer_manifest

    files["viewer.json"] = write_viewer_manifest(  # the browser player's manifest (choreocam view)
        out, frames=int(baked.n_frames), model=model if model is not None else files["model.pmx"],
        motion=files["dance.vmd"], camera=files["camera.vmd"], music=song_path,
        music_offset_frames=int(analysis.offset), shots=files.get("shots.json"), report=files["report.json"],
        title=Path(song_name).name if song_name else song_path.name)
    return report


def _generated_dance_fn(options: FilmOptions) -> Callable[[SongAnalysis, Any], tuple[Any, dict[str, Any]]]:
    return lambda analysis, mmd_model: _generated_dance(analysis, mmd_model, options)


def _generated_dance(analysis: SongAnalysis, mmd_model: Any, options: FilmOptions) -> tuple[Any, dict[str, Any]]:
    """The dance VMD for a film without a dance, and its report entry."""
    beat_times = analysis.beats.beat_frames / FPS
    downbeats = analysis.beats.downbeat_frames / FPS
    if options.dancer == "procedural":
        from choreocam.synth.dance import generate_dance

        generated = generate_dance(beat_times=beat_times, downbeat_times=downbeats,
                                   sections=phrase_sections(analysis), duration_s=(analysis.n_frames - 1) / FPS,
                                   seed=int(options.seed), model_name=mmd_model.name)
        return generated.motion, {"dance": "procedural", "moves": len(generated.moves)}
    from choreocam.convert.smpl_retarget import smpl_to_vmd
    from choreocam.pipelines.library_dance import library_genre
    from choreocam.synth.library_dancer import LibraryDancerOptions, library_dance
    from choreocam.synth.motion_library import load_bundled_library

    lib = load_bundled_library(options.library)
    genre = library_genre(options.dance_genre, lib, genre_probs=options.genre_probs)
    dance = library_dance(lib, beat_times=beat_times, downbeat_times=downbeats, duration_s=analysis.n_frames / FPS,
                          sections=phrase_sections(analysis),
                          options=LibraryDancerOptions(genre=genre, intensity=float(options.dance_intensity),
                                                       seed=int(options.seed), fps=FPS))
    motion = smpl_to_vmd(dance, fps=FPS, model=mmd_model, legs="planted")
    return motion, {"dance": "library", "library": str(lib.path), "genre": dance.genre, "clips": len(dance.clips),
                    "source_dances": len({c.sequence for c in dance.clips}),
                    "library_source": lib.meta.get("source"), "library_license": lib.meta.get("license")}


def _jsonable(x: Any) -> Any:
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.generic):
        return x.item()
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x


def demo(
    out_dir: PathLike,
    *,
    seconds: float = 30.0,
    style: str = "pop",
    bpm: float | None = None,
    options: FilmOptions = FilmOptions(),
    progress: Progress | None = None,
) -> FilmResult:
    """Generate a song (:func:`choreocam.synth.music.generate_song`, seeded by ``options.seed``), write it as
    ``song.wav`` and film a generated dance to it (``options.dancer``) (:func:`film`).

    Raises:
        UsageError: outputs exist (without ``options.force``).
        ConfigError: bad song settings.
    """
    from choreocam.synth.music import generate_song, song_metadata, write_song

    out = Path(out_dir)
    check_film_outputs(out, model_given=False, render=options.render, force=options.force, song=True)
    if progress is not None:
        progress("song", 0, 0)
    t0 = time.perf_counter()
    song = generate_song(duration_s=float(seconds), seed=int(options.seed), style=style, bpm=bpm)
    made = round(time.perf_counter() - t0, 3)
    meta = song_metadata(song)
    summary = {k: meta[k] for k in ("style", "bpm", "key", "duration_s", "sections") if k in meta}
    with StagedFolder(out, replaces=("song.wav", *FILM_OUTPUTS)) as staged:
        write_song(song, staged.dir / "song.wav")
        report = _film_into(staged.dir, staged.dir / "song.wav", dance=None, model=None, options=options,
                            progress=progress, camera_fn=None, camera_name="classic", inputs=[],
                            extra_report={"generated_song": {**summary, "seconds_to_generate": made}},
                            song_name=str(out / "song.wav"))
    files = {"song.wav": out / "song.wav", **{name: out / name for name in report["files"]}}
    return FilmResult(out_dir=out, files=files, report=report)
