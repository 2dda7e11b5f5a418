"""Tests of the procedural song generator: determinism, ground truth, beat tracking, sections, I/O, errors."""

from __future__ import annotations

import dataclasses
import json
import math
from functools import cache

import numpy as np
import pytest
import soundfile

from choreocam.audio.beats import beats
from choreocam.core.errors import ConfigError, UsageError
from choreocam.synth.music import (
    BEATS_PER_BAR,
    ENDING_MIN_S,
    PEAK,
    PHRASE_BARS,
    STYLES,
    DrumGrid,
    Song,
    generate_song,
    song_metadata,
    write_song,
)

SR = 22050
FPS = 30


@cache
def song(style: str = "pop", seed: int = 0, duration: float = 16.0, sr: int = SR, bpm: float | None = None) -> Song:
    return generate_song(duration_s=duration, seed=seed, style=style, bpm=bpm, sr=sr)


def bar_seconds(s: Song) -> float:
    return BEATS_PER_BAR * 60.0 / s.bpm


def rms_db(x: np.ndarray) -> float:
    return 20.0 * math.log10(float(np.sqrt(np.mean(np.square(x, dtype=np.float64)))) + 1e-12)


# --------------------------------------------------------------------------------------------------
# Determinism, shape, range
# --------------------------------------------------------------------------------------------------


def test_same_seed_gives_the_same_song_and_other_seeds_differ():
    a = generate_song(duration_s=8.0, seed=7, style="house", sr=SR)
    b = generate_song(duration_s=8.0, seed=7, style="house", sr=SR)
    np.testing.assert_array_equal(a.audio, b.audio)
    assert song_metadata(a) == song_metadata(b)
    c = generate_song(duration_s=8.0, seed=8, style="house", sr=SR)
    n = min(a.audio.shape[0], c.audio.shape[0])
    assert not np.allclose(a.audio[:n], c.audio[:n], atol=1e-3)
    # a fixed tempo keeps the grid but the seed still changes the music
    d = generate_song(duration_s=8.0, seed=8, style="house", bpm=a.bpm, sr=SR)
    np.testing.assert_array_equal(d.beat_times, a.beat_times)
    assert not np.allclose(d.audio, a.audio, atol=1e-3)


@pytest.mark.parametrize("duration", [4.3, 9.99, 12.0, 17.123])
def test_length_dtype_and_range(duration):
    s = generate_song(duration_s=duration, seed=1, style="pop", bpm=120, sr=SR)
    assert s.audio.shape == (round(duration * SR), 2)
    assert s.audio.dtype == np.float32
    assert abs(s.duration_s - duration) <= 1.0 / SR
    assert np.isfinite(s.audio).all()
    assert float(np.abs(s.audio).max()) <= PEAK + 1e-6  # limiter + normaliser: never clips
    assert float(np.abs(s.audio).max()) > 0.5 * PEAK  # and it is not silent
    assert not s.audio.flags.writeable and not s.beat_times.flags.writeable
    assert s.mono.shape == (s.audio.shape[0],) and s.mono.dtype == np.float32
    assert not np.allclose(s.audio[:, 0], s.audio[:, 1])  # real stereo (pans, Haas widening, reverb)


def test_song_starts_and_ends_cleanly():
    s = song("rock", 2, 12.0)
    assert float(np.abs(s.audio[0]).max()) < 1e-3
    assert float(np.abs(s.audio[-8:]).max()) < 1e-3  # faded out to silence


# --------------------------------------------------------------------------------------------------
# The beat tracker recovers the ground truth (the most important property)
# --------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("style", sorted(STYLES))
def test_beat_tracker_recovers_tempo_beats_and_downbeats(style):
    s = song(style, 3, 16.0)
    lo, hi = STYLES[style].bpm_range
    assert lo <= s.bpm <= hi
    info = beats(s.mono, sr=s.sr, fps=FPS)
    assert info.tempo == pytest.approx(s.bpm, rel=0.02)
    truth = np.round(s.beat_times * FPS).astype(np.int64)
    dist = np.abs(truth[:, None] - info.beat_frames[None, :]).min(axis=1)
    assert float(np.mean(dist <= 1)) >= 0.85, dist
    # no spurious beats between the true ones
    spurious = np.abs(info.beat_frames[:, None] - truth[None, :]).min(axis=1) > 1
    assert float(np.mean(spurious)) <= 0.15
    if style != "house":  # four equal kicks a bar: the tracker's phase heuristic is not reliable there
        down = np.round(s.downbeat_times * FPS).astype(np.int64)
        ddist = np.abs(down[:, None] - info.downbeat_frames[None, :]).min(axis=1)
        assert float(np.mean(ddist <= 1)) >= 0.75, (down, info.downbeat_frames)


