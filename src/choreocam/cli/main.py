"""Entry point: ``choreocam`` subcommands, and the mapping of errors to exit codes.

A :class:`~choreocam.core.errors.ChoreocamError` becomes one line on stderr and exit code 2; a
command-line usage error also exits with 2. Library warnings are printed as one line each.
"""

from __future__ import annotations

import os
import sys
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import Annotated

import typer

from choreocam import __version__
from choreocam.core.errors import ChoreocamError

app = typer.Typer(
    name="choreocam",
    help="Camera and dance generation for music, MMD-native.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)
vmd_app = typer.Typer(help="VMD motion/camera files: dump to JSON and build back.", no_args_is_help=True)
app.add_typer(vmd_app, name="vmd")
camera_app = typer.Typer(help="Camera VMDs: generate them for a dance, play them per frame, measure their style.",
                         no_args_is_help=True)
app.add_typer(camera_app, name="camera")
motion_app = typer.Typer(help="Motion VMDs: play them on a model (forward kinematics, IK).", no_args_is_help=True)
app.add_typer(motion_app, name="motion")
model_app = typer.Typer(help="MMD models.", no_args_is_help=True)
app.add_typer(model_app, name="model")
music_app = typer.Typer(help="Songs: features aligned to motion frames, beats and tempo; generated songs.",
                        no_args_is_help=True)
app.add_typer(music_app, name="music")
genre_app = typer.Typer(help="EnchantDance's music-genre network: train it, predict a song's genre.",
                        no_args_is_help=True)
app.add_typer(genre_app, name="genre")
data_app = typer.Typer(help="Datasets: DCM, AIST++, ChoreoSpectrum3D; synthetic ones; checks.", no_args_is_help=True)
app.add_typer(data_app, name="data")
dcm_app = typer.Typer(help="The DCM dataset (DanceCamera3D).", no_args_is_help=True)
data_app.add_typer(dcm_app, name="dcm")
eval_app = typer.Typer(help="The papers' metrics on folders of results: tables (JSON, Markdown) and plots.",
                       no_args_is_help=True)
app.add_typer(eval_app, name="eval")
train_app = typer.Typer(help="Train the learned models (PyTorch Lightning; one device or many).", no_args_is_help=True)
app.add_typer(train_app, name="train")
dance_app = typer.Typer(help="Dances for a song: the library dancer (real motion), learned models; motion libraries.",
                        no_args_is_help=True)
app.add_typer(dance_app, name="dance")
library_app = typer.Typer(help="Motion libraries of the library dancer: build one from real motion, inspect one.",
                          no_args_is_help=True)
dance_app.add_typer(library_app, name="library")

#: Every command that writes files refuses to replace an existing one unless given --force.
Force = Annotated[bool, typer.Option("--force", help="Overwrite existing outputs.")]


def _version(value: bool) -> None:
    if value:
        typer.echo(f"choreocam {__version__}")
        raise typer.Exit()


@app.callback()
def _root(
    version: Annotated[
        bool, typer.Option("--version", callback=_version, is_eager=True, help="Print the version and exit.")
    ] = False,
) -> None:
    """Camera and dance generation for music, MMD-native."""


@app.command("inspect")
def inspect_cmd(file: Annotated[Path, typer.Argument(help="A .vmd, .pmd, .pmx or .bvh file.")]) -> None:
    """Print a short summary: sections and counts, frame range, camera cuts, model sizes."""
    from choreocam.cli.inspect import summarize

    typer.echo(summarize(file))


@vmd_app.command("dump")
def vmd_dump(
    file: Annotated[Path, typer.Argument(help="The VMD file to dump.")],
    output: Annotated[
        Path | None, typer.Option("-o", "--output", help="JSON file to write (default: stdout).")
    ] = None,
    force: Force = False,
) -> None:
    """Write the whole VMD file as JSON, values exactly as stored, keys in file order."""
    from choreocam.core.paths import check_output
    from choreocam.formats.vmd import read_vmd
    from choreocam.formats.vmd_json import vmd_to_json_text, write_vmd_json

    if output is not None:
        check_output(output, force=force, inputs=[file])
    motion = read_vmd(file)
    if output is None:
        sys.stdout.write(vmd_to_json_text(motion))
        return
    write_vmd_json(motion, output)


@vmd_app.command("build")
def vmd_build(
    file: Annotated[Path, typer.Argument(help="A JSON file written by `choreocam vmd dump`.")],
    output: Annotated[Path, typer.Option("-o", "--output", help="VMD file to write.")],
    force: Force = False,
) -> None:
    """Build a VMD file from its JSON form: the exact inverse of `vmd dump`."""
    from choreocam.core.paths import check_output
    from choreocam.formats.vmd import write_vmd
    from choreocam.formats.vmd_json import read_vmd_json

    check_output(output, force=force, inputs=[file])
    write_vmd(read_vmd_json(file), output)


@camera_app.command("sample")
def camera_sample(
    file: Annotated[Path, typer.Argument(help="A camera VMD.")],
    output: Annotated[Path, typer.Option("-o", "--output", help="The .npz file to write.")],
    fps: Annotated[float, typer.Option(help="Output frame rate.")] = 30.0,
    interpolation: Annotated[
        str, typer.Option(help="mmd: MMD playback; dcm: the DCM dataset preprocessing (30 fps).")
    ] = "mmd",
    convention: Annotated[
        str | None, typer.Option(help="Camera rotation convention mmd|dcm (default: as --interpolation).")
    ] = None,
    force: Force = False,
) -> None:
    """Sample a camera VMD per frame: raw key values plus the right-handed eye and axes, as .npz.

    Arrays: frame (F,) VMD frame time, distance (F,), target (F,3) and rotation (F,3) as stored
    (left-handed, radians), fov (F,) degrees, eye, x_axis (right), y_axis (up), z_axis (facing)
    (F,3) right-handed, perspective (F,), fps ().
    """
    from choreocam.cli.playback import write_camera_samples

    typer.echo(write_camera_samples(file, output, fps=fps, interpolation=interpolation, convention=convention,
                                            force=force))


@motion_app.command("bake")
def motion_bake(
    motion: Annotated[Path, typer.Option("--motion", help="The dance VMD.")],
    output: Annotated[Path, typer.Option("-o", "--output", help="The .npz file to write.")],
    model: Annotated[
        Path | None, typer.Option("--model", help="PMX/PMD model to play it on (default: the built-in mannequin).")
    ] = None,
    fps: Annotated[float, typer.Option(help="Output frame rate.")] = 30.0,
    force: Force = False,
) -> None:
    """Play a dance VMD on a model and write joint positions as .npz.

    Arrays: dcm_positions (F,60,3) and dcm_names (60,) for the DanceCamera3D skeleton, positions
    (F,B,3) and bone_names (B,) for every model bone, right-handed MMD units; fps (), units ('mmd').
    """
    from choreocam.cli.playback import write_baked_motion

    typer.echo(write_baked_motion(motion, output, model=model, fps=fps, force=force))


@model_app.command("mannequin")
def model_mannequin(
    output: Annotated[Path, typer.Option("-o", "--output", help="The .pmx file to write.")],
    force: Force = False,
) -> None:
    """Write choreocam's built-in mannequin: the MMD standard bone set, standard IK, a low-poly mesh."""
    from choreocam.convert.mannequin import build_mannequin
    from choreocam.core.errors import UsageError
    from choreocam.core.paths import check_output
    from choreocam.formats.pmx import write_pmx

    if output.suffix.lower() != ".pmx":
        raise UsageError(f"{output}: the mannequin is written as PMX; name the output .pmx")
    check_output(output, force=force)
    model = build_mannequin()
    write_pmx(model, output)
    typer.echo(f"wrote {output}: {len(model.skeleton)} bones, {model.mesh.n_vertices} vertices")


@music_app.command("features")
def music_features_cmd(
    song: Annotated[Path, typer.Argument(help="A song: wav, flac, ogg, mp3 (m4a/aac with ffmpeg).")],
    output: Annotated[Path, typer.Option("-o", "--output", help="The .npy file to write (frames, dims).")],
    kind: Annotated[
        str, typer.Option(help="fact35 (35-d, FACT/EDGE), bailando438 (438-d, Bailando) or jukebox (4800-d).")
    ] = "fact35",
    fps: Annotated[float, typer.Option(help="Motion frame rate: one feature row per motion frame.")] = 30.0,
    start_bpm: Annotated[
        float | None, typer.Option(help="Tempo prior for the beat tracker (default: from an AIST++ name, else 120).")
    ] = None,
    jukebox_weights: Annotated[
        Path | None, typer.Option(help="Folder with the Jukebox 5b weights (--kind jukebox; needs jukemirlib).")
    ] = None,
    force: Force = False,
) -> None:
    """Compute music features with one row per motion frame and write them as .npy (float32)."""
    from choreocam.cli.music import write_features

    message = write_features(song, output, kind=kind, fps=fps, start_bpm=start_bpm, jukebox_weights=jukebox_weights,
                             force=force)
    typer.echo(message)


@music_app.command("beats")
def music_beats_cmd(
    song: Annotated[Path, typer.Argument(help="A song: wav, flac, ogg, mp3 (m4a/aac with ffmpeg).")],
    output: Annotated[
        Path | None, typer.Option("-o", "--output", help="JSON file to write (default: stdout).")
    ] = None,
    fps: Annotated[float, typer.Option(help="Motion frame rate of the beat and downbeat frame indices.")] = 30.0,
    start_bpm: Annotated[float | None, typer.Option(help="Tempo prior for the beat tracker.")] = None,
    force: Force = False,
) -> None:
    """Beats, downbeats (frame indices at --fps) and tempo of a song, as JSON."""
    from choreocam.cli.music import write_beats

    typer.echo(write_beats(song, output, fps=fps, start_bpm=start_bpm, force=force))


@music_app.command("generate")
def music_generate_cmd(
    output: Annotated[Path, typer.Option("-o", "--output", help="The .wav to write (beats and sections: .json).")],
    seconds: Annotated[float, typer.Option("--seconds", help="Length in seconds.")] = 30.0,
    style: Annotated[str, typer.Option("--style", help="pop, edm, house, hiphop, funk, rock or ballad.")] = "pop",
    bpm: Annotated[float | None, typer.Option("--bpm", help="Tempo (default: drawn from the style).")] = None,
    seed: Annotated[int, typer.Option("--seed", help="The same seed gives the same song.")] = 0,
    force: Force = False,
) -> None:
    """Generate a song (drums, bass, chords, lead; intro, verses, choruses) with its beats and sections."""
    from choreocam.cli.music import write_generated_song

    typer.echo(write_generated_song(output, seconds=seconds, style=style, bpm=bpm, seed=seed, force=force))


@genre_app.command("train")
def genre_train_cmd(
    data_dir: Annotated[Path, typer.Argument(help="Folder of DATA_DIR/<genre>/<song>.(wav|mp3|flac|ogg|...).")],
    run_dir: Annotated[Path, typer.Option("-o", "--output", help="New folder for the checkpoint.")],
    backbone: Annotated[str, typer.Option(help="ast (the paper's network) or resnet (the baseline).")] = "ast",
    preset: Annotated[str, typer.Option(help="paper (AST base, 10-s clips) or tiny (CPU tests).")] = "paper",
    epochs: Annotated[int, typer.Option(help="Training epochs (the paper: 100).")] = 100,
    batch_size: Annotated[int, typer.Option(help="Clips per batch.")] = 16,
    lr: Annotated[float, typer.Option(help="Adam learning rate.")] = 1e-4,
    val_fraction: Annotated[float, typer.Option(help="Fraction of each genre's songs held out.")] = 0.2,
    seed: Annotated[int, typer.Option(help="Seed of the split and the initialisation.")] = 1234,
    pretrained: Annotated[
        Path | None, typer.Option(help="Local folder with pretrained AST weights (never downloaded).")
    ] = None,
    accelerator: Annotated[str, typer.Option(help="Lightning accelerator: auto, cpu, gpu.")] = "auto",
) -> None:
    """Train the genre network on songs cut into clips (split by song); prints accuracy per epoch."""
    import logging

    from choreocam.cli.genre import train

    logging.basicConfig(level=logging.INFO, format="%(message)s")
    typer.echo(train(data_dir, run_dir, backbone=backbone, preset=preset, epochs=epochs, batch_size=batch_size,
                     seed=seed, lr=lr, val_fraction=val_fraction, pretrained_dir=pretrained, accelerator=accelerator))


@genre_app.command("predict")
def genre_predict_cmd(
    song: Annotated[Path, typer.Argument(help="A song.")],
    checkpoint: Annotated[Path, typer.Option(help="A folder written by `choreocam genre train`.")],
) -> None:
    """Per-genre probabilities of a whole song (averaged over its clips), as JSON."""
    from choreocam.cli.genre import predict

    typer.echo(predict(song, checkpoint))


_KEEP_HELP = "A camera VMD whose keys are kept as they are (all of them, or the spans of --keep-range)."
_KEEP_RANGE_HELP = "A span of --keep to keep, e.g. 30-45s or 900-1350f (repeatable); the director fills the rest."
_SHOTS_HELP = "A shot list to direct from (shots.json written by film / camera generate, edited)."


@app.command("film")
def film_cmd(
    song: Annotated[Path, typer.Argument(help="The song: wav, flac, ogg, mp3 (m4a/aac with ffmpeg).")],
    output: Annotated[Path, typer.Option("-o", "--output", help="Folder for the outputs.")],
    dance: Annotated[
        Path | None, typer.Option("--dance", help="Dance VMD (default: a procedural dance on the song's beats).")
    ] = None,
    model: Annotated[
        Path | None, typer.Option("--model", help="PMX/PMD model (default: the built-in mannequin).")
    ] = None,
    music_offset: Annotated[
        float, typer.Option("--music-offset", help="Motion frame at which the song starts (WAVEFILE: 160).")
    ] = 0,
    camera: Annotated[str, typer.Option("--camera", help="classic (the director) or model (learned).")] = "classic",
    style: Annotated[str, typer.Option("--style", help="The director's style: animator (pooled from MMD animators' "
                                       "cameras), classic, or a profile JSON (camera profile/pool).")] = "animator",
    camera_checkpoint: Annotated[
        Path | None, typer.Option("--camera-checkpoint", help="With --camera model: a `train camera` run.")
    ] = None,
    steps: Annotated[int | None, typer.Option("--steps", help="Steps of the learned camera (default: the "
                                              "checkpoint's own: 50 DDIM steps, a distilled one fewer).")] = None,
    seed: Annotated[int, typer.Option("--seed", help="Seed of the dance and the camera.")] = 0,
    shots_per_minute: Annotated[
        float | None, typer.Option("--shots-per-minute", help="Cut rate (default about 17).")
    ] = None,
    intensity: Annotated[
        float | None, typer.Option("--intensity", help="Camera motion 0 (static) .. 1 (frequent, large moves).")
    ] = None,
    shot_mix: Annotated[
        str | None, typer.Option("--shot-mix", help="Relative weights, e.g. long=1,full=3,medium=2,closeup=1,face=0.")
    ] = None,
    size: Annotated[str, typer.Option("--size", help="Preview panel size (two panels side by side).")] = "640x360",
    render: Annotated[bool, typer.Option("--render/--no-render", help="Write preview.mp4 and storyboard.png.")] = True,
    force: Force = False,
    quiet: Annotated[bool, typer.Option("--quiet", help="No progress bars.")] = False,
    dance_model: Annotated[Path | None, typer.Option("--dance-model", help="Generate the dance with a "
                                                     "`train dance` run (EnchantDance or EDGE).")] = None,
    dancer: Annotated[str, typer.Option("--dancer", help="Without --dance/--dance-model: library (real AIST++ "
                                        "motion cut to the song) or procedural.")] = "library",
    library: Annotated[Path | None, typer.Option("--library", help="The library dancer's motion library (default: "
                                                 "the shipped AIST++ one; `dance library build`).")] = None,
    genre: Annotated[str, typer.Option("--genre", help="Library dancer: auto, any, an AIST++ code or "
                                       "name (PO/pop, BR/break, …); --dance-model: auto, none or a model "
                                       "genre.")] = "auto",
    genre_checkpoint: Annotated[Path | None, typer.Option("--genre-checkpoint", help="A `genre train` run (for "
                                                          "--genre auto).")] = None,
    dance_intensity: Annotated[float, typer.Option("--dance-intensity", help="Library dancer: 0 (calm) .. 1 "
                                                   "(energetic); 0.5 follows the song.")] = 0.5,
    keep: Annotated[Path | None, typer.Option("--keep", help=_KEEP_HELP)] = None,
    keep_range: Annotated[list[str] | None, typer.Option("--keep-range", help=_KEEP_RANGE_HELP)] = None,
    shots: Annotated[Path | None, typer.Option("--shots", help=_SHOTS_HELP)] = None,
    view: Annotated[bool, typer.Option("--view", help="Open the result in the browser player at the end "
                                       "(`choreocam view OUTPUT`).")] = False,
) -> None:
    """Film a dance to a song: camera.vmd, shots.json, dance.vmd/.bvh, model.pmx, preview.mp4, storyboard.png,
    report.json, viewer.json (the browser player's manifest: `choreocam view`)."""
    from choreocam.cli.film import film

    if dance_model is not None and dance is not None:
        raise typer.BadParameter("give --dance or --dance-model, not both", param_hint="--dance-model")
    typer.echo(film(song, output, dance=dance, model=model, music_offset=music_offset, camera=camera, seed=seed,
                    size=size, render=render, force=force, show_progress=not quiet,
                    shots_per_minute=shots_per_minute, intensity=intensity, shot_mix=shot_mix,
                    camera_checkpoint=camera_checkpoint, steps=steps, dancer=dancer, library=library, genre=genre,
                    genre_checkpoint=genre_checkpoint, dance_intensity=dance_intensity, dance_model=dance_model,
                    style=style, keep=keep, keep_range=keep_range, shots=shots))
    if view:
        _serve_view(output)


def _serve_view(folder: Path | None = None, *, port: int = 0, browser: bool = True, **files: object) -> None:
    from choreocam.pipelines.view import serve_viewer

    serve_viewer(folder, port=port, open_browser=browser, **files,  # type: ignore[arg-type]
                 announce=lambda line: typer.echo(line if not line.startswith("http") else
                                                  f"choreocam player at {line}  (Ctrl-C stops it)"))


@app.command("view")
def view_cmd(
    folder: Annotated[Path | None, typer.Argument(help="An output folder of `film` (its viewer.json), or a folder "
                                                  "of your files (one model, dance VMD, camera VMD, song).")] = None,
    model: Annotated[Path | None, typer.Option("--model", help="PMX/PMD model (default: the folder's, else the "
                                               "built-in mannequin).")] = None,
    motion: Annotated[Path | None, typer.Option("--motion", help="The dance VMD.")] = None,
    camera: Annotated[Path | None, typer.Option("--camera", help="The camera VMD.")] = None,
    music: Annotated[Path | None, typer.Option("--music", help="The song (wav, mp3, ogg, flac, m4a).")] = None,
    music_offset: Annotated[int | None, typer.Option("--music-offset", help="Motion frame at which the song "
                                                     "starts (default: the folder's viewer.json, else 0).")] = None,
    shots: Annotated[Path | None, typer.Option("--shots", help="A shots file for the strip under the seek bar.")]
    = None,
    port: Annotated[int, typer.Option("--port", help="Port on 127.0.0.1 (default: a free one).")] = 0,
    no_browser: Annotated[bool, typer.Option("--no-browser", help="Only print the address.")] = False,
) -> None:
    """Watch a result in the browser: an MMD player (babylon-mmd, with physics) of the model, dance, camera and
    song, with a seek bar, the shot strip and a free orbit view. Serves on 127.0.0.1 until Ctrl-C."""
    _serve_view(folder, port=port, browser=not no_browser, model=model, motion=motion, camera=camera, music=music,
                music_offset=music_offset, shots=shots)


@app.command("demo")
def demo_cmd(
    output: Annotated[Path, typer.Option("-o", "--output", help="Folder for the outputs.")],
    seconds: Annotated[float, typer.Option("--seconds", help="Length of the generated song.")] = 30.0,
    style: Annotated[str, typer.Option("--style", help="Song style: pop, edm, house, hiphop, funk, rock, ballad.")]
    = "pop",
    bpm: Annotated[float | None, typer.Option("--bpm", help="Tempo (default: drawn from the style).")] = None,
    seed: Annotated[int, typer.Option("--seed", help="Seed of the song, the dance and the camera.")] = 0,
    size: Annotated[str, typer.Option("--size", help="Preview panel size.")] = "640x360",
    render: Annotated[bool, typer.Option("--render/--no-render", help="Write preview.mp4 and storyboard.png.")] = True,
    force: Force = False,
    quiet: Annotated[bool, typer.Option("--quiet", help="No progress bars.")] = False,
    dancer: Annotated[str, typer.Option("--dancer", help="library (real AIST++ motion) or procedural.")]
    = "library",
    library: Annotated[Path | None, typer.Option("--library", help="The library dancer's motion library.")] = None,
) -> None:
    """No input at all: generate a song (song.wav), a dance to it and its camera, then film it (see `film`)."""
    from choreocam.cli.film import demo

    typer.echo(demo(output, seconds=seconds, style=style, bpm=bpm, seed=seed, size=size, render=render, force=force,
                    show_progress=not quiet, dancer=dancer, library=library))


@camera_app.command("profile")
def camera_profile_cmd(
    camera: Annotated[Path, typer.Argument(help="The camera VMD to measure.")],
    motion: Annotated[Path, typer.Option("--motion", help="The dance VMD it films.")],
    model: Annotated[Path | None, typer.Option("--model", help="PMX/PMD to play the dance on (default: the "
                                               "mannequin).")] = None,
    music: Annotated[Path | None, typer.Option("--music", help="The song (for cut timing on beats).")] = None,
    music_offset: Annotated[int, typer.Option("--music-offset", help="Motion frame at which the song starts.")] = 0,
    output: Annotated[Path | None, typer.Option("-o", "--output", help="Write the profile as JSON.")] = None,
    plot: Annotated[Path | None, typer.Option("--plot", help="Draw the shot timeline and distributions (PNG).")]
    = None,
    force: Force = False,
) -> None:
    """Measure a camera's style: shot lengths and sizes, angles, roll, view angle, zooms, moves, cut timing."""
    from choreocam.pipelines.camera_profile import profile_files

    typer.echo(profile_files(camera, motion, model=model, music=music, music_offset=music_offset, out=output,
                             plot=plot, force=force)[1])


@camera_app.command("pool")
def camera_pool_cmd(
    profiles: Annotated[list[Path], typer.Argument(help="Profiles (camera profile -o) to pool into one style.")],
    output: Annotated[Path, typer.Option("-o", "--output", help="The pooled profile (JSON).")],
    force: Force = False,
) -> None:
    """Pool camera profiles into one style profile (counts added)."""
    from choreocam.pipelines.camera_profile import pool_files

    typer.echo(pool_files(list(profiles), output, force=force))


@camera_app.command("distance")
def camera_distance_cmd(
    a: Annotated[Path, typer.Argument(help="A camera profile.")],
    b: Annotated[Path, typer.Argument(help="Another camera profile.")],
) -> None:
    """How far two camera styles are apart: per statistic (0..1) and in total."""
    from choreocam.pipelines.camera_profile import distance_files

    typer.echo(distance_files(a, b))


@camera_app.command("generate")
def camera_generate_cmd(
    music: Annotated[Path, typer.Option("--music", help="The song.")],
    motion: Annotated[Path, typer.Option("--motion", help="The dance VMD.")],
    output: Annotated[Path, typer.Option("-o", "--output", help="The camera .vmd to write.")],
    model: Annotated[
        Path | None, typer.Option("--model", help="PMX/PMD model the dance plays on (default: the mannequin).")
    ] = None,
    director: Annotated[str, typer.Option("--director", help="classic, or model (with --checkpoint).")] = "classic",
    style: Annotated[str, typer.Option("--style", help="The classic director's style: animator (pooled from MMD "
                                       "animators' cameras), classic, or a profile JSON.")] = "animator",
    checkpoint: Annotated[
        Path | None, typer.Option("--checkpoint", help="A run of `choreocam train camera`: the learned camera.")
    ] = None,
    steps: Annotated[int | None, typer.Option("--steps", help="Steps of the learned camera (default: the "
                                              "checkpoint's own: 50 DDIM steps, a distilled one fewer).")] = None,
    gw1: Annotated[float, typer.Option("--gw1", help="Guidance weight on the dance (learned camera).")] = 1.75,
    gw2: Annotated[float, typer.Option("--gw2", help="Guidance weight on the music (learned camera).")] = 1.0,
    music_offset: Annotated[
        float, typer.Option("--music-offset", help="Motion frame at which the song starts.")
    ] = 0,
    seed: Annotated[int, typer.Option("--seed", help="Seed of the director.")] = 0,
    shots_per_minute: Annotated[
        float | None, typer.Option("--shots-per-minute", help="Cut rate (default about 17).")
    ] = None,
    intensity: Annotated[
        float | None, typer.Option("--intensity", help="Camera motion 0 (static) .. 1 (frequent, large moves).")
    ] = None,
    shot_mix: Annotated[
        str | None, typer.Option("--shot-mix", help="Relative weights, e.g. long=1,full=3,medium=2,closeup=1,face=0.")
    ] = None,
    keep: Annotated[Path | None, typer.Option("--keep", help=_KEEP_HELP)] = None,
    keep_range: Annotated[list[str] | None, typer.Option("--keep-range", help=_KEEP_RANGE_HELP)] = None,
    shots: Annotated[Path | None, typer.Option("--shots", help=_SHOTS_HELP)] = None,
    force: Force = False,
    view: Annotated[bool, typer.Option("--view", help="Open the camera in the browser player at the end.")]
    = False,
) -> None:
    """Write a camera VMD for a dance and its song (the classical director: cuts on beats, solved framing), and
    its shot list beside it (NAME.shots.json)."""
    from choreocam.cli.film import camera_generate

    typer.echo(camera_generate(music, motion, output, model=model, director=director, music_offset=music_offset,
                               seed=seed, shots_per_minute=shots_per_minute, intensity=intensity, shot_mix=shot_mix,
                               checkpoint=checkpoint, steps=steps, gw1=gw1, gw2=gw2, force=force, style=style,
                               keep=keep, keep_range=keep_range, shots=shots))
    if view:
        listed = output.with_name(output.stem + ".shots.json")
        _serve_view(model=model, motion=motion, camera=output, music=music, music_offset=int(music_offset),
                    shots=listed if listed.is_file() else None)


@camera_app.command("regenerate")
def camera_regenerate_cmd(
    camera: Annotated[Path, typer.Argument(help="The camera VMD to change.")],
    start: Annotated[str, typer.Option("--from", help="Start of the span to direct anew (30s, 1:30).")],
    end: Annotated[str, typer.Option("--to", help="End of the span (exclusive).")],
    music: Annotated[Path, typer.Option("--music", help="The song.")],
    motion: Annotated[Path, typer.Option("--motion", help="The dance VMD.")],
    output: Annotated[Path, typer.Option("-o", "--output", help="The new camera .vmd (never the input).")],
    model: Annotated[
        Path | None, typer.Option("--model", help="PMX/PMD model the dance plays on (default: the mannequin).")
    ] = None,
    style: Annotated[str, typer.Option("--style", help="animator, classic, or a profile JSON.")] = "animator",
    music_offset: Annotated[
        float, typer.Option("--music-offset", help="Motion frame at which the song starts.")
    ] = 0,
    seed: Annotated[int, typer.Option("--seed", help="Seed of the new span.")] = 0,
    force: Force = False,
) -> None:
    """Direct one span of a camera anew; every key outside it stays as it was (cuts at the seams)."""
    from choreocam.cli.film import camera_regenerate

    typer.echo(camera_regenerate(camera, music, motion, output, start=start, end=end, model=model,
                                 music_offset=music_offset, seed=seed, style=style, force=force))


_VIEW_HELP = "shot (through the camera), overview (fixed camera, draws the shot frustum) or both side by side."


@app.command("render")
def render_cmd(
    motion: Annotated[Path, typer.Option("--motion", help="Dance VMD, or joint motion .npz (drawn as capsules).")],
    output: Annotated[Path, typer.Option("-o", "--output", help="The .mp4 to write.")],
    model: Annotated[
        Path | None, typer.Option("--model", help="PMX/PMD model (default: the built-in mannequin).")
    ] = None,
    camera: Annotated[Path | None, typer.Option("--camera", help="Camera VMD (default: the overview only).")] = None,
    music: Annotated[Path | None, typer.Option("--music", help="Song muxed in as AAC.")] = None,
    music_offset: Annotated[
        float, typer.Option("--music-offset", help="Motion frame at which the song starts (WAVEFILE: 160).")
    ] = 0.0,
    view: Annotated[str | None, typer.Option("--view", help=_VIEW_HELP)] = None,
    size: Annotated[str, typer.Option("--size", help="One view's size, WIDTHxHEIGHT.")] = "640x360",
    start: Annotated[float, typer.Option("--start", help="First second of the motion to show.")] = 0.0,
    duration: Annotated[float | None, typer.Option("--duration", help="Seconds to show (default: all).")] = None,
    style: Annotated[str, typer.Option("--style", help="mesh (the model) or skeleton (capsules on joints).")] = "mesh",
    msaa: Annotated[int, typer.Option("--msaa", help="Anti-aliasing samples (0: off, about twice as fast).")] = 4,
    quiet: Annotated[bool, typer.Option("--quiet", help="No progress bar.")] = False,
    force: Force = False,
) -> None:
    """Render a preview video of a dance through its camera, with the music: H.264 MP4 at the motion's fps."""
    from choreocam.cli.render import render

    typer.echo(render(motion, output, model=model, camera=camera, music=music, music_offset=music_offset, view=view,
                      size=size, start=start, duration=duration, style=style, samples=msaa,
                      show_progress=not quiet, force=force))


@app.command("storyboard")
def storyboard_cmd(
    motion: Annotated[Path, typer.Option("--motion", help="Dance VMD, or joint motion .npz.")],
    output: Annotated[Path, typer.Option("-o", "--output", help="The .png to write.")],
    camera: Annotated[
        Path | None, typer.Option("--camera", help="Camera VMD: one tile per shot (without: every 5 s).")
    ] = None,
    model: Annotated[
        Path | None, typer.Option("--model", help="PMX/PMD model (default: the built-in mannequin).")
    ] = None,
    view: Annotated[str | None, typer.Option("--view", help=_VIEW_HELP)] = None,
    size: Annotated[str, typer.Option("--size", help="One tile's size, WIDTHxHEIGHT.")] = "320x180",
    start: Annotated[float, typer.Option("--start", help="First second of the motion to show.")] = 0.0,
    duration: Annotated[float | None, typer.Option("--duration", help="Seconds to show (default: all).")] = None,
    style: Annotated[str, typer.Option("--style", help="mesh or skeleton.")] = "mesh",
    columns: Annotated[int, typer.Option("--columns", help="Tiles per row.")] = 4,
    force: Force = False,
) -> None:
    """A PNG contact sheet with the middle frame of every shot (between camera cuts), timestamped."""
    from choreocam.cli.render import storyboard

    typer.echo(storyboard(motion, output, model=model, camera=camera, view=view, size=size, start=start,
                          duration=duration, style=style, columns=columns, force=force))


@dcm_app.command("build")
def data_dcm_build_cmd(
    raw: Annotated[Path, typer.Option("--raw", help="The raw release: amc{i}/a{i}.wav, c{i}.vmd, m{i}.vmd.")],
    model: Annotated[Path, typer.Option("--model", help="The model the motions are played on (PMX/PMD).")],
    splits: Annotated[Path, typer.Option("--splits", help="Folder of train/validation/test.json, long2short.json, "
                                                           "music_categories.json (file_size.json optional).")],
    output: Annotated[Path, typer.Option("-o", "--output", help="The processed release to write.")],
    size_check: Annotated[bool, typer.Option("--size-check/--no-size-check", help="Compare with file_size.json.")]
    = True,
    workers: Annotated[int | None, typer.Option("--workers", help="Processes (default: all CPUs).")] = None,
    force: Annotated[bool, typer.Option("--force", help="Write into existing split folders.")] = False,
    quiet: Annotated[bool, typer.Option("--quiet", help="No progress bar.")] = False,
) -> None:
    """Build DCM's processed release (Train/Validation/Test) from the raw files, as the reference pipeline does."""
    from choreocam.cli.data import dcm_build
    from choreocam.cli.film import stage_progress

    with stage_progress(enabled=not quiet) as update:
        typer.echo(dcm_build(raw, model, splits, output, check_sizes=size_check, force=force, workers=workers,
                             progress=update))


@dcm_app.command("assemble")
def data_dcm_assemble_cmd(
    pieces: Annotated[list[Path], typer.Argument(help="Piece JSON files ({name, camera, dance(s), music, "
                                                      "music_offset, category, group}) or piece folders.")],
    output: Annotated[Path, typer.Option("-o", "--output", help="Folder for raw/, splits/, folds/, pieces.json.")],
    force: Annotated[bool, typer.Option("--force", help="Write into a non-empty folder.")] = False,
) -> None:
    """Turn your own (dance VMDs, camera VMD, optional song + offset) into DCM's raw layout, an all-train split
    and leave-one-out folds (pieces without a song train with the music condition dropped)."""
    from choreocam.pipelines.dcm_assemble import assemble_files

    typer.echo(assemble_files(list(pieces), output, force=force))


@data_app.command("synth")
def data_synth_cmd(
    layout: Annotated[str, typer.Option("--layout", help="dcm, aistpp or choreospectrum.")],
    output: Annotated[Path, typer.Option("-o", "--output", help="The dataset folder to write.")],
    minutes: Annotated[float | None, typer.Option("--minutes", help="Minutes of music (default: the preset's).")]
    = None,
    preset: Annotated[str, typer.Option("--preset", help="tiny (seconds, for tests) or small.")] = "small",
    seed: Annotated[int, typer.Option("--seed", help="The same seed gives the same dataset.")] = 0,
    force: Annotated[bool, typer.Option("--force", help="Write into a non-empty folder.")] = False,
    quiet: Annotated[bool, typer.Option("--quiet", help="No progress bar.")] = False,
) -> None:
    """Generate a paired music-dance(-camera) dataset in a real dataset's layout (songs, dances, cameras)."""
    from choreocam.cli.data import synth
    from choreocam.cli.film import stage_progress

    with stage_progress(enabled=not quiet and layout == "dcm") as update:
        typer.echo(synth(layout, output, minutes=minutes, preset=preset, seed=seed, force=force, progress=update))


@data_app.command("standin-music")
def data_standin_music_cmd(
    folder: Annotated[Path, typer.Argument(help="The AIST++ folder (motions/, splits/).")],
    output: Annotated[Path, typer.Option("-o", "--output", help="The music folder to write, e.g. a copy of the "
                                         "AIST++ folder's music/.")],
    seed: Annotated[int, typer.Option("--seed", help="The same seed gives the same songs.")] = 0,
    force: Annotated[bool, typer.Option("--force", help="Replace existing wavs of the same names.")] = False,
    quiet: Annotated[bool, typer.Option("--quiet", help="No progress bar.")] = False,
) -> None:
    """Write procedural stand-in songs for AIST++ motions without their music: one per sequence, at its song's
    tempo, in its genre's style, beats on the motion's beats (labelled stand-in in standin.json)."""
    from choreocam.cli.data import standin_music
    from choreocam.cli.film import stage_progress

    with stage_progress(enabled=not quiet) as update:
        typer.echo(standin_music(folder, output, seed=seed, force=force, progress=update))


@data_app.command("check")
def data_check_cmd(
    folder: Annotated[Path, typer.Argument(help="The dataset folder.")],
    layout: Annotated[str, typer.Option("--layout", help="dcm, dcm-raw, aistpp or choreospectrum.")],
    as_json: Annotated[bool, typer.Option("--json", help="The report as JSON.")] = False,
) -> int:
    """Check a dataset folder without training on it: counts, durations, every problem named; exit 0 if usable."""
    from choreocam.cli.data import check

    text, code = check(folder, layout, as_json=as_json)
    typer.echo(text)
    return code


@eval_app.command("camera")
def eval_camera_cmd(
    gt: Annotated[Path, typer.Option("--gt", help="The DCM test folder (or the release root).")],
    pred: Annotated[
        list[Path] | None, typer.Option("--pred", help="Results: DanceCamera3D JSON or choreocam camera VMDs, per "
                                                        "piece; repeat for several seeds (mean ± std).")
    ] = None,
    run: Annotated[
        list[str] | None, typer.Option("--run", help="WEIGHT=FOLDER, repeated: the quality/diversity/fidelity "
                                                      "trade-off over guidance weights (Figure 7).")
    ] = None,
    output: Annotated[Path | None, typer.Option("-o", "--output", help="Folder for metrics.json/.md and plots.")]
    = None,
    vmd_mode: Annotated[str, typer.Option("--vmd-mode", help="Replay VMD results like the dataset (dcm) or MMD.")]
    = "dcm",
    plots: Annotated[bool, typer.Option("--plots/--no-plots", help="Write the plots.")] = True,
    checkpoint: Annotated[Path | None, typer.Option("--checkpoint", help="A run of `choreocam train camera`: "
                                                    "generate every piece of the --gt split, then score.")] = None,
    steps: Annotated[int | None, typer.Option("--steps", help="Sampling steps with --checkpoint (default: the "
                                              "checkpoint's own: 50, a distilled one fewer).")] = None,
    seed: Annotated[int, typer.Option("--seed", help="Sampling seed (with --checkpoint).")] = 0,
    force: Force = False,
) -> None:
    """DanceCamera3D's metrics (FID_k, FID_s, Dist_k, Dist_s, DMR, LCD, plus extras), GT row first."""
    from choreocam.cli.evaluate import eval_camera

    typer.echo(eval_camera(list(pred or []), gt, out=output, runs=list(run or []), vmd_mode=vmd_mode, plots=plots,
                           checkpoint=checkpoint, steps=steps, seed=seed, force=force))


@eval_app.command("dance")
def eval_dance_cmd(
    gt: Annotated[Path, typer.Option("--gt", help="The AIST++ annotation folder (motions/, splits/).")],
    pred: Annotated[
        list[Path] | None, typer.Option("--pred", help="Results: EDGE .pkl (full_pose), Bailando .npy "
                                                        "(pred_position) or .npz joints; repeat for seeds.")
    ] = None,
    protocol: Annotated[str, typer.Option("--protocol", help="bailando, edge or enchantdance.")] = "bailando",
    music: Annotated[Path | None, typer.Option("--music", help="Folder of the AIST++ music (for BAS).")] = None,
    beats: Annotated[str, typer.Option("--beats", help="Music beats: bailando438 features or the tracker.")]
    = "bailando438",
    output: Annotated[Path | None, typer.Option("-o", "--output", help="Folder for metrics.json/.md and plots.")]
    = None,
    plots: Annotated[bool, typer.Option("--plots/--no-plots", help="Write the plots.")] = True,
    force: Force = False,
) -> None:
    """Dance metrics (FID_k, FID_g, Div_k, Div_g, BAS, PFC, plus extras) under a named protocol."""
    from choreocam.cli.evaluate import eval_dance

    typer.echo(eval_dance(list(pred or []), gt, protocol=protocol, out=output, music=music, beats=beats,
                          plots=plots, force=force))


@train_app.command("camera")
def train_camera_cmd(
    output: Annotated[Path, typer.Option("-o", "--output", help="Run folder (checkpoints, logs).")],
    data: Annotated[Path | None, typer.Option("--data", help="The DCM release (Train/, Validation/).")] = None,
    preset: Annotated[str, typer.Option("--preset", help="paper (the reference size), tiny (CPU tests), lstm or "
                                        "fact-ar (the paper's baselines; lstm-tiny, fact-ar-tiny).")] = "paper",
    music_features: Annotated[str, typer.Option("--music-features", help="fact35, bailando438 or jukebox.")]
    = "fact35",
    devices: Annotated[int, typer.Option("--devices", help="Devices (GPUs, or CPU processes); DDP when > 1.")] = 1,
    precision: Annotated[str, typer.Option("--precision", help="32, bf16 or 16 (mixed).")] = "32",
    max_steps: Annotated[int | None, typer.Option("--max-steps", help="Stop after this many steps in all.")] = None,
    max_minutes: Annotated[float | None, typer.Option("--max-minutes", help="Stop after this many minutes.")]
    = None,
    batch_size: Annotated[int, typer.Option("--batch-size", help="Windows per device and step.")] = 128,
    resume: Annotated[bool, typer.Option("--resume", help="Continue the run in --output from its last checkpoint.")]
    = False,
    dry_run: Annotated[bool, typer.Option("--dry-run", help="Print parameters and FLOPs per window, then exit.")]
    = False,
    seed: Annotated[int, typer.Option("--seed", help="Seed of the initialisation, data order and noise.")] = 0,
    preview: Annotated[bool, typer.Option("--preview/--no-preview", help="At every checkpoint, film the first "
                                          "validation piece (previews/step-N/camera.vmd, storyboard.png).")] = True,
) -> None:
    """Train DanceCamera3D's camera diffusion model (Adan, EMA, losses of the paper) on a DCM release."""
    from choreocam.cli.train import train_camera

    if data is None and not dry_run:
        raise typer.BadParameter("--data is required unless --dry-run", param_hint="--data")
    typer.echo(train_camera(data, output, preset=preset, music_features=music_features, devices=devices,
                            precision=precision, max_steps=max_steps, max_minutes=max_minutes,
                            batch_size=batch_size, resume=resume, dry_run=dry_run, seed=seed, preview=preview))


@train_app.command("camera-distill")
def train_camera_distill_cmd(
    teacher: Annotated[Path, typer.Option("--teacher", help="The `train camera` run to distil.")],
    data: Annotated[Path, typer.Option("--data", help="The DCM release it was trained on (Train/, Validation/).")],
    output: Annotated[Path, typer.Option("-o", "--output", help="Run folder of the student.")],
    steps: Annotated[int, typer.Option("--steps", help="The student's sampling steps (its default).")] = 4,
    solver_steps: Annotated[int, typer.Option("--solver-steps", help="The teacher's DDIM solver grid.")] = 50,
    devices: Annotated[int, typer.Option("--devices", help="Devices (GPUs, or CPU processes); DDP when > 1.")] = 1,
    precision: Annotated[str, typer.Option("--precision", help="32, bf16 or 16 (mixed).")] = "32",
    max_steps: Annotated[int | None, typer.Option("--max-steps", help="Stop after this many steps in all.")] = None,
    max_minutes: Annotated[float | None, typer.Option("--max-minutes", help="Stop after this many minutes.")]
    = None,
    batch_size: Annotated[int, typer.Option("--batch-size", help="Windows per device and step.")] = 64,
    resume: Annotated[bool, typer.Option("--resume", help="Continue the run in --output.")] = False,
    seed: Annotated[int, typer.Option("--seed", help="Seed of the data order and noise.")] = 0,
    teacher_weights: Annotated[str, typer.Option("--teacher-weights", help="ema (what the teacher samples with) or "
                                                 "raw (a short run whose EMA lags).")] = "ema",
) -> None:
    """Distil a camera run into a few-step student that takes the guidance weights as input (one forward per
    step instead of three): guided consistency distillation (LCM)."""
    from choreocam.cli.train import train_camera_distill

    typer.echo(train_camera_distill(teacher, data, output, steps=steps, solver_steps=solver_steps, devices=devices,
                                    precision=precision, max_steps=max_steps, max_minutes=max_minutes,
                                    batch_size=batch_size, resume=resume, seed=seed,
                                    teacher_weights=teacher_weights))


@train_app.command("dance-distill")
def train_dance_distill_cmd(
    teacher: Annotated[Path, typer.Option("--teacher", help="The `train dance` run to distil (latent or EDGE).")],
    output: Annotated[Path, typer.Option("-o", "--output", help="Run folder of the student.")],
    data: Annotated[Path | None, typer.Option("--data", help="The dataset (default: the one the teacher was "
                                              "trained on).")] = None,
    steps: Annotated[int, typer.Option("--steps", help="The student's sampling steps (its default).")] = 4,
    solver_steps: Annotated[int, typer.Option("--solver-steps", help="The teacher's DDIM solver grid.")] = 50,
    devices: Annotated[int, typer.Option("--devices", help="Devices (GPUs, or CPU processes); DDP when > 1.")] = 1,
    precision: Annotated[str, typer.Option("--precision", help="32, bf16 or 16 (mixed).")] = "32",
    max_steps: Annotated[int | None, typer.Option("--max-steps", help="Stop after this many steps in all.")] = None,
    max_minutes: Annotated[float | None, typer.Option("--max-minutes", help="Stop after this many minutes.")]
    = None,
    batch_size: Annotated[int, typer.Option("--batch-size", help="Windows per device and step.")] = 64,
    lr: Annotated[float | None, typer.Option("--lr", help="Learning rate (default: the teacher's recipe).")] = None,
    resume: Annotated[bool, typer.Option("--resume", help="Continue the run in --output.")] = False,
    seed: Annotated[int, typer.Option("--seed", help="Seed of the data order and noise.")] = 0,
    teacher_weights: Annotated[str, typer.Option("--teacher-weights", help="ema (what the teacher samples with) or "
                                                 "raw (a short run whose EMA lags).")] = "ema",
    velocity_weight: Annotated[float | None, typer.Option("--velocity-weight", help="EDGE: weight of the frame "
                                                          "differences' match (default 1; the latent model: 0).")]
    = None,
) -> None:
    """Distil a dance run (EnchantDance's latent model or EDGE) into a few-step student that takes the guidance
    weight as input (one forward per step instead of two): guided consistency distillation (LCM)."""
    from choreocam.training.dance_distill import distill_dance

    typer.echo(distill_dance(teacher, output, data=data, solver_steps=solver_steps, sample_steps=steps,
                             devices=devices, precision=precision, max_steps=max_steps, max_minutes=max_minutes,
                             batch_size=batch_size, resume=resume, seed=seed, lr=lr,
                             teacher_weights=teacher_weights, velocity_weight=velocity_weight))


def _train_dance(stage, output, data, layout, preset, music_features, devices, precision, max_steps, max_minutes,  # noqa: ANN001, ANN202, PLR0913
                 batch_size, resume, dry_run, seed, latent_tokens=None, latent_layout=None, prediction=None, lr=None):
    from choreocam.training.dance_run import train_dance

    if data is None and not dry_run:
        raise typer.BadParameter("--data is required unless --dry-run", param_hint="--data")
    typer.echo(train_dance(stage, data, output, layout=layout, preset=preset, music_features=music_features,
                           devices=devices, precision=precision, max_steps=max_steps, max_minutes=max_minutes,
                           batch_size=batch_size, resume=resume, dry_run=dry_run, seed=seed,
                           latent_tokens=latent_tokens, latent_layout=latent_layout, prediction=prediction, lr=lr))


def _dance_train_command(stage: str, doc: str, default_preset: str):  # noqa: ANN202
    def command(
        output: Annotated[Path, typer.Option("-o", "--output", help="Run folder (vae/, diffusion/ or edge/).")],
        data: Annotated[Path | None, typer.Option("--data", help="Dataset folder.")] = None,
        layout: Annotated[str, typer.Option("--layout", help="aistpp, choreospectrum or synthetic.")] = "aistpp",
        preset: Annotated[str, typer.Option("--preset", help="paper, tiny, edge (or edge-tiny).")] = default_preset,
        music_features: Annotated[str, typer.Option("--music-features", help="fact35, bailando438 or jukebox.")]
        = "fact35",
        devices: Annotated[int, typer.Option("--devices", help="Devices; DDP when > 1.")] = 1,
        precision: Annotated[str, typer.Option("--precision", help="32, bf16 or 16 (mixed).")] = "32",
        max_steps: Annotated[int | None, typer.Option("--max-steps", help="Steps per stage.")] = None,
        max_minutes: Annotated[float | None, typer.Option("--max-minutes", help="Minutes in all.")] = None,
        batch_size: Annotated[int, typer.Option("--batch-size", help="Windows per device and step.")] = 64,
        resume: Annotated[bool, typer.Option("--resume", help="Continue the stage in --output.")] = False,
        dry_run: Annotated[bool, typer.Option("--dry-run", help="Print parameters and FLOPs per window.")] = False,
        seed: Annotated[int, typer.Option("--seed", help="Seed of the initialisation, data order and noise.")] = 0,
        latent_tokens: Annotated[int | None, typer.Option(
            "--latent-tokens", help="Dance VAE latent tokens (default: the preset's, 1).")] = None,
        latent_layout: Annotated[str | None, typer.Option(
            "--latent-layout", help="global (the paper's) or local (token k encodes the k-th segment of "
                                    "the window).")] = None,
        prediction: Annotated[str | None, typer.Option(
            "--prediction", help="What the latent denoiser predicts: eps (the paper's, default), v or x0 (the "
                                 "diffusion stage only).")] = None,
        lr: Annotated[float | None, typer.Option(
            "--lr", help="Learning rate of every stage (default: the recipe's, 1e-4 EnchantDance, 2e-4 EDGE).")]
        = None,
    ) -> None:
        _train_dance(stage, output, data, layout, preset, music_features, devices, precision, max_steps,
                     max_minutes, batch_size, resume, dry_run, seed, latent_tokens, latent_layout, prediction, lr)

    command.__doc__ = doc
    return command


train_app.command("dance-vae")(_dance_train_command(
    "dance-vae", "Train EnchantDance's Dance VAE (RUN/vae).", "paper"))
train_app.command("dance")(_dance_train_command(
    "dance", "Train the dance generator: latent diffusion on RUN/vae (both stages on an empty RUN), or EDGE.",
    "paper"))


@dance_app.command("generate")
def dance_generate_cmd(
    output: Annotated[Path, typer.Option("-o", "--output", help="dance.vmd, dance.bvh or dance.npz.")],
    music: Annotated[Path, typer.Option("--music", help="The song.")],
    checkpoint: Annotated[Path | None, typer.Option("--checkpoint", help="A `train dance` run folder (default: "
                                                    "the --dancer).")] = None,
    dancer: Annotated[str, typer.Option("--dancer", help="Without --checkpoint: library (real AIST++ motion cut to "
                                        "the song) or procedural.")] = "library",
    library: Annotated[Path | None, typer.Option("--library", help="The library dancer's motion library (default: "
                                                 "the shipped AIST++ one).")] = None,
    genre: Annotated[str, typer.Option("--genre", help="Library dancer: auto, any, an AIST++ code or "
                                       "name (PO/pop, BR/break, …); --checkpoint: auto, none, pop, ballet, "
                                       "latin or house.")] = "auto",
    intensity: Annotated[float, typer.Option("--intensity", help="Library dancer: 0 (calm) .. 1 (energetic).")]
    = 0.5,
    genre_checkpoint: Annotated[Path | None, typer.Option("--genre-checkpoint", help="A `genre train` run.")]
    = None,
    seconds: Annotated[float | None, typer.Option("--seconds", help="Only the first S seconds.")] = None,
    seed: Annotated[int, typer.Option("--seed", help="Seed of the sampling.")] = 0,
    steps: Annotated[int | None, typer.Option("--steps", help="Sampling steps (default: the checkpoint's own: 50 "
                                              "DDIM steps, a distilled one fewer).")] = None,
    guidance: Annotated[float | None, typer.Option("--guidance", help="Guidance weight (default per model).")]
    = None,
    model: Annotated[Path | None, typer.Option("--model", help="PMX/PMD to retarget a .vmd onto.")] = None,
    legs: Annotated[str, typer.Option("--legs", help="planted (FK legs, ankles on the dance's ankles: no foot "
                                      "sliding), fk or ik (.vmd).")] = "planted",
    force: Force = False,
    view: Annotated[bool, typer.Option("--view", help="Open a .vmd output in the browser player at the end.")]
    = False,
) -> None:
    """Generate a dance for a whole song and write it as VMD (MMD), BVH (SMPL skeleton) or AMASS npz."""
    from choreocam.training.dance_run import dance_generate

    if view and output.suffix.lower() != ".vmd":  # refused before any work
        raise typer.BadParameter("--view plays a .vmd output", param_hint="--view")
    typer.echo(dance_generate(music, checkpoint, output, genre=genre, genre_checkpoint=genre_checkpoint,
                              seconds=seconds, seed=seed, steps=steps, guidance=guidance, model=model, legs=legs,
                              force=force, dancer=dancer, library=library, intensity=intensity))
    if view:
        _serve_view(model=model, motion=output, music=music)


@library_app.command("build")
def dance_library_build_cmd(
    source: Annotated[Path, typer.Argument(help="An AIST++ folder (motions/, splits/) or a folder of AMASS-layout "
                                           ".npz motions.")],
    output: Annotated[Path, typer.Option("-o", "--output", help="The library, a .safetensors file.")],
    split: Annotated[str, typer.Option("--split", help="AIST++: train (default), val, test or all.")] = "train",
    samples_per_beat: Annotated[int, typer.Option("--samples-per-beat", help="Beat resolution.")] = 8,
    neighbours: Annotated[int, typer.Option("--neighbours", help="Transitions kept per bar.")] = 12,
    genre: Annotated[str, typer.Option("--genre", help=".npz folders: the genre code of every file.")] = "user",
    bpm: Annotated[float | None, typer.Option("--bpm", help=".npz folders: their tempo (default: estimated from "
                                              "the motion).")] = None,
    force: Force = False,
) -> None:
    """Build a motion library for the library dancer (cut at motion beats, 4-beat bars, transition graph)."""
    from choreocam.pipelines.motion_library import build_motion_library

    typer.echo(build_motion_library(source, output, split=split, samples_per_beat=samples_per_beat,
                                    neighbours=neighbours, genre=genre, bpm=bpm, force=force).summary())


@library_app.command("info")
def dance_library_info_cmd(
    library: Annotated[Path | None, typer.Argument(help="A library file (default: the shipped one).")] = None,
) -> None:
    """What a motion library holds: sources, genres, bars, tempi, licence."""
    from choreocam.pipelines.motion_library import library_info

    typer.echo(library_info(library))


def _one_line(message: str) -> str:
    return " ".join(str(message).split())


def _show_warning(message, category, filename, lineno, file=None, line=None) -> None:  # noqa: ANN001
    print(f"choreocam: warning: {_one_line(str(message))}", file=sys.stderr)


class _Terminated(BaseException):
    """Raised in the main thread on SIGTERM, so that cleanup (temporary files, staging folders) runs."""


def _on_sigterm(signum, frame) -> None:  # noqa: ANN001
    raise _Terminated


def _redeliver_lost_signals(hook_args) -> None:  # noqa: ANN001 - sys.UnraisableHookArgs
    """``sys.unraisablehook``: a Ctrl-C or SIGTERM that arrived inside a C callback (numba's compiler calls back
    into Python) is swallowed there as an "ignored" exception; deliver the signal again a moment later, outside
    the callback, instead of printing a traceback and running on."""
    import signal
    import threading

    if hook_args.exc_type in (_Terminated, KeyboardInterrupt):
        sig = signal.SIGTERM if hook_args.exc_type is _Terminated else signal.SIGINT
        threading.Timer(0.01, os.kill, args=(os.getpid(), sig)).start()
        return
    sys.__unraisablehook__(hook_args)


def _os_error_line(exc: OSError) -> str:
    where = exc.filename if getattr(exc, "filename", None) else None
    why = exc.strerror or str(exc) or type(exc).__name__
    return f"{where}: {why}" if where else why


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit code (0 ok, 2 bad input or usage, 130 interrupted, 143 terminated).

    Every failure is one line on stderr: choreocam's own errors, a system error (``OSError``: the file and the
    system's reason), running out of memory; Ctrl-C prints ``interrupted``, SIGTERM ``terminated``.
    """
    import signal

    args = list(sys.argv[1:] if argv is None else argv)
    old_show = warnings.showwarning
    warnings.showwarning = _show_warning
    old_term = None
    old_unraisable = sys.unraisablehook
    if _in_main_thread():
        old_term = signal.signal(signal.SIGTERM, _on_sigterm)
        sys.unraisablehook = _redeliver_lost_signals
    try:
        result = app(args=args, prog_name="choreocam", standalone_mode=False)
        if result == 130:  # typer turns Ctrl-C during a command into a silent exit code 130
            print("choreocam: interrupted", file=sys.stderr)
        return int(result) if isinstance(result, int) else 0
    except ChoreocamError as exc:
        print(f"choreocam: error: {_one_line(str(exc))}", file=sys.stderr)
        return 2
    except typer.Exit as exc:
        return int(exc.exit_code)
    except typer.TyperException as exc:  # usage errors: unknown command, missing argument, bad option
        if type(exc).__name__ == "NoArgsIsHelpError":
            return 2  # the help text was already printed
        message = exc.format_message() if hasattr(exc, "format_message") else str(exc)
        print(f"choreocam: error: {_one_line(message)} (see choreocam --help)", file=sys.stderr)
        return 2
    except (typer.Abort, KeyboardInterrupt):
        print("choreocam: interrupted", file=sys.stderr)
        return 130
    except _Terminated:
        print("choreocam: terminated", file=sys.stderr)
        if argv is None:  # the program itself: stop now, as an interrupted native extension may not shut down
            sys.stdout.flush()
            sys.stderr.flush()
            os._exit(143)
        return 143
    except MemoryError:
        print("choreocam: error: out of memory (try a shorter input, a smaller --size or fewer frames)",
              file=sys.stderr)
        return 2
    except OSError as exc:
        print(f"choreocam: error: {_one_line(_os_error_line(exc))}", file=sys.stderr)
        return 2
    finally:
        warnings.showwarning = old_show
        sys.unraisablehook = old_unraisable
        if old_term is not None:
            signal.signal(signal.SIGTERM, old_term)


def _in_main_thread() -> bool:
    """Whether this is the main thread (signal handlers can only be set there)."""
    import threading

    return threading.current_thread() is threading.main_thread()


if __name__ == "__main__":
    sys.exit(main())
