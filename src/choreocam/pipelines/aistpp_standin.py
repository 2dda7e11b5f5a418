"""Stand-in music for the AIST++ motions when the AIST Dance DB songs are out of reach (issue 20 §2).

The AIST++ annotations are public, the songs they were danced to are not. To train and score the music-conditioned
dance models on the real motion anyway, :func:`make_aistpp_standin_music` writes, for every used sequence, a
procedural song (:func:`choreocam.synth.music.generate_song`) in the per-sequence layout of EDGE's ``wavs/``::

    <out>/<sequence>.wav     mono, as long as the motion; the song of its music id (one procedural song per id, at
                             its AIST++ tempo, :func:`~choreocam.audio.aistpp.aistpp_music_bpm`, in the music style
                             of its genre, :data:`choreocam.synth.smpl_dance.GENRES`), started so that its beats sit
                             on the phase of this sequence's motion beats
    <out>/standin.json       what the folder is (``"format": "choreocam-standin-music/1"``) and, per sequence, its
                             tempo, beat phase and how strongly the motion marks it

so that ``<root>/music`` (or ``wavs/``, or ``--music-dir``) pointing at it feeds every reader unchanged
(:func:`choreocam.data.aistpp.aistpp_music_path` takes a sequence's own wav first): a user who has the real songs
puts them there instead and gets the paper's setting. :func:`choreocam.data.aistpp.check_aistpp` names such a
folder as stand-in music, and every number that comes from it must be labelled so.

**Phase.** The speed envelope of a sequence (Bailando's mean joint speed, whose minima are the motion beats of
BAS, :func:`choreocam.evaluation.beat_align.motion_speed_envelope`) is folded onto its song's beat period
``T = 60 / bpm``: the phase ``φ`` where the motion is slowest on average is where the stand-in's beats go (at
``φ + k·T``), and the contrast ``1 − min/mean`` of the folded curve says how strongly the motion marks it
(:func:`envelope_phase`). On choreocam's synthetic AIST++ (true phase 0) this finds the phase within 6 ms
(median; 87 % within 50 ms), where the circular mean of the detected motion beats is off by 75 ms (43 %): dances
slow down on off-beats too. The phase is per sequence, not per song: on the real data the dancers of one song do
not share a phase counted from the start of their files.
"""

from __future__ import annotations

import dataclasses
import json
import math
import zlib
from collections import defaultdict
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from choreocam.audio.aistpp import aistpp_music_bpm, parse_aistpp_name
from choreocam.core.errors import ConfigError, UsageError
from choreocam.core.paths import PathLike, atomic_write_text, check_output_folder
from choreocam.data.aistpp import (
    AISTPP_FPS,
    STANDIN_FORMAT,
    STANDIN_MARKER,
    aistpp_used_sequences,
    read_aistpp_motion,
)
from choreocam.evaluation.beat_align import motion_speed_envelope
from choreocam.geometry.smpl import smpl_forward_kinematics
from choreocam.synth.music import generate_song, write_song
from choreocam.synth.smpl_dance import GENRES

__all__ = ["SequencePhase", "aistpp_sequence_phases", "envelope_phase", "make_aistpp_standin_music"]

@dataclass(frozen=True)
class SequencePhase:
    """The beat grid of one AIST++ sequence's motion.

    Attributes:
        name: the sequence.
        music_id: its song, e.g. ``"mBR0"``.
        bpm: the song's AIST++ tempo.
        phase_s: the first beat's time in [0, 60/bpm) s.
        contrast: how much slower the motion is on those beats than on average (:func:`envelope_phase`, 0 … 1).
        seconds: the motion's length (s).
    """

    name: str
    music_id: str
    bpm: float
    phase_s: float
    contrast: float
    seconds: float


