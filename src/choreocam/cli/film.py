"""``choreocam film``, ``choreocam demo`` and ``choreocam camera generate``: song → dance → camera → files.

Plain functions that return the text to print; the wiring lives in :mod:`choreocam.cli.main`.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

from choreocam.core.errors import UsageError
from choreocam.core.limits import check_frame_offset

__all__ = ["camera_generate", "camera_regenerate", "demo", "director_config", "film", "song_genre_probs",
           "stage_progress"]

DIRECTORS = ("classic", "model")
_STAGE_TEXT = {"song": "generating the song", "model": "loading the model", "music": "analysing the music",
               "dance": "making the dance", "playback": "playing the dance", "director": "directing the camera",
               "export": "writing camera, dance and model", "preview": "rendering preview.mp4",
               "storyboard": "drawing storyboard.png"}


@contextmanager
def stage_progress(*, enabled: bool = True) -> Iterator[Callable[[str, int, int], None]]:
    """Rich progress on stderr: one line per stage (a bar for stages that report steps)."""
    if not enabled:
        yield lambda stage, done, total: None
        return
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    with Progress(TextColumn("{task.description:<34}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
                  console=Console(stderr=True)) as bar:
        tasks: dict[str, int] = {}
        current: list[str] = []

        def update(stage: str, done: int, total: int) -> None:
            if stage not in tasks:
                if current:  # the previous stage is over
                    prev = tasks[current[-1]]
                    t = bar.tasks[prev].total
                    bar.update(prev, total=t or 1, completed=t or 1)
                tasks[stage] = bar.add_task(_STAGE_TEXT.get(stage, stage), total=None)
                current.append(stage)
            if total:
                bar.update(tasks[stage], total=total, completed=done)

        yield update
        if current:
            last = tasks[current[-1]]
            t = bar.tasks[last].total
            bar.update(last, total=t or 1, completed=t or 1)


def _director(name: str) -> None:
    if name not in DIRECTORS:
        raise UsageError(f"--camera/--director must be one of {', '.join(DIRECTORS)}, got {name!r}")


def _summary(result) -> str:  # noqa: ANN001 - FilmResult
    cam = result.report["camera"]
    missing = cam.get("dancer_missing_rate")
    lines = [f"{cam['n_shots']} shots ({cam['shots_per_minute']:.1f} per minute), dancer missing in "
             f"{100 * (missing or 0):.1f} % of frames; stage seconds: "
             + ", ".join(f"{k} {v:.1f}" for k, v in result.report["timings_seconds"].items())]
    width = max(len(n) for n in result.files)
    dance = result.report.get("dance", {})
    if "summary" in dance:
        lines.insert(0, "generated " + dance["summary"])
    elif dance.get("dance") == "library":
        lines.insert(0, f"danced by the library dancer: {dance['clips']} clips from {dance['source_dances']} real "
                        f"dances (genre {dance['genre']}; motion from {dance.get('library_source')}, licence in "
                        f"report.json)")
    lines += [f"wrote {name:<{width}}  {path}" for name, path in result.files.items()]
    return "\n".join(lines)


def director_config(*, seed: int, shots_per_minute: float | None = None, intensity: float | None = None,
                    shot_mix: str | None = None, style: str = "classic"):  # noqa: ANN201 - a DirectorConfig
    """The director's style from command-line knobs (``None`` keeps a default) on top of ``style``
    (``classic``, ``animator`` or a profile JSON: :func:`choreocam.director.profile.style_config`).

    ``shot_mix`` is ``"long=1,full=3,medium=2,closeup=1,face=0.5"`` (relative weights; sizes left out weigh 0).
    """
    import dataclasses

    from choreocam.director import SHOT_SIZES, DirectorConfig
    from choreocam.director.profile import load_style, style_config

    profile = load_style(style)
    cfg = DirectorConfig(seed=seed) if profile is None else style_config(profile, seed=seed)
    changes: dict = {}
    if shots_per_minute is not None:
        if not 1.0 <= shots_per_minute <= 60.0:
            raise UsageError(f"--shots-per-minute must be in 1..60, got {shots_per_minute:g}")
        mean = 60.0 / shots_per_minute
        changes["mean_shot_seconds"] = mean
        changes["min_shot_seconds"] = min(cfg.min_shot_seconds, 0.5 * mean)
        changes["max_shot_seconds"] = max(cfg.max_shot_seconds, 2.0 * mean)
    if intensity is not None:
        changes["motion_intensity"] = intensity
    if shot_mix is not None:
        weights = dict.fromkeys(SHOT_SIZES, 0.0)
        for part in [p for p in shot_mix.split(",") if p.strip()]:
            name, _, value = part.partition("=")
            name = name.strip()
            if name not in weights:
                raise UsageError(f"--shot-mix: unknown shot size {name!r}; sizes are {', '.join(SHOT_SIZES)}")
            try:
                weights[name] = float(value)
            except ValueError:
                raise UsageError(f"--shot-mix: {part.strip()!r} must be SIZE=WEIGHT, e.g. full=3") from None
        changes["size_mix"] = tuple(weights[k] for k in SHOT_SIZES)
    return dataclasses.replace(cfg, **changes)


def _options(*, music_offset: float, seed: int, size: str, render: bool, force: bool,  # noqa: ANN202
             director=None, dancer: str = "library", library: Path | None = None,  # noqa: ANN001
             genre: str = "auto", genre_probs=None, dance_intensity: float = 0.5, control=None):  # noqa: ANN001
    from choreocam.pipelines.film import FilmOptions
    from choreocam.pipelines.library_dance import DANCERS
    from choreocam.render.preview import parse_size

    check_frame_offset(music_offset, name="--music-offset")
    if dancer not in DANCERS:
        raise UsageError(f"--dancer must be one of {', '.join(DANCERS)}, got {dancer!r}")
    if not 0.0 <= dance_intensity <= 1.0:
        raise UsageError(f"--dance-intensity must be in 0..1, got {dance_intensity:g}")
    width, height = parse_size(size)
    if dancer == "library":
        from choreocam.synth.motion_library import load_bundled_library

        load_bundled_library(library)  # a bad library is reported before the song is analysed
    return FilmOptions(music_offset=int(music_offset), seed=seed, render=render, width=width, height=height,
                       force=force, director=director, dancer=dancer, library=library, dance_genre=genre,
                       genre_probs=genre_probs, dance_intensity=dance_intensity, control=control)


def song_genre_probs(song: Path, genre: str, genre_checkpoint: Path | None) -> dict[str, float] | None:
    """The genre network's probabilities for ``--genre auto --genre-checkpoint RUN`` (else None)."""
    if genre != "auto" or genre_checkpoint is None:
        return None
    from choreocam.audio.io import load_audio
    from choreocam.core.paths import require_file
    from choreocam.training.checkpoint import load_genre_classifier, predict_genre

    net = load_genre_classifier(Path(genre_checkpoint))
    y, sr = load_audio(require_file(song, what="song"), sr=None)
    return predict_genre(net, y, sr)


