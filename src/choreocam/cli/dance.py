"""``choreocam film --dance-model``: a dance generated for the song by a ``train dance`` run, then filmed.

The generation is :func:`choreocam.training.dance_run.generate_song_dance`; the filming is
:func:`choreocam.cli.film.film`, with the same options as a plain ``film``.
"""

from __future__ import annotations

import tempfile
from pathlib import Path
from typing import Any

from choreocam.core.errors import UsageError

__all__ = ["film_dance_model"]


def film_dance_model(song: Path, out_dir: Path, *, dance_model: Path, genre: str = "auto",
                     genre_checkpoint: Path | None = None, dance_steps: int = 50, legs: str = "planted",
                     model: Path | None = None, music_offset: float = 0, seed: int = 0, show_progress: bool = True,
                     **film_options: Any) -> str:
    """``choreocam film SONG --dance-model RUN``: generate the dance, retarget it (onto ``model`` or the mannequin)
    and film it with :func:`choreocam.cli.film.film` (``film_options``: its other keywords).

    The dance starts with the song, i.e. at motion frame ``music_offset``; before that it holds its first pose.
    """
    from choreocam.cli.film import film
    from choreocam.convert.smpl_retarget import smpl_to_vmd
    from choreocam.formats.vmd import write_vmd
    from choreocam.training.dance_run import describe_dance, generate_song_dance

    if "dance" in film_options:
        raise UsageError("give --dance or --dance-model, not both")
    if music_offset != int(music_offset) or music_offset < 0:
        raise UsageError(f"--music-offset must be a whole number of frames >= 0, got {music_offset!r}")
    from choreocam.pipelines.film import check_film_outputs

    check_film_outputs(out_dir, model_given=model is not None, render=film_options.get("render", True),
                       force=film_options.get("force", False), inputs=[song, model])
    mmd_model = None
    if model is not None:
        from choreocam.formats.model import read_model

        mmd_model = read_model(model)
    dance, loaded = generate_song_dance(Path(song), Path(dance_model), genre=genre, genre_checkpoint=genre_checkpoint,
                                        seconds=None, seed=seed, steps=dance_steps, guidance=None)
    motion = smpl_to_vmd(dance, fps=dance.fps, model=mmd_model, legs=legs)  # type: ignore[arg-type]
    motion.bones["frame"] += int(music_offset)
    with tempfile.TemporaryDirectory(prefix="choreocam-dance-") as tmp:
        path = Path(tmp) / "dance.vmd"
        write_vmd(motion, path)
        text = film(Path(song), Path(out_dir), dance=path, model=model, music_offset=music_offset, seed=seed,
                    show_progress=show_progress, **film_options)
    return "generated " + describe_dance(dance, loaded, dance_steps, seed) + "\n" + text
