"""``choreocam music`` helpers: write motion-frame-aligned music features (.npy) and beats (JSON).

Plain functions that the command line wraps; they return the one line (or the JSON text) to print.
Both load the song at ``fps * 512`` Hz and require at least one motion frame of audio.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from choreocam.core.errors import FormatError, UsageError
from choreocam.core.paths import atomic_write, atomic_write_text, check_output, require_file


def tempo_prior(song: Path) -> float | None:
    """The AIST++ tempo encoded in the song's file name (``mBR0.wav`` or a sequence name), else ``None``."""
    from choreocam.audio.aistpp import aistpp_music_bpm, parse_aistpp_name

    try:
        return aistpp_music_bpm(song.stem)
    except FormatError:
        pass
    try:
        return parse_aistpp_name(song.stem).bpm
    except FormatError:
        return None


def write_features(
    song: Path, output: Path, *, kind: str, fps: float, start_bpm: float | None, jukebox_weights: Path | None = None,
    force: bool = False,
) -> str:
    """Compute ``kind`` features of ``song`` at ``fps`` and save them as a float32 ``(frames, dims)`` .npy.

    With ``start_bpm=None``, ``fact35`` takes the beat tracker's tempo prior from an AIST++ file name
    (``mBR0.wav`` → 80 BPM, as FACT and EDGE do) and otherwise uses 120; ``bailando438`` uses 120 (its
    reference never passes a prior).

    Raises:
        UsageError: the output is not a ``.npy`` file, would overwrite the song, or its folder is missing.
        ConfigError: unknown ``kind`` or bad ``fps``/``start_bpm``.
        FormatError: the song cannot be decoded or is shorter than one motion frame.
    """
    from choreocam.audio.features import DEFAULT_START_BPM, check_kind, feature_rate, music_features
    from choreocam.audio.io import load_audio

    if output.suffix.lower() != ".npy":
        raise UsageError(f"{output}: the output must be a .npy file")
    check_kind(kind)
    require_file(song, what="song")
    check_output(output, force=force, inputs=[song])
    prior = start_bpm
    if prior is None and kind == "fact35":
        prior = tempo_prior(song)
    if kind == "jukebox":
        from choreocam.audio.jukebox import JUKEBOX_SAMPLE_RATE, jukemirlib_backbone

        backbone = jukemirlib_backbone(jukebox_weights)  # checks the weights before the song is decoded
        y, sr = load_audio(song, sr=JUKEBOX_SAMPLE_RATE, min_duration=1.0 / fps)
        table = music_features(y, sr=sr, fps=fps, kind=kind, jukebox_backbone=backbone)
    else:
        y, sr = load_audio(song, sr=feature_rate(fps), min_duration=1.0 / fps)
        table = music_features(y, sr=sr, fps=fps, kind=kind, start_bpm=prior)
    atomic_write(output, lambda fh: np.save(fh, table, allow_pickle=False))
    bpm = DEFAULT_START_BPM if prior is None else prior
    return (f"wrote {output}: {table.shape[0]} frames × {table.shape[1]} {kind} features at {fps:g} fps "
            f"({len(y) / sr:.2f} s of {song.name}, tempo prior {bpm:g} BPM)")


def write_beats(song: Path, output: Path | None, *, fps: float, start_bpm: float | None = None,
                force: bool = False) -> str:
    """Track the beats of ``song`` at ``fps``; write them as JSON, or return the JSON text.

    The JSON object is ``{"fps", "tempo", "beats": [...], "downbeats": [...], "n_frames"}`` with beat
    and downbeat motion-frame indices (:func:`choreocam.audio.beats.beats`). With ``start_bpm=None``
    the tempo prior comes from an AIST++ file name when the name is one, else 120.

    Returns:
        The JSON text when ``output`` is ``None``; otherwise a one-line summary of what was written.

    Raises:
        UsageError: the output is not a ``.json`` file, would overwrite the song, or its folder is missing.
        ConfigError: bad ``fps``/``start_bpm``.
        FormatError: the song cannot be decoded or is shorter than one motion frame.
    """
    from choreocam.audio.beats import beats
    from choreocam.audio.features import feature_rate
    from choreocam.audio.io import load_audio

    if output is not None:
        if output.suffix.lower() != ".json":
            raise UsageError(f"{output}: the output must be a .json file")
        require_file(song, what="song")
        check_output(output, force=force, inputs=[song])
    prior = tempo_prior(Path(song)) if start_bpm is None else start_bpm
    sr = feature_rate(fps)
    y, sr = load_audio(song, sr=sr, min_duration=1.0 / fps)
    info = beats(y, sr=sr, fps=fps, start_bpm=prior)
    text = json.dumps({
        "fps": float(fps),
        "tempo": round(info.tempo, 3),
        "beats": info.beat_frames.tolist(),
        "downbeats": info.downbeat_frames.tolist(),
        "n_frames": info.n_frames,
    })
    if output is None:
        return text
    atomic_write_text(output, text + "\n")
    return (f"wrote {output}: {info.beat_frames.size} beats, {info.downbeat_frames.size} downbeats, "
            f"tempo {info.tempo:.1f} BPM over {info.n_frames} frames at {fps:g} fps")


def write_generated_song(output: Path, *, seconds: float, style: str, bpm: float | None, seed: int,
                         force: bool = False) -> str:
    """``choreocam music generate``: a procedural song as WAV plus its ground truth (beats, sections) as JSON."""
    from choreocam.synth.music import generate_song, song_metadata, write_song

    if output.suffix.lower() != ".wav":
        raise UsageError(f"{output}: the song is written as a .wav file")
    sidecar = output.with_suffix(".json")
    for path in (output, sidecar):
        check_output(path, force=force)
    song = generate_song(duration_s=seconds, seed=seed, style=style, bpm=bpm)
    meta = song_metadata(song)
    write_song(song, output)
    atomic_write_text(sidecar, json.dumps(meta, indent=1) + "\n")
    sections = ", ".join(s["name"] for s in meta["sections"])
    return (f"wrote {output}: {meta['duration_s']:.1f} s of {meta['style']} at {meta['bpm']:g} BPM in {meta['key']} "
            f"({sections}); beats and sections in {sidecar}")
