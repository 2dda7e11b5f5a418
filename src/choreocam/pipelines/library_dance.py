"""The library dancer on a song: beats, downbeats and phrases from :mod:`choreocam.audio`, then
:func:`choreocam.synth.library_dancer.library_dance` on the shipped library (or a user's).

:func:`song_library_dance` is what ``choreocam dance generate`` does without ``--checkpoint`` and what
``choreocam film`` dances by default; :func:`library_genre` turns ``--genre`` (a genre code, ``auto`` or ``any``,
or the genre network's probabilities) into the library genre to play.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from choreocam.core.errors import ConfigError, UsageError
from choreocam.core.paths import PathLike, require_file
from choreocam.synth.library_dancer import LibraryDance, LibraryDancerOptions, library_dance
from choreocam.synth.motion_library import MotionLibrary, load_bundled_library

__all__ = [
    "DANCERS",
    "GENRE_NETWORK_TO_AISTPP",
    "SongBeats",
    "describe_library_dance",
    "library_genre",
    "song_beats",
    "song_library_dance",
]

#: ``--dancer`` choices: the motion-library dancer (default) or the procedural one.
DANCERS = ("library", "procedural")
#: The genre network's genres → the AIST++ genre the library dancer plays (latin has no AIST++ counterpart).
GENRE_NETWORK_TO_AISTPP: Mapping[str, str | None] = {"pop": "PO", "ballet": "JB", "house": "HO", "latin": None}


@dataclass(frozen=True, eq=False)
class SongBeats:
    """A song's beat grid for the dancer: beats and downbeats (s), phrases ``(start s, end s, energy 0..1)``."""

    beat_times: np.ndarray
    downbeat_times: np.ndarray
    sections: list[tuple[float, float, float]]
    duration: float
    tempo: float


def song_beats(y: np.ndarray, sr: float, *, fps: float = 60.0, offset_s: float = 0.0,
               duration_s: float | None = None) -> SongBeats:
    """Beats, downbeats and phrases of samples ``y`` (beat tracker at ``fps``), moved ``offset_s`` later (the song
    starting that late on the dance's timeline) and covering ``duration_s`` (default: to the song's end).

    Raises:
        ConfigError: no beat in the song.
    """
    from choreocam.audio.beats import beats as track_beats
    from choreocam.audio.structure import music_structure

    info = track_beats(y, sr=sr, fps=fps)
    if info.beat_frames.size < 2:
        raise ConfigError("no beat found in the song (is it silent?); the library dancer needs a beat")
    structure = music_structure(info, y, sr=sr)
    length = len(y) / float(sr)
    duration = float(duration_s) if duration_s is not None else length + offset_s
    from choreocam.audio.structure import phrase_energy

    bounds = [*np.asarray(structure.phrase_frames).tolist(), info.n_frames]
    norm = phrase_energy(bounds, np.asarray(structure.energy, np.float64))
    sections = [(a / fps + offset_s, b / fps + offset_s, float(e))
                for a, b, e in zip(bounds[:-1], bounds[1:], norm, strict=True) if b > a]
    if sections:
        sections[0] = (0.0, *sections[0][1:])
    return SongBeats(beat_times=info.beat_frames / fps + offset_s, downbeat_times=info.downbeat_frames / fps
                     + offset_s, sections=sections, duration=duration, tempo=float(info.tempo))


def library_genre(genre: str, library: MotionLibrary, *, genre_probs: Mapping[str, float] | None = None
                  ) -> str | None:
    """The library genre to play for ``--genre``: a code of the library (``PO`` or ``gPO``) or an AIST++ genre
    name (``pop``, ``break``, ``lock``, ``middle-hip-hop``, ``la-hip-hop``, ``house``, ``waack``, ``krump``,
    ``street-jazz``, ``ballet-jazz``); ``any``:
    none (tempo fit chooses); ``auto``: the genre network's most probable genre (``genre_probs``) mapped by
    :data:`GENRE_NETWORK_TO_AISTPP` when the library has it, else none.

    Raises:
        ConfigError: a genre the library lacks (the message lists its genres).
    """
    if genre in ("any", "none"):
        return None
    from choreocam.synth.smpl_dance import GENRES

    names = {g.name.lower().replace(" ", "-"): code for code, g in GENRES.items()}
    genre = names.get(genre.lower().replace(" ", "-"), genre)
    if genre == "auto":
        if not genre_probs:
            return None
        best = max(genre_probs, key=lambda k: genre_probs[k])
        code = GENRE_NETWORK_TO_AISTPP.get(best, best)
        return code if code in library.genres else None
    library.genre_index(genre)
    return genre[1:] if len(genre) == 3 and genre.startswith("g") else genre


def _library(library: PathLike | MotionLibrary | None) -> MotionLibrary:
    if isinstance(library, MotionLibrary):
        return library
    return load_bundled_library(library)


def song_library_dance(music: PathLike, *, library: PathLike | MotionLibrary | None = None, genre: str = "auto",
                       genre_probs: Mapping[str, float] | None = None, intensity: float = 0.5, seed: int = 0,
                       fps: float = 30.0, seconds: float | None = None, offset_s: float = 0.0,
                       duration_s: float | None = None) -> tuple[LibraryDance, MotionLibrary]:
    """A library dance for a song file: ``(dance, library)``; options are checked before the song is decoded.

    Args:
        music: the song.
        library: a library file (default: the shipped AIST++ library) or a loaded one.
        genre, genre_probs: see :func:`library_genre`.
        intensity, seed, fps: :class:`~choreocam.synth.library_dancer.LibraryDancerOptions`.
        seconds: only the song's first this many seconds.
        offset_s: the song starts this late on the dance's timeline (film's music offset); the dance covers it.
        duration_s: the dance's length (default: until the song ends).

    Raises:
        UsageError: missing files. FormatError: an unreadable song or library. ConfigError: bad options, no beat.
    """
    from choreocam.audio.io import load_audio
    from choreocam.core.limits import check_seconds

    if seconds is not None:
        check_seconds(seconds, name="--seconds")
    path = require_file(music, what="song")
    lib = _library(library)
    options = LibraryDancerOptions(genre=library_genre(genre, lib, genre_probs=genre_probs), intensity=intensity,
                                   seed=seed, fps=fps)
    y, sr = load_audio(path, sr=None, duration=seconds, min_duration=0.5)
    grid = song_beats(y, sr, fps=60.0, offset_s=offset_s, duration_s=duration_s)
    if not math.isfinite(grid.duration) or grid.duration <= 0:
        raise UsageError(f"{path}: the dance would have no frame")
    dance = library_dance(lib, beat_times=grid.beat_times, downbeat_times=grid.downbeat_times,
                          duration_s=grid.duration, sections=grid.sections, options=options)
    return dance, lib


def describe_library_dance(dance: LibraryDance, library: MotionLibrary, seed: int) -> str:
    """One line: length, genre, clips, library."""
    from choreocam.synth.motion_library import bundled_library_path

    shipped = library.path is not None and Path(library.path).resolve() == bundled_library_path().resolve()
    src = "the shipped AIST++ library" if shipped else str(library.path or "a library in memory")
    return (f"{dance.n_frames / dance.fps:.1f} s of dance at {dance.fps:g} fps (library dancer, {src}; genre "
            f"{dance.genre}; {len(dance.clips)} clips from {len({c.sequence for c in dance.clips})} source dances; "
            f"seed {seed})")