def film(song: Path, out_dir: Path, *, dance: Path | None, model: Path | None, music_offset: float, camera: str,
         seed: int, size: str, render: bool, force: bool, show_progress: bool = True,
         shots_per_minute: float | None = None, intensity: float | None = None, shot_mix: str | None = None,
         camera_checkpoint: Path | None = None, steps: int | None = None, gw1: float = 1.75, gw2: float = 1.0,
         dancer: str = "library", library: Path | None = None, genre: str = "auto",
         genre_checkpoint: Path | None = None, dance_intensity: float = 0.5, dance_model: Path | None = None,
         dance_steps: int | None = None, legs: str = "planted", style: str = "animator", keep: Path | None = None,
         keep_range: list[str] | None = None, shots: Path | None = None) -> str:
    from choreocam.pipelines.film import film as run

    dance_fn = None
    if dance_model is not None:
        if dance is not None:
            raise UsageError("give --dance or --dance-model, not both")
        from choreocam.training.dance_run import song_dance_maker

        dance_fn = song_dance_maker(dance_model, genre=genre, genre_checkpoint=genre_checkpoint, steps=dance_steps,
                                    legs=legs, seed=seed)  # the run is checked before any other work

    _director(camera)
    style_cfg = director_config(seed=seed, shots_per_minute=shots_per_minute, intensity=intensity, shot_mix=shot_mix,
                                style=style)
    probs = song_genre_probs(song, genre, genre_checkpoint) if dance is None and dance_fn is None \
        and dancer == "library" else None
    options = _options(music_offset=music_offset, seed=seed, size=size, render=render, force=force,
                       director=style_cfg, dancer=dancer, library=library, genre=genre, genre_probs=probs,
                       dance_intensity=dance_intensity, control=_control(keep, keep_range, shots))
    camera_fn = None
    if camera == "model":
        if camera_checkpoint is None:
            raise UsageError("--camera model needs --camera-checkpoint RUN_DIR (a run of `choreocam train camera`)")
        from choreocam.training.camera_run import learned_camera

        learned = learned_camera(camera_checkpoint, seed=seed, steps=steps, gw1=gw1, gw2=gw2)  # checked first

        def camera_fn(joints, analysis, known=None):  # noqa: ANN001, ANN202
            return learned(analysis, joints, known)[0]
    with stage_progress(enabled=show_progress) as update:
        result = run(song, out_dir, dance=dance, model=model, options=options, progress=update, camera_fn=camera_fn,
                     camera_name=f"classic director, style {style}" if camera_fn is None
                     else f"model ({camera_checkpoint})", dance_fn=dance_fn)
    return _summary(result)