def test_beat_tracker_at_44k_and_an_explicit_tempo():
    s = generate_song(duration_s=20.0, seed=11, style="edm", bpm=128, sr=44100)
    info = beats(s.mono, sr=s.sr, fps=FPS)
    assert info.tempo == pytest.approx(128.0, rel=0.02)
    truth = np.round(s.beat_times * FPS).astype(np.int64)
    assert float(np.mean(np.abs(truth[:, None] - info.beat_frames[None, :]).min(axis=1) <= 1)) >= 0.85


# --------------------------------------------------------------------------------------------------
# Grid, sections, phrases
# --------------------------------------------------------------------------------------------------


@pytest.mark.parametrize(("style", "seed", "duration"), [("pop", 0, 16.0), ("edm", 1, 30.0), ("ballad", 4, 21.0)])
def test_beats_downbeats_sections_and_phrases_agree(style, seed, duration):
    s = song(style, seed, duration)
    bar = bar_seconds(s)
    n_bars = int(math.floor(duration / bar + 1e-9))
    assert s.n_bars == n_bars
    # beats: every beat of the whole bars, plus the final hit when the tail is long enough
    ending = duration - n_bars * bar >= ENDING_MIN_S
    assert s.beat_times.size == n_bars * BEATS_PER_BAR + int(ending)
    np.testing.assert_allclose(s.beat_times, np.arange(s.beat_times.size) * 60.0 / s.bpm)
    np.testing.assert_array_equal(s.downbeat_times, s.beat_times[::BEATS_PER_BAR])
    np.testing.assert_allclose(np.diff(s.downbeat_times), bar)
    # sections: contiguous whole bars from 0 to the last bar line
    assert s.sections[0].start_s == 0.0 and s.sections[0].start_bar == 0
    for a, b in zip(s.sections, s.sections[1:], strict=False):
        assert b.start_bar == a.start_bar + a.n_bars
        assert b.start_s == pytest.approx(a.end_s)
    for sec in s.sections:
        assert sec.n_bars >= 1 and 0.0 <= sec.energy <= 1.0
        assert sec.start_s == pytest.approx(sec.start_bar * bar)
        assert sec.end_s == pytest.approx((sec.start_bar + sec.n_bars) * bar)
    assert s.sections[-1].end_s == pytest.approx(n_bars * bar)
    # phrases: on downbeats, at every section start, at most PHRASE_BARS apart
    down = set(np.round(s.downbeat_times / bar).astype(int))
    phrase_bars = np.round(s.phrase_times / bar).astype(int)
    assert set(phrase_bars) <= down
    assert {sec.start_bar for sec in s.sections} <= set(phrase_bars)
    assert np.all(np.diff(phrase_bars) <= PHRASE_BARS) and np.all(np.diff(phrase_bars) > 0)


@pytest.mark.parametrize("style", ["pop", "hiphop", "rock", "edm"])
def test_chorus_is_louder_and_more_energetic_than_verse(style):
    s = song(style, 5, 28.0)
    names = [sec.name for sec in s.sections]
    assert "chorus" in names and ("verse" in names or "build" in names)
    loud: dict[str, list[float]] = {}
    energy: dict[str, list[float]] = {}
    for sec in s.sections:
        part = s.audio[int(sec.start_s * s.sr): int(sec.end_s * s.sr)]
        loud.setdefault(sec.name, []).append(rms_db(part))
        energy.setdefault(sec.name, []).append(sec.energy)
    quiet = "verse" if "verse" in loud else "build"
    assert min(energy["chorus"]) > max(energy[quiet])
    assert min(loud["chorus"]) > max(loud[quiet]) + 1.0  # dB
    assert max(loud["intro"]) < min(loud["chorus"])


def test_long_song_arrangement():
    s = generate_song(duration_s=150.0, seed=9, style="pop", sr=8000)
    names = [sec.name for sec in s.sections]
    assert names[0] == "intro" and names[-1] == "outro" and names[-2] == "chorus"
    assert names.count("chorus") >= 2 and "verse" in names
    assert all(sec.n_bars <= 12 for sec in s.sections)
    assert s.phrase_times.size >= s.n_bars // PHRASE_BARS


def test_every_style_generates_and_styles_are_distinct():
    for name, style in STYLES.items():
        assert style.name == name
        s = generate_song(duration_s=6.0, seed=0, style=name, sr=8000)
        assert s.style == name and np.isfinite(s.audio).all()
    names = sorted(STYLES)
    for i, a in enumerate(names):
        for b in names[i + 1:]:
            sa, sb = STYLES[a], STYLES[b]
            assert sa.drums != sb.drums, (a, b)
            sound_a = (sa.bpm_range, sa.swing, sa.lead, sa.bass_timbre)
            assert sound_a != (sb.bpm_range, sb.swing, sb.lead, sb.bass_timbre), (a, b)