def envelope_phase(envelope: np.ndarray, fps: float, bpm: float) -> tuple[float, float]:
    """The beat phase of a motion from its speed envelope: where, folded on the beat period, the motion is slowest.

    Args:
        envelope: ``(T−1,)`` mean joint speed, entry t for the step t → t+1
            (:func:`choreocam.evaluation.beat_align.motion_speed_envelope`, Bailando's detector).
        fps: its frame rate.
        bpm: the song's tempo.

    Returns:
        ``(phase_s, contrast)``: the phase φ in [0, 60/bpm) s minimising the mean speed at φ + k·60/bpm (on a grid
        of a quarter frame), and ``1 − min/mean`` of that folded curve (0: no beat structure, 1: the motion stops
        dead on every beat).

    Raises:
        ConfigError: ``bpm`` or ``fps`` not positive numbers, an envelope that is not a finite 1-d array of at
            least two entries.
    """
    for name, value in (("bpm", bpm), ("fps", fps)):
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not np.isfinite(value) or value <= 0:
            raise ConfigError(f"{name} must be a positive number, got {value!r}")
    env = np.asarray(envelope, dtype=np.float64)
    if env.ndim != 1 or env.size < 2 or not np.all(np.isfinite(env)):
        raise ConfigError(f"envelope must be a finite (T,) array with T ≥ 2, got shape {env.shape}")
    period = 60.0 / float(bpm)
    t = (np.arange(env.size) + 0.5) / float(fps)  # the step t → t+1 sits between the frames
    phases = np.arange(int(np.ceil(period * fps * 4))) / (4.0 * fps)
    phases = phases[phases < period]
    k = np.arange(int(np.floor((t[-1] - t[0]) / period)) + 1)
    grid = phases[:, None] + k[None, :] * period
    inside = (grid >= t[0]) & (grid <= t[-1])
    values = np.where(inside, np.interp(grid, t, env), 0.0)
    folded = values.sum(axis=1) / np.maximum(inside.sum(axis=1), 1)
    best = int(np.argmin(folded))
    mean = float(folded.mean())
    # the centre of the minimum's plateau (linear interpolation between frames is flat between equal samples)
    n, low = folded.size, float(folded[best])
    flat = folded <= low + 1e-9 * max(mean, 1e-300)
    left = right = 0
    while left < n - 1 and flat[(best - left - 1) % n]:
        left += 1
    while right < n - 1 - left and flat[(best + right + 1) % n]:
        right += 1
    phase = (float(phases[best]) + (right - left) / 2 / (4.0 * fps)) % period
    return phase, (1.0 - low / mean) if mean > 0 else 0.0


def _used_names(root: Path) -> list[str]:
    motions = root / "motions"
    if not motions.is_dir():
        raise UsageError(f"{root}: no motions/ folder (an AIST++ folder holds motions/<sequence>.pkl)")
    names = aistpp_used_sequences(root)
    if not names:
        raise UsageError(f"{motions}: no sequence (expected motions/<sequence>.pkl)")
    return names


def aistpp_sequence_phases(root: PathLike, *, names: Iterable[str] | None = None,
                           progress: Callable[[int, int], None] | None = None) -> list[SequencePhase]:
    """The motion-beat grid of AIST++ sequences (module docstring).

    Args:
        root: the AIST++ folder (``motions/*.pkl``).
        names: the sequences (default: every one not on the ignore list).
        progress: called with (done, total) after each sequence.

    Raises:
        UsageError: no ``motions/`` folder or no sequence.
        FormatError: a name that does not parse, a motion file that does not read.
    """
    root = Path(root)
    names = _used_names(root) if names is None else list(names)
    out = []
    for k, name in enumerate(names):
        music_id = parse_aistpp_name(name).music_id
        m = read_aistpp_motion(root / "motions" / f"{name}.pkl")
        joints = np.asarray(smpl_forward_kinematics(m.poses, m.translation, add_pelvis_rest=True))
        bpm = aistpp_music_bpm(music_id)
        phase, contrast = envelope_phase(motion_speed_envelope(joints, fps=AISTPP_FPS), AISTPP_FPS, bpm)
        out.append(SequencePhase(name=name, music_id=music_id, bpm=bpm, phase_s=phase, contrast=contrast,
                                 seconds=m.n_frames / AISTPP_FPS))
        if progress is not None:
            progress(k + 1, len(names))
    return out