def demo(out_dir: Path, *, seconds: float, style: str, bpm: float | None, seed: int, size: str, render: bool,
         force: bool, show_progress: bool = True, dancer: str = "library", library: Path | None = None) -> str:
    from choreocam.pipelines.film import demo as run

    options = _options(music_offset=0, seed=seed, size=size, render=render, force=force, dancer=dancer,
                       library=library, genre="any", director=director_config(seed=seed, style="animator"))
    with stage_progress(enabled=show_progress) as update:
        result = run(out_dir, seconds=seconds, style=style, bpm=bpm, options=options, progress=update)
    song = result.report["generated_song"]
    return f"a {song['duration_s']:.0f}-s {song['style']} song at {song['bpm']:g} BPM in {song.get('key', '?')}\n" \
           + _summary(result)


def _control(keep: Path | None, keep_range: list[str] | None, shots: Path | None):  # noqa: ANN202
    from choreocam.pipelines.camera_direct import CameraControl

    return CameraControl(keep=keep, keep_ranges=tuple(keep_range or ()), shots=shots)


def camera_generate(music: Path, motion: Path, output: Path, *, model: Path | None, director: str,
                    music_offset: float, seed: int, shots_per_minute: float | None = None,
                    intensity: float | None = None, shot_mix: str | None = None, checkpoint: Path | None = None,
                    steps: int | None = None, gw1: float = 1.75, gw2: float = 1.0, force: bool = False,
                    style: str = "animator", keep: Path | None = None, keep_range: list[str] | None = None,
                    shots: Path | None = None) -> str:
    from choreocam.pipelines.camera_direct import camera_generate as run
    from choreocam.training.camera_run import learned_camera

    _director(director)
    style_cfg = director_config(seed=seed, shots_per_minute=shots_per_minute, intensity=intensity, shot_mix=shot_mix,
                                style=style)
    check_frame_offset(music_offset, name="--music-offset")
    control = _control(keep, keep_range, shots)
    learned = None
    if checkpoint is not None or director == "model":
        if checkpoint is None:
            raise UsageError("--director model needs --checkpoint RUN_DIR (a run of `choreocam train camera`)")
        learned = learned_camera(checkpoint, seed=seed, steps=steps, gw1=gw1, gw2=gw2)  # checked before any work
    return run(music, motion, output, model=model, config=style_cfg, music_offset=int(music_offset), control=control,
               learned=learned, force=force,
               label=f"learned camera from {checkpoint}, {steps or 'its default'} steps, gw1 {gw1:g}, gw2 {gw2:g}, "
                     f"seed {seed}")


def camera_regenerate(camera: Path, music: Path, motion: Path, output: Path, *, start: str, end: str,
                      model: Path | None, music_offset: float, seed: int, style: str = "animator",
                      force: bool = False) -> str:
    from choreocam.pipelines.camera_direct import camera_regenerate as run

    check_frame_offset(music_offset, name="--music-offset")
    span = f"{_seconds(start, '--from')}-{_seconds(end, '--to')}s"
    return run(camera, music, motion, output, span=span, model=model, config=director_config(seed=seed, style=style),
               music_offset=int(music_offset), force=force)


def _seconds(text: str, name: str) -> float:
    """``"30s"``, ``"30"`` or ``"1:30"`` → seconds."""
    t = str(text).strip().lower().removesuffix("s")
    try:
        if ":" in t:
            m, _, sec = t.partition(":")
            return 60.0 * float(m) + float(sec)
        return float(t)
    except ValueError:
        raise UsageError(f"{name}: {text!r} must be a time in seconds (30s) or minutes:seconds (1:30)") from None