def test_bright_styles_have_a_higher_spectral_centroid():
    def centroid(style: str) -> float:
        x = generate_song(duration_s=12.0, seed=2, style=style, sr=SR).mono.astype(np.float64)
        mag = np.abs(np.fft.rfft(x))
        return float((mag * np.fft.rfftfreq(x.size, 1.0 / SR)).sum() / mag.sum())

    assert centroid("ballad") < centroid("edm") - 300.0
    assert centroid("hiphop") < centroid("edm")


def test_custom_style():
    quiet = dataclasses.replace(STYLES["pop"], name="sparse", drums=(DrumGrid(kick="X...x...x...x..."),) * 3)
    s = generate_song(duration_s=8.0, seed=0, style=quiet, sr=8000)
    assert s.style == "sparse" and np.isfinite(s.audio).all()
    with pytest.raises(ConfigError, match="DrumGrid.kick must be 16 characters"):
        DrumGrid(kick="X...")
    with pytest.raises(ConfigError, match="swing must lie in"):
        dataclasses.replace(STYLES["pop"], swing=0.7)


# --------------------------------------------------------------------------------------------------
# Metadata and files
# --------------------------------------------------------------------------------------------------


def test_song_metadata_is_json_and_matches_the_song():
    s = song("funk", 1, 12.0)
    meta = json.loads(json.dumps(song_metadata(s)))
    assert meta["format"] == "choreocam-song/1"
    assert meta["style"] == "funk" and meta["bpm"] == s.bpm and meta["seed"] == 1 and meta["sr"] == SR
    assert meta["n_samples"] == s.audio.shape[0] and meta["key"] == s.key
    np.testing.assert_allclose(meta["beat_times"], s.beat_times)
    np.testing.assert_allclose(meta["downbeat_times"], s.downbeat_times)
    np.testing.assert_allclose(meta["phrase_times"], s.phrase_times)
    assert [d["name"] for d in meta["sections"]] == [sec.name for sec in s.sections]
    assert meta["sections"][-1]["end_s"] == pytest.approx(s.sections[-1].end_s)
    with pytest.raises(ConfigError, match="needs a Song"):
        song_metadata({"bpm": 120})


def test_write_song_round_trip_and_refusals(tmp_path):
    s = song("pop", 0, 16.0)
    path = write_song(s, tmp_path / "song.wav")
    data, sr = soundfile.read(path, dtype="float32")
    assert sr == s.sr and data.shape == s.audio.shape
    assert float(np.abs(data - s.audio).max()) <= 1.0 / 32768 + 1e-6
    assert soundfile.info(str(path)).subtype == "PCM_16"
    fpath = write_song(s, tmp_path / "song_f.wav", subtype="FLOAT")
    np.testing.assert_array_equal(soundfile.read(fpath, dtype="float32")[0], s.audio)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["song.wav", "song_f.wav"]  # no temporary files left
    before = path.read_bytes()
    with pytest.raises(UsageError, match="would overwrite the input"):
        write_song(s, path, inputs=(path,))
    assert path.read_bytes() == before
    with pytest.raises(ConfigError, match="subtype must be one of"):
        write_song(s, tmp_path / "x.wav", subtype="MP3")
    with pytest.raises(ConfigError, match="needs a Song"):
        write_song(s.audio, tmp_path / "x.wav")  # type: ignore[arg-type]
    with pytest.raises(UsageError, match="does not exist"):
        write_song(s, tmp_path / "missing" / "x.wav")


# --------------------------------------------------------------------------------------------------
# Bad inputs
# --------------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"duration_s": 0.0}, "duration_s must be a positive finite number"),
        ({"duration_s": -3.0}, "duration_s must be a positive finite number"),
        ({"duration_s": float("nan")}, "duration_s must be a positive finite number"),
        ({"duration_s": "10"}, "duration_s must be a positive number"),
        ({"duration_s": 1.0e6}, "duration_s must be at most"),
        ({"duration_s": 1.0, "bpm": 120}, r"shorter than one bar \(2.000 s at 120 BPM\)"),
        ({"style": "polka"}, "unknown style 'polka'; known styles: ballad, edm, funk, hiphop, house, pop, rock"),
        ({"bpm": 20}, r"bpm must lie within \[60, 200\] BPM, got 20"),
        ({"bpm": 250.0}, r"bpm must lie within \[60, 200\] BPM"),
        ({"bpm": float("inf")}, r"bpm must lie within"),
        ({"bpm": "fast"}, "bpm must be a number"),
        ({"seed": -1}, "seed must be a non-negative integer, got -1"),
        ({"seed": 1.5}, "seed must be a non-negative integer"),
        ({"seed": True}, "seed must be a non-negative integer"),
        ({"sr": 1000}, r"sr must be an integer sample rate in \[8000, 192000\] Hz, got 1000"),
        ({"sr": 22050.0}, "sr must be an integer sample rate"),
    ],
)
def test_bad_inputs_raise_config_error(kwargs, match):
    args = {"duration_s": 8.0, "seed": 0, "style": "pop", "sr": 8000} | kwargs
    with pytest.raises(ConfigError, match=match):
        generate_song(**args)