def _song_seed(seed: int, music_id: str) -> int:
    return int(np.random.SeedSequence([seed, zlib.crc32(music_id.encode("utf-8"))]).generate_state(1)[0])


def make_aistpp_standin_music(root: PathLike, out: PathLike, *, seed: int = 0, sr: int = 22050,
                              force: bool = False, progress: Callable[[str, int, int], None] | None = None,
                              ) -> list[SequencePhase]:
    """Write a stand-in song for every used AIST++ sequence of ``root`` into ``out`` (module docstring).

    Args:
        root: the AIST++ folder (its motions and ignore list).
        out: the music folder to write (created if missing; its parent must exist).
        seed: seed of the songs (the song of a music id draws ``SeedSequence([seed, crc32(music_id)])``).
        sr: sample rate of the wavs.
        force: replace existing files of the same names.
        progress: called with (stage, done, total), stage ``"beats"`` or ``"songs"``.

    Returns:
        The sequences' beat grids, in name order.

    Raises:
        UsageError: bad folders, existing files without ``force``, ``out`` is the motions folder.
        ConfigError: bad ``seed`` or ``sr``.
    """
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ConfigError(f"seed must be a non-negative integer, got {seed!r}")
    if isinstance(sr, bool) or not isinstance(sr, int) or not 8000 <= sr <= 96000:
        raise ConfigError(f"sr must be an integer sample rate in 8000 … 96000, got {sr!r}")
    root, out = Path(root), Path(out)
    if (root / "motions").is_dir() and out.resolve() == (root / "motions").resolve():
        raise UsageError(f"{out}: is the motions folder; write the music into a folder of its own")
    names = _used_names(root)
    check_output_folder(out, names=[f"{n}.wav" for n in names] + [STANDIN_MARKER], force=force)
    per_seq = None if progress is None else (lambda d, n: progress("beats", d, n))
    phases = aistpp_sequence_phases(root, names=names, progress=per_seq)
    out.mkdir(exist_ok=True)
    by_song: dict[str, list[SequencePhase]] = defaultdict(list)
    for ph in phases:
        by_song[ph.music_id].append(ph)
    done = 0
    songs = {}
    for music_id, group in sorted(by_song.items()):
        style = GENRES[music_id[1:3]].music_style
        period = 60.0 / group[0].bpm
        song = generate_song(duration_s=max(g.seconds for g in group) + 2 * period, seed=_song_seed(seed, music_id),
                             style=style, bpm=group[0].bpm, sr=sr)
        mono = song.mono
        songs[music_id] = {"bpm": group[0].bpm, "style": style, "seed": _song_seed(seed, music_id)}
        for ph in group:
            # start (T − φ) s into the song: its beats k·T land on φ + (k − 1)·T
            start = int(round(((period - ph.phase_s) % period) * sr))
            shift = start / sr
            keep = song.beat_times >= shift
            cut = dataclasses.replace(
                song, audio=mono[start:start + int(math.ceil(ph.seconds * sr))],
                beat_times=song.beat_times[keep] - shift,
                downbeat_times=song.downbeat_times[song.downbeat_times >= shift] - shift,
                phrase_times=song.phrase_times[song.phrase_times >= shift] - shift)
            write_song(cut, out / f"{ph.name}.wav")
            done += 1
            if progress is not None:
                progress("songs", done, len(phases))
    marker = {"format": STANDIN_FORMAT, "source": str(root), "seed": seed, "sr": sr,
              "note": "procedural stand-in songs (choreocam.synth.music), not the AIST Dance DB: label every "
                      "number computed with them as stand-in",
              "songs": songs, "sequences": [dataclasses.asdict(p) for p in phases]}
    atomic_write_text(out / STANDIN_MARKER, json.dumps(marker, indent=1) + "\n")
    return phases
