"""``choreocam render`` and ``choreocam storyboard``: preview videos and contact sheets from files.

Plain functions that return the text to print; the wiring lives in :mod:`choreocam.cli.main`.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

from choreocam.core.errors import UsageError
from choreocam.core.limits import MAX_VMD_FRAME
from choreocam.core.paths import require_file

__all__ = ["progress_bar", "render", "storyboard"]


@contextmanager
def progress_bar(description: str, *, enabled: bool = True) -> Iterator[Callable[[int, int], None]]:
    """A rich progress bar on stderr, yielded as a ``(done, total)`` callback (a no-op when disabled)."""
    if not enabled:
        yield lambda done, total: None
        return
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

    with Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TimeRemainingColumn(),
                  console=Console(stderr=True), transient=True) as bar:
        task = bar.add_task(description, total=None)

        def update(done: int, total: int) -> None:
            bar.update(task, completed=done, total=total)

        yield update


def _music(music: Path | None, offset_frames: float, fps: float):  # noqa: ANN202 - AudioTrack
    from choreocam.render.video import AudioTrack

    if not math.isfinite(offset_frames) or abs(offset_frames) > MAX_VMD_FRAME:
        raise UsageError(f"--music-offset must be a number of frames within ±{MAX_VMD_FRAME} (10 hours), got "
                         f"{offset_frames!r}")
    if music is None:
        if offset_frames:
            raise UsageError("--music-offset needs --music")
        return None
    return AudioTrack(Path(music), offset=offset_frames / fps)


def _options(size: str, view: str | None, start: float, duration: float | None, style: str,  # noqa: ANN202
             samples: int = 4):
    from choreocam.render.preview import RenderOptions, parse_size

    if samples not in (0, 1, 2, 4, 8, 16):
        raise UsageError(f"--msaa must be 0, 2, 4, 8 or 16 samples, got {samples}")
    width, height = parse_size(size)
    return RenderOptions(width=width, height=height, view=view, start=start, duration=duration, style=style,
                         samples=samples)


def render(
    motion: Path,
    output: Path,
    *,
    model: Path | None = None,
    camera: Path | None = None,
    music: Path | None = None,
    music_offset: float = 0.0,
    view: str | None = None,
    size: str = "640x360",
    start: float = 0.0,
    duration: float | None = None,
    style: str = "mesh",
    samples: int = 4,
    show_progress: bool = True,
    force: bool = False,
) -> str:
    """Render a preview MP4; returns the summary line."""
    from choreocam.core.paths import check_output
    from choreocam.render.preview import load_camera, load_dancer, render_preview

    options = _options(size, view, start, duration, style, samples)
    if output.suffix.lower() != ".mp4":
        raise UsageError(f"{output}: the output must be an .mp4 file")
    inputs = tuple(p for p in (motion, model, camera, music) if p is not None)
    check_output(output, force=force, inputs=inputs)
    for p in inputs:
        require_file(p, what="input")
    if music is not None:
        from choreocam.audio.io import load_audio

        load_audio(music, sr=None, duration=0.1)  # an unreadable song is named now, not at mux time
    track = _music(music, music_offset, 30.0)  # the offset's bounds; the track is made again at the motion's fps
    dancer = load_dancer(motion, model=model, style=style, start=options.start, duration=options.duration)
    shot = load_camera(camera, fps=dancer.fps) if camera is not None else None
    track = _music(music, music_offset, dancer.fps)
    with progress_bar(f"rendering {output.name}", enabled=show_progress) as update:
        result = render_preview(dancer, output, shot=shot, music=track, options=options, progress=update,
                                inputs=inputs)
    audio = f", music from {music.name}" if music is not None else ""
    return (f"wrote {result.path}: {result.n_frames} frames ({result.n_frames / result.fps:.2f} s at "
            f"{result.fps:g} fps), {result.width}x{result.height}{audio}; {result.render_fps:.1f} frames/s")


def storyboard(
    motion: Path,
    output: Path,
    *,
    model: Path | None = None,
    camera: Path | None = None,
    view: str | None = None,
    size: str = "320x180",
    start: float = 0.0,
    duration: float | None = None,
    style: str = "mesh",
    columns: int = 4,
    force: bool = False,
) -> str:
    """Write a storyboard PNG; returns the summary line."""
    from choreocam.core.paths import check_output
    from choreocam.render.preview import load_camera, load_dancer, render_storyboard

    options = _options(size, view, start, duration, style)
    if output.suffix.lower() != ".png":
        raise UsageError(f"{output}: the storyboard must be a .png file")
    inputs = tuple(p for p in (motion, model, camera) if p is not None)
    check_output(output, force=force, inputs=inputs)
    for p in inputs:
        require_file(p, what="input")
    dancer = load_dancer(motion, model=model, style=style, start=options.start, duration=options.duration)
    shot = load_camera(camera, fps=dancer.fps) if camera is not None else None
    result = render_storyboard(dancer, output, shot=shot, options=options, columns=columns, inputs=inputs)
    what = "shots" if camera is not None else "frames"
    more = f" (of {result.n_shots})" if result.n_shots > len(result.shots) else ""
    return f"wrote {result.path}: {len(result.shots)} {what}{more}"
