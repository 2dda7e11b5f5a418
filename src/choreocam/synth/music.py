"""Procedural songs: drums, bass, chords and a lead melody at a chosen tempo and style, with ground truth.

:func:`generate_song` renders a whole song with numpy/scipy (one vectorised render per note or drum
hit, no per-sample Python loops) and returns it together with its exact beat grid and arrangement,
so that downstream code can use it as demo content and as synthetic training data in which music,
dance and camera are correlated on beats and phrases.

Conventions (the ground truth of a :class:`Song`):

- Time signature 4/4. Beat ``k`` starts at ``k * 60 / bpm`` seconds; beat 0 is a downbeat at
  ``t = 0``. A bar is :data:`STEPS_PER_BAR` = 16 sixteenth-note steps; every pattern grid below is
  one bar of 16 characters, step 0 on the downbeat.
- Swing delays the odd sixteenths (the 2nd and 4th sixteenth of every beat) by ``swing`` of a
  sixteenth; beats and eighths stay on the grid, so the beat times are exact.
- Sections are whole bars and cover the bars ``[0, n_bars)`` without gaps, ``n_bars =
  floor(duration_s / bar_seconds)``. What is left after the last bar (under one bar) is the tail:
  when it is at least :data:`ENDING_MIN_S` long the song ends with a final hit (kick, crash, tonic
  chord) on the downbeat that starts the tail, which then counts as the last beat and downbeat;
  the tail fades out to silence at the last sample.
- Phrases are :data:`PHRASE_BARS` = 4 bars long, counted from each section start (a section's last
  phrase may be shorter); ``phrase_times`` are the phrase starts, so every section start is one.
- Section energy in ``[0, 1]`` drives everything audible: the drum pattern level (low / mid / high
  grids of the style), which instruments play, the filter brightness of the tonal tracks and the
  master gain. Chorus energy is always above verse energy.
- Audio: float32 stereo, shape ``(n_samples, 2)``, ``n_samples = round(duration_s * sr)``, peak at
  most :data:`PEAK` (-1 dBFS) after a light look-ahead limiter, never NaN.

Randomness: one :class:`numpy.random.SeedSequence` made of ``seed`` and the style name (CRC-32, not
Python's salted ``hash``) is split into independent streams for the arrangement, the melody, the
drums and the oscillators, so a song is a pure function of ``(duration_s, seed, style, bpm, sr)``.
"""

from __future__ import annotations

import io
import math
import zlib
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from scipy import ndimage, signal

from choreocam.core.errors import ConfigError
from choreocam.core.paths import PathLike, atomic_write_bytes, ensure_distinct

__all__ = [
    "BEATS_PER_BAR",
    "BPM_RANGE",
    "ENDING_MIN_S",
    "MAX_DURATION_S",
    "MODES",
    "PEAK",
    "PHRASE_BARS",
    "SECTION_ENERGY",
    "SR_RANGE",
    "STEPS_PER_BAR",
    "STYLES",
    "TIMBRES",
    "DrumGrid",
    "Section",
    "Song",
    "Style",
    "Timbre",
    "generate_song",
    "song_metadata",
    "write_song",
]

#: Beats per bar (4/4 time).
BEATS_PER_BAR = 4
#: Sixteenth-note steps per beat and per bar (the resolution of every pattern grid).
STEPS_PER_BEAT = 4
STEPS_PER_BAR = BEATS_PER_BAR * STEPS_PER_BEAT
#: Bars per phrase (phrases are counted from each section start).
PHRASE_BARS = 4
#: Tempo range accepted by :func:`generate_song` (BPM); each style draws from its own narrower range.
BPM_RANGE = (60.0, 200.0)
#: Sample rates accepted by :func:`generate_song` (Hz).
SR_RANGE = (8000, 192000)
#: Longest song :func:`generate_song` renders (seconds).
MAX_DURATION_S = 1800.0
#: Peak sample magnitude of the rendered audio (-1 dBFS).
PEAK = float(10.0 ** (-1.0 / 20.0))
#: Shortest tail after the last whole bar (seconds) that gets a final hit on its downbeat.
ENDING_MIN_S = 0.5
#: Nominal energy of each section name (a seed adds up to ±0.03; repeated choruses rise by 0.03 each).
SECTION_ENERGY = {
    "intro": 0.25,
    "verse": 0.5,
    "build": 0.65,
    "chorus": 0.88,
    "bridge": 0.36,
    "breakdown": 0.3,
    "outro": 0.2,
}
#: Scale modes: semitones of the seven degrees above the tonic.
MODES = {
    "major": (0, 2, 4, 5, 7, 9, 11),
    "minor": (0, 2, 3, 5, 7, 8, 10),
    "dorian": (0, 2, 3, 5, 7, 9, 10),
    "mixolydian": (0, 2, 4, 5, 7, 9, 10),
    "phrygian": (0, 1, 3, 5, 7, 8, 10),
}
NOTE_NAMES = ("C", "C#", "D", "D#", "E", "F", "F#", "G", "G#", "A", "A#", "B")

# Energy thresholds between the low / mid / high pattern levels.
_LEVEL_MID, _LEVEL_HIGH = 0.44, 0.78
_ENERGY_JITTER = 0.03
_CHORUS_RISE = 0.03
# The accented kick (``X``, used on downbeats) sweeps lower and rings longer, so bar starts stand out in
# the low band (what downbeat trackers listen to).
_ACCENT_KICK_PITCH, _ACCENT_KICK_DECAY = 0.8, 1.6
_VELOCITY = {"X": 1.0, "x": 0.75, "o": 0.45}
_DRUM_CHARS = frozenset("Xxo.")
_BASS_CHARS = frozenset("RO53-.")
_COMP_CHARS = frozenset("xa-.")
_VOICINGS = ("chord", "power", "arp")
_WAVES = ("sine", "triangle", "saw", "square", "pulse", "organ", "fm")
_SUBTYPES = ("PCM_16", "PCM_24", "FLOAT")


def _check_grid(grid: str, chars: frozenset[str], what: str) -> None:
    if not isinstance(grid, str) or len(grid) != STEPS_PER_BAR or not set(grid) <= chars:
        raise ConfigError(f"{what} must be {STEPS_PER_BAR} characters from {''.join(sorted(chars))!r}, got {grid!r}")


# --------------------------------------------------------------------------------------------------
# Configuration records
# --------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Timbre:
    """One synthesiser voice: oscillator, ADSR envelope and colour.

    Attributes:
        wave: oscillator, one of ``sine``, ``triangle``, ``saw`` and ``square`` (polyBLEP,
            band-limited), ``pulse`` (25 % polyBLEP pulse), ``organ`` (three drawbar sines) or ``fm``
            (two-operator FM).
        attack: attack time (s, linear ramp).
        decay: decay time constant (s) from the peak toward ``sustain`` (exponential).
        sustain: sustain level in ``[0, 1]``; 0 makes a percussive (plucked) voice.
        release: release time (s, linear) after the note's gate ends.
        voices: detuned copies per note (unison), >= 1.
        detune_cents: spread of the unison voices (outermost voices at ± this many cents).
        pluck: brightness decay (s): > 0 fades a saw/square/pulse toward a triangle with this time
            constant (keeping 15 % of the bright wave), like a plucked string or a filter envelope.
        drive: tanh saturation (0 is clean; 3 is a crunchy guitar).
        vibrato_cents: vibrato depth (cents), faded in over 0.3 s.
        vibrato_hz: vibrato rate (Hz).
        fm_ratio: modulator / carrier frequency ratio (``fm`` only).
        fm_index: modulation index at the note start (``fm`` only; decays with ``pluck`` if > 0).
        gain: linear level of the voice.
    """

    wave: str
    attack: float = 0.005
    decay: float = 0.3
    sustain: float = 0.7
    release: float = 0.1
    voices: int = 1
    detune_cents: float = 0.0
    pluck: float = 0.0
    drive: float = 0.0
    vibrato_cents: float = 0.0
    vibrato_hz: float = 5.0
    fm_ratio: float = 1.0
    fm_index: float = 0.0
    gain: float = 1.0

    def __post_init__(self) -> None:
        if self.wave not in _WAVES:
            raise ConfigError(f"Timbre.wave must be one of {', '.join(_WAVES)}, got {self.wave!r}")
        for name in ("attack", "decay", "release", "detune_cents", "pluck", "drive", "vibrato_cents", "fm_index"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ConfigError(f"Timbre.{name} must be a finite number >= 0, got {value!r}")
        if self.decay <= 0 or self.attack <= 0:
            raise ConfigError(f"Timbre.attack and Timbre.decay must be > 0, got {self.attack!r}, {self.decay!r}")
        if not 0.0 <= self.sustain <= 1.0:
            raise ConfigError(f"Timbre.sustain must lie in [0, 1], got {self.sustain!r}")
        if int(self.voices) != self.voices or self.voices < 1:
            raise ConfigError(f"Timbre.voices must be a positive integer, got {self.voices!r}")


#: Named voices used by the styles.
TIMBRES: dict[str, Timbre] = {
    # pads
    "saw_pad": Timbre("saw", attack=0.25, decay=1.2, sustain=0.8, release=0.6, voices=3, detune_cents=12, gain=0.22),
    "supersaw": Timbre("saw", attack=0.03, decay=0.6, sustain=0.85, release=0.35, voices=5, detune_cents=20,
                       gain=0.16),
    "strings": Timbre("saw", attack=0.45, decay=1.5, sustain=0.85, release=0.9, voices=3, detune_cents=8,
                      vibrato_cents=6, gain=0.2),
    "warm_pad": Timbre("triangle", attack=0.35, decay=1.5, sustain=0.85, release=0.8, voices=2, detune_cents=7,
                       gain=0.35),
    "organ": Timbre("organ", attack=0.01, decay=0.5, sustain=0.9, release=0.08, gain=0.3),
    # comping (rhythmic chords)
    "pluck": Timbre("saw", attack=0.002, decay=0.25, sustain=0.0, release=0.12, voices=2, detune_cents=6,
                    pluck=0.06, gain=0.3),
    "piano": Timbre("saw", attack=0.002, decay=0.7, sustain=0.0, release=0.3, voices=2, detune_cents=3,
                    pluck=0.12, gain=0.32),
    "epiano": Timbre("fm", attack=0.003, decay=0.9, sustain=0.15, release=0.3, fm_ratio=1.0, fm_index=1.6,
                     pluck=0.35, gain=0.3),
    "clav": Timbre("pulse", attack=0.002, decay=0.14, sustain=0.0, release=0.05, pluck=0.04, gain=0.28),
    "stab": Timbre("organ", attack=0.003, decay=0.18, sustain=0.0, release=0.08, gain=0.3),
    "power": Timbre("saw", attack=0.003, decay=0.35, sustain=0.6, release=0.06, voices=2, detune_cents=10,
                    drive=4.0, gain=0.22),
    # leads
    "square_lead": Timbre("square", attack=0.01, decay=0.25, sustain=0.7, release=0.08, vibrato_cents=14,
                          vibrato_hz=5.5, pluck=0.3, gain=0.24),
    "saw_lead": Timbre("saw", attack=0.008, decay=0.3, sustain=0.75, release=0.1, voices=3, detune_cents=10,
                       vibrato_cents=10, gain=0.18),
    "bell": Timbre("fm", attack=0.002, decay=0.5, sustain=0.0, release=0.35, fm_ratio=3.5, fm_index=2.2, pluck=0.3,
                   gain=0.3),
    "guitar_lead": Timbre("saw", attack=0.005, decay=0.4, sustain=0.7, release=0.1, drive=5.0, vibrato_cents=25,
                          vibrato_hz=5.0, gain=0.17),
    "flute": Timbre("sine", attack=0.06, decay=0.5, sustain=0.8, release=0.15, vibrato_cents=18, vibrato_hz=4.8,
                    gain=0.38),
    "pluck_lead": Timbre("square", attack=0.002, decay=0.3, sustain=0.1, release=0.12, pluck=0.08, gain=0.28),
    # basses
    "saw_bass": Timbre("saw", attack=0.003, decay=0.3, sustain=0.6, release=0.05, pluck=0.1, gain=0.42),
    "sine_bass": Timbre("sine", attack=0.004, decay=0.4, sustain=0.75, release=0.05, drive=1.2, gain=0.6),
    "808": Timbre("sine", attack=0.002, decay=0.9, sustain=0.35, release=0.15, drive=1.8, gain=0.62),
    "pluck_bass": Timbre("square", attack=0.002, decay=0.22, sustain=0.25, release=0.05, pluck=0.05, gain=0.38),
    "house_bass": Timbre("saw", attack=0.003, decay=0.22, sustain=0.5, release=0.05, drive=1.5, pluck=0.05, gain=0.45),
    "drive_bass": Timbre("saw", attack=0.003, decay=0.3, sustain=0.7, release=0.05, drive=2.5, pluck=0.2, gain=0.36),
}


@dataclass(frozen=True)
class DrumGrid:
    """One bar of drum patterns: 16 characters per drum, one per sixteenth step (step 0 = downbeat).

    ``X`` is an accent (velocity 1.0), ``x`` a normal hit (0.8), ``o`` a ghost note (0.45), ``.`` rest.

    Attributes:
        kick: bass drum.
        snare: snare drum.
        clap: hand clap.
        hat: closed hi-hat.
        open_hat: open hi-hat.
    """

    kick: str
    snare: str = "." * STEPS_PER_BAR
    clap: str = "." * STEPS_PER_BAR
    hat: str = "." * STEPS_PER_BAR
    open_hat: str = "." * STEPS_PER_BAR

    def __post_init__(self) -> None:
        for name in ("kick", "snare", "clap", "hat", "open_hat"):
            _check_grid(getattr(self, name), _DRUM_CHARS, f"DrumGrid.{name}")


@dataclass(frozen=True)
class Style:
    """A musical style: tempo, groove, harmony, arrangement and sound.

    Attributes:
        name: the style's name (the key in :data:`STYLES`).
        bpm_range: ``(low, high)`` BPM; a song without an explicit tempo draws an integer BPM from it.
        swing: delay of the odd sixteenths, as a fraction of a sixteenth in ``[0, 0.5)``.
        modes: scale modes (keys of :data:`MODES`) a seed picks from.
        progressions: chord progressions as 0-based scale degrees of the chord roots, one chord per
            bar (each 4 chords long: one phrase); diatonic triads (sevenths if ``sevenths``).
        sevenths: add the diatonic seventh to every chord.
        drums: low, mid and high energy drum bars.
        bass: low, mid and high energy bass bars: ``R`` chord root, ``O`` root an octave up, ``5``
            fifth, ``3`` third, ``-`` hold the previous note, ``.`` rest.
        comp: mid and high energy bars of the rhythmic chord part: ``x`` the chord (``a``: the next
            chord tone, as an arpeggio), ``-`` hold, ``.`` rest.
        comp_voicing: ``chord`` (close voicing around middle C), ``power`` (root, fifth, octave, low)
            or ``arp`` (chord tones cycled upward).
        pad: timbre name (:data:`TIMBRES`) of the sustained chords.
        comp_timbre: timbre of the rhythmic chords.
        lead: timbre of the melody.
        bass_timbre: timbre of the bass.
        melody_density: notes per beat of the chorus melody (the verse plays about 60 % of it).
        syncopation: weight in ``[0, 1]`` of off-beat rhythm cells in the melody.
        brightness: ``(0, 1]``: scales the tonal tracks' low-pass cutoffs and the hi-hat level.
        kick_hz: final pitch of the kick's sine sweep (Hz).
        kick_decay: kick amplitude time constant (s).
        snare_decay: snare noise time constant (s).
        sidechain: depth in ``[0, 1)`` of the ducking of pads, bass and comp after each kick.
        reverb_s: reverb decay time (RT60, s).
        reverb_mix: level of the reverb return.
        forms: alternative section sequences for the body of the song (between intro and outro);
            names from :data:`SECTION_ENERGY`. A seed picks one; it repeats from its third section.
    """

    name: str
    bpm_range: tuple[float, float]
    swing: float
    modes: tuple[str, ...]
    progressions: tuple[tuple[int, ...], ...]
    sevenths: bool
    drums: tuple[DrumGrid, DrumGrid, DrumGrid]
    bass: tuple[str, str, str]
    comp: tuple[str, str]
    comp_voicing: str
    pad: str
    comp_timbre: str
    lead: str
    bass_timbre: str
    melody_density: float
    syncopation: float
    brightness: float
    kick_hz: float
    kick_decay: float
    snare_decay: float
    sidechain: float
    reverb_s: float
    reverb_mix: float
    forms: tuple[tuple[str, ...], ...] = field(default=(("verse", "chorus", "verse", "chorus", "bridge", "chorus"),))

    def __post_init__(self) -> None:
        lo, hi = self.bpm_range
        if not (BPM_RANGE[0] <= lo <= hi <= BPM_RANGE[1]):
            raise ConfigError(f"Style {self.name!r}: bpm_range must lie within {BPM_RANGE}, got {self.bpm_range!r}")
        if not 0.0 <= self.swing < 0.5:
            raise ConfigError(f"Style {self.name!r}: swing must lie in [0, 0.5), got {self.swing!r}")
        if not self.modes or any(m not in MODES for m in self.modes):
            raise ConfigError(f"Style {self.name!r}: modes must be names from {sorted(MODES)}, got {self.modes!r}")
        if not self.progressions or any(len(p) == 0 or any(not 0 <= d < 7 for d in p) for p in self.progressions):
            raise ConfigError(f"Style {self.name!r}: progressions must be non-empty tuples of degrees 0-6")
        if len(self.drums) != 3 or len(self.bass) != 3 or len(self.comp) != 2:
            raise ConfigError(f"Style {self.name!r}: needs 3 drum bars, 3 bass bars and 2 comp bars")
        for i, grid in enumerate(self.bass):
            _check_grid(grid, _BASS_CHARS, f"Style {self.name!r} bass[{i}]")
        for i, grid in enumerate(self.comp):
            _check_grid(grid, _COMP_CHARS, f"Style {self.name!r} comp[{i}]")
        if self.comp_voicing not in _VOICINGS:
            raise ConfigError(
                f"Style {self.name!r}: comp_voicing must be one of {_VOICINGS}, got {self.comp_voicing!r}"
            )
        for attr in ("pad", "comp_timbre", "lead", "bass_timbre"):
            if getattr(self, attr) not in TIMBRES:
                raise ConfigError(f"Style {self.name!r}: {attr} {getattr(self, attr)!r} is not in TIMBRES")
        if not (0 < self.brightness <= 1 and 0 <= self.sidechain < 1 and 0 <= self.syncopation <= 1):
            raise ConfigError(f"Style {self.name!r}: brightness in (0, 1], sidechain in [0, 1), syncopation in [0, 1]")
        if not (self.melody_density > 0 and self.kick_hz > 0 and self.kick_decay > 0 and self.snare_decay > 0
                and self.reverb_s > 0 and self.reverb_mix >= 0):
            raise ConfigError(f"Style {self.name!r}: densities, pitches, decays and reverb must be positive")
        for form in self.forms:
            if not form or any(s not in SECTION_ENERGY or s in ("intro", "outro") for s in form):
                raise ConfigError(f"Style {self.name!r}: forms must list body sections of {sorted(SECTION_ENERGY)}")


STYLES: dict[str, Style] = {
    "pop": Style(
        name="pop", bpm_range=(100, 124), swing=0.0, modes=("major", "major", "mixolydian"),
        progressions=((0, 4, 5, 3), (5, 3, 0, 4), (0, 5, 3, 4), (3, 0, 4, 5)), sevenths=False,
        drums=(
            DrumGrid(kick="X.......x.......", snare="....x.......x...", hat="x...x...x...x..."),
            DrumGrid(kick="X.....x.x.......", snare="....X.......X...", hat="x.o.x.o.x.o.x.o.",
                     open_hat="..............x."),
            DrumGrid(kick="X.....x.x.x.....", snare="....X.......X...", clap="....x.......x...",
                     hat="xoxoxoxoxoxoxoxo", open_hat="......x.......x."),
        ),
        bass=("R---------------", "R-.RR-.RR-.RR-.R", "R-RRR-R5R-RRR-O5"),
        comp=("x-..x-..x-..x-..", "x-.xx-.xx-.xx-.x"), comp_voicing="chord",
        pad="saw_pad", comp_timbre="pluck", lead="square_lead", bass_timbre="saw_bass",
        melody_density=1.6, syncopation=0.35, brightness=0.75, kick_hz=52, kick_decay=0.28, snare_decay=0.16,
        sidechain=0.0, reverb_s=1.4, reverb_mix=0.22,
        forms=(("verse", "chorus", "verse", "chorus", "bridge", "chorus"),
               ("verse", "build", "chorus", "verse", "build", "chorus", "bridge", "chorus")),
    ),
    "edm": Style(
        name="edm", bpm_range=(126, 134), swing=0.0, modes=("minor",),
        progressions=((0, 5, 2, 6), (0, 6, 5, 6), (5, 6, 0, 0), (0, 3, 5, 6)), sevenths=False,
        drums=(
            DrumGrid(kick="X...x...x...x...", hat="..x...x...x...x."),
            DrumGrid(kick="X...x...x...x...", clap="....x.......x...", hat="..x...x...x...x.",
                     open_hat="..o...o...o...o."),
            DrumGrid(kick="X...x...x...x...", snare="....x.......x...", clap="....X.......X...",
                     hat="oxoxoxoxoxoxoxox", open_hat="..x...x...x...x."),
        ),
        bass=("R---------------", "..R-..R-..R-..R-", "..R-..R-..R-..O-"),
        comp=("................", "x--x--x---x--x--"), comp_voicing="chord",
        pad="supersaw", comp_timbre="supersaw", lead="saw_lead", bass_timbre="saw_bass",
        melody_density=2.0, syncopation=0.5, brightness=1.0, kick_hz=50, kick_decay=0.3, snare_decay=0.18,
        sidechain=0.7, reverb_s=1.8, reverb_mix=0.25,
        forms=(("verse", "build", "chorus", "breakdown", "build", "chorus"),
               ("build", "chorus", "breakdown", "verse", "build", "chorus")),
    ),
    "house": Style(
        name="house", bpm_range=(118, 125), swing=0.14, modes=("minor", "dorian"),
        progressions=((0, 3, 0, 3), (0, 6, 5, 6), (0, 3, 6, 2), (5, 4, 0, 0)), sevenths=True,
        drums=(
            DrumGrid(kick="X...x...x...x...", hat="..x...x...x...x."),
            DrumGrid(kick="X...x...x...x...", clap="....x.......x...", hat="o.x.o.x.o.x.o.x.",
                     open_hat="..x...x...x...x."),
            DrumGrid(kick="X...x...x...x...", clap="....X.......X...", snare="...........o....",
                     hat="oxxxoxxxoxxxoxxx", open_hat="..x...x...x...x."),
        ),
        bass=("R---------------", "..R-..R-..R-..R-", "R.R-..R-.OR-..R5"),
        comp=("..x...x...x...x.", "..x..x.x..x..x.x"), comp_voicing="chord",
        pad="warm_pad", comp_timbre="stab", lead="pluck_lead", bass_timbre="house_bass",
        melody_density=1.4, syncopation=0.6, brightness=0.8, kick_hz=48, kick_decay=0.3, snare_decay=0.14,
        sidechain=0.5, reverb_s=1.2, reverb_mix=0.2,
        forms=(("verse", "build", "chorus", "breakdown", "chorus"),
               ("verse", "chorus", "breakdown", "build", "chorus")),
    ),
    "hiphop": Style(
        name="hiphop", bpm_range=(84, 98), swing=0.22, modes=("minor", "phrygian", "dorian"),
        progressions=((0, 0, 5, 6), (0, 5, 3, 4), (0, 3, 0, 4), (5, 5, 0, 0)), sevenths=True,
        drums=(
            DrumGrid(kick="X.......x.......", snare="....x.......x...", hat="x...x...x...x..."),
            DrumGrid(kick="X......x.x......", snare="....X.......X...", hat="x..ox..ox..ox..o"),
            DrumGrid(kick="X......x.x...x..", snare="....X.......X...", clap="....x.......x...",
                     hat="x.oox.oox.oox.oo"),
        ),
        bass=("R--------------.", "R--------R-----.", "R------R.R---5-."),
        comp=("x---------------", "x-------x-------"), comp_voicing="chord",
        pad="warm_pad", comp_timbre="epiano", lead="bell", bass_timbre="808",
        melody_density=1.0, syncopation=0.3, brightness=0.45, kick_hz=46, kick_decay=0.45, snare_decay=0.2,
        sidechain=0.0, reverb_s=0.9, reverb_mix=0.15,
        forms=(("verse", "chorus", "verse", "chorus", "bridge", "chorus"),),
    ),
    "funk": Style(
        name="funk", bpm_range=(96, 112), swing=0.08, modes=("dorian", "mixolydian"),
        progressions=((0, 3, 0, 3), (0, 0, 3, 4), (0, 6, 3, 0), (1, 4, 0, 0)), sevenths=True,
        drums=(
            DrumGrid(kick="X.......x.......", snare="....x.......x...", hat="x.x.x.x.x.x.x.x."),
            DrumGrid(kick="X.......x..x....", snare="....X..o.o..X..o", hat="xoxoxoxoxoxoxoxo"),
            DrumGrid(kick="X.x.....x..x....", snare="....X..o.o..X.oo", clap="....x.......x...",
                     hat="XoxoXoxoXoxoXoxo", open_hat="......x.......x."),
        ),
        bass=("R-------R------.", "R-R-..O-R-.-O-R.", "R.ROR.O.R.5.R.O."),
        comp=("x...x.x.x...x.x.", "x.x.x.xxx.x.x.xx"), comp_voicing="chord",
        pad="organ", comp_timbre="clav", lead="square_lead", bass_timbre="pluck_bass",
        melody_density=1.8, syncopation=0.7, brightness=0.7, kick_hz=55, kick_decay=0.22, snare_decay=0.13,
        sidechain=0.0, reverb_s=0.8, reverb_mix=0.15,
        forms=(("verse", "chorus", "verse", "chorus", "bridge", "chorus"),
               ("verse", "verse", "chorus", "bridge", "chorus")),
    ),
    "rock": Style(
        name="rock", bpm_range=(112, 140), swing=0.0, modes=("major", "mixolydian", "minor"),
        progressions=((0, 6, 3, 0), (0, 3, 4, 4), (5, 3, 0, 4), (0, 4, 5, 3)), sevenths=False,
        drums=(
            DrumGrid(kick="X.......x.......", snare="....x.......x...", hat="x.x.x.x.x.x.x.x."),
            DrumGrid(kick="X.......x.x.....", snare="....X.......X...", hat="X.x.X.x.X.x.X.x."),
            DrumGrid(kick="X.x.....x.x.....", snare="....X.......X...", hat="X.x.X.x.X.x.X.x.",
                     open_hat="x...x...x...x..."),
        ),
        bass=("R-------R-------", "R-R-R-R-R-R-R-R-", "R-R-R-R-R-R-O-R-"),
        comp=("x-------x-------", "x-x-x-x-x-x-x-x-"), comp_voicing="power",
        pad="organ", comp_timbre="power", lead="guitar_lead", bass_timbre="drive_bass",
        melody_density=1.5, syncopation=0.3, brightness=0.9, kick_hz=58, kick_decay=0.2, snare_decay=0.22,
        sidechain=0.0, reverb_s=1.1, reverb_mix=0.18,
        forms=(("verse", "chorus", "verse", "chorus", "bridge", "chorus"),
               ("verse", "verse", "chorus", "verse", "chorus", "bridge", "chorus")),
    ),
    "ballad": Style(
        name="ballad", bpm_range=(66, 80), swing=0.0, modes=("major", "minor"),
        progressions=((0, 5, 3, 4), (0, 4, 5, 3), (3, 4, 0, 5), (0, 2, 3, 4)), sevenths=True,
        drums=(
            DrumGrid(kick="X.......x.......", snare="....o.......o...", hat="x...x...x...x..."),
            DrumGrid(kick="X.......x.......", snare="....x.......x...", hat="x...x...x...x..."),
            DrumGrid(kick="X.....o.x.......", snare="....X.......X...", hat="x.o.x.o.x.o.x.o.",
                     open_hat="..............o."),
        ),
        bass=("R---------------", "R-------5-------", "R-------R---5---"),
        comp=("a---a---a---a---", "a---a-a-a---a-a-"), comp_voicing="arp",
        pad="strings", comp_timbre="piano", lead="flute", bass_timbre="sine_bass",
        melody_density=0.9, syncopation=0.15, brightness=0.4, kick_hz=50, kick_decay=0.32, snare_decay=0.22,
        sidechain=0.0, reverb_s=2.2, reverb_mix=0.32,
        forms=(("verse", "chorus", "verse", "chorus", "bridge", "chorus"),),
    ),
}


@dataclass(frozen=True)
class Section:
    """A section of a song: whole bars ``[start_bar, start_bar + n_bars)``.

    Attributes:
        name: one of :data:`SECTION_ENERGY`'s keys (``intro``, ``verse``, ``build``, ``chorus``,
            ``bridge``, ``breakdown``, ``outro``).
        start_s: start time (s), a downbeat.
        end_s: end time (s), the next section's start (or the end of the last bar).
        energy: loudness and density in ``[0, 1]``.
        start_bar: index of the first bar.
        n_bars: number of bars (>= 1).
    """

    name: str
    start_s: float
    end_s: float
    energy: float
    start_bar: int
    n_bars: int


@dataclass(frozen=True, eq=False)
class Song:
    """A generated song and its ground truth (arrays are read-only).

    Attributes:
        audio: float32 ``(n_samples, 2)`` stereo samples in ``[-PEAK, PEAK]``.
        sr: sample rate (Hz).
        bpm: tempo (BPM).
        style: the style's name.
        seed: the seed it was generated from.
        key: tonic and mode, e.g. ``"F# minor"``.
        beat_times: float64 ``(n_beats,)`` beat start times (s), ``k * 60 / bpm``.
        downbeat_times: float64 ``(n_bars [+ 1],)`` bar starts (s), ``beat_times[::4]``.
        phrase_times: float64, phrase starts (s): every :data:`PHRASE_BARS` bars from each section start.
        sections: the arrangement, covering the whole bars in order.
    """

    audio: np.ndarray
    sr: int
    bpm: float
    style: str
    seed: int
    key: str
    beat_times: np.ndarray
    downbeat_times: np.ndarray
    phrase_times: np.ndarray
    sections: tuple[Section, ...]

    @property
    def duration_s(self) -> float:
        """Length of the audio in seconds (``n_samples / sr``)."""
        return self.audio.shape[0] / float(self.sr)

    @property
    def n_bars(self) -> int:
        """Number of whole bars covered by the sections."""
        return sum(s.n_bars for s in self.sections)

    @property
    def mono(self) -> np.ndarray:
        """float32 ``(n_samples,)`` mono mix (mean of the two channels), e.g. for the beat tracker."""
        return self.audio.mean(axis=1, dtype=np.float32)


# --------------------------------------------------------------------------------------------------
# Public API
# --------------------------------------------------------------------------------------------------


def generate_song(
    *, duration_s: float, seed: int, style: str | Style = "pop", bpm: float | None = None, sr: int = 44100
) -> Song:
    """Render a song: drums, bass, pads, comping chords and a lead melody, arranged in sections.

    Args:
        duration_s: length of the song (s); at least one bar at the tempo, at most
            :data:`MAX_DURATION_S`. The audio has ``round(duration_s * sr)`` samples.
        seed: non-negative integer; the same arguments always give the same song.
        style: a key of :data:`STYLES` or a custom :class:`Style`.
        bpm: tempo in :data:`BPM_RANGE`; ``None`` draws an integer tempo from the style's
            ``bpm_range``.
        sr: sample rate in :data:`SR_RANGE` (Hz).

    Returns:
        A :class:`Song` (module docstring for the conventions of its ground truth).

    Raises:
        ConfigError: ``duration_s`` not positive, shorter than one bar or too long; unknown
            ``style`` (the message lists the known ones); ``bpm`` outside :data:`BPM_RANGE`; bad
            ``seed`` or ``sr``.
    """
    st = _resolve_style(style)
    seed = _check_seed(seed)
    sr = _check_sr(sr)
    if isinstance(duration_s, bool) or not isinstance(duration_s, (int, float, np.integer, np.floating)):
        raise ConfigError(f"duration_s must be a positive number of seconds, got {duration_s!r}")
    duration = float(duration_s)
    if not (math.isfinite(duration) and duration > 0):
        raise ConfigError(f"duration_s must be a positive finite number of seconds, got {duration_s!r}")
    if duration > MAX_DURATION_S:
        raise ConfigError(f"duration_s must be at most {MAX_DURATION_S:g} s, got {duration_s!r}")

    streams = np.random.SeedSequence([seed, zlib.crc32(st.name.encode("utf-8"))]).spawn(4)
    rng_plan, rng_melody, rng_drums, rng_tone = (np.random.default_rng(s) for s in streams)
    if bpm is None:
        lo, hi = st.bpm_range
        tempo = float(rng_plan.integers(int(math.ceil(lo)), int(math.floor(hi)) + 1))
    else:
        if isinstance(bpm, bool) or not isinstance(bpm, (int, float, np.integer, np.floating)):
            raise ConfigError(f"bpm must be a number of beats per minute or None, got {bpm!r}")
        tempo = float(bpm)
        if not (math.isfinite(tempo) and BPM_RANGE[0] <= tempo <= BPM_RANGE[1]):
            raise ConfigError(f"bpm must lie within [{BPM_RANGE[0]:g}, {BPM_RANGE[1]:g}] BPM, got {bpm!r}")
    beat_s = 60.0 / tempo
    bar_s = BEATS_PER_BAR * beat_s
    n_bars = int(math.floor(duration / bar_s + 1e-9))
    if n_bars < 1:
        raise ConfigError(
            f"duration_s={duration_s!r} is shorter than one bar ({bar_s:.3f} s at {tempo:g} BPM); "
            f"ask for at least {bar_s:.3f} s"
        )
    n_samples = int(round(duration * sr))
    end_bars_s = n_bars * bar_s
    ending = duration - end_bars_s >= ENDING_MIN_S

    tonic = int(rng_plan.integers(0, 12))
    mode = st.modes[int(rng_plan.integers(0, len(st.modes)))]
    plan = _plan_sections(n_bars, st, rng_plan)
    sections = tuple(
        Section(name=name, start_s=b0 * bar_s, end_s=(b0 + nb) * bar_s, energy=e, start_bar=b0, n_bars=nb)
        for name, b0, nb, e in plan
    )
    progs = _section_progressions(st, rng_plan)

    ctx = _Context(st=st, sr=sr, n=n_samples, bpm=tempo, tonic=tonic, mode=MODES[mode], sections=sections,
                   progs=progs, ending=ending, end_bars_s=end_bars_s)
    audio = _render(ctx, rng_melody=rng_melody, rng_drums=rng_drums, rng_tone=rng_tone)

    n_beats = n_bars * BEATS_PER_BAR + (1 if ending else 0)
    beat_times = np.arange(n_beats, dtype=np.float64) * beat_s
    downbeat_times = beat_times[::BEATS_PER_BAR].copy()
    phrase_bars = sorted({s.start_bar + k for s in sections for k in range(0, s.n_bars, PHRASE_BARS)})
    phrase_times = np.asarray(phrase_bars, dtype=np.float64) * bar_s
    for arr in (audio, beat_times, downbeat_times, phrase_times):
        arr.setflags(write=False)
    return Song(audio=audio, sr=sr, bpm=tempo, style=st.name, seed=seed, key=f"{NOTE_NAMES[tonic]} {mode}",
                beat_times=beat_times, downbeat_times=downbeat_times, phrase_times=phrase_times, sections=sections)


def song_metadata(song: Song) -> dict[str, Any]:
    """The ground truth of a song as a JSON-able dict (plain floats, ints, strings and lists).

    Keys: ``format`` (``"choreocam-song/1"``), ``style``, ``bpm``, ``seed``, ``key``, ``sr``,
    ``n_samples``, ``duration_s``, ``beats_per_bar``, ``phrase_bars``, ``n_bars``, ``beat_times``,
    ``downbeat_times``, ``phrase_times`` (seconds) and ``sections`` (a list of dicts with the
    :class:`Section` fields).

    Raises:
        ConfigError: ``song`` is not a :class:`Song`.
    """
    if not isinstance(song, Song):
        raise ConfigError(f"song_metadata needs a Song, got {type(song).__name__}")
    return {
        "format": "choreocam-song/1",
        "style": song.style,
        "bpm": float(song.bpm),
        "seed": int(song.seed),
        "key": song.key,
        "sr": int(song.sr),
        "n_samples": int(song.audio.shape[0]),
        "duration_s": float(song.duration_s),
        "beats_per_bar": BEATS_PER_BAR,
        "phrase_bars": PHRASE_BARS,
        "n_bars": int(song.n_bars),
        "beat_times": [float(t) for t in song.beat_times],
        "downbeat_times": [float(t) for t in song.downbeat_times],
        "phrase_times": [float(t) for t in song.phrase_times],
        "sections": [
            {"name": s.name, "start_s": float(s.start_s), "end_s": float(s.end_s), "energy": float(s.energy),
             "start_bar": int(s.start_bar), "n_bars": int(s.n_bars)}
            for s in song.sections
        ],
    }


def write_song(song: Song, path: PathLike, *, subtype: str = "PCM_16", inputs: tuple[PathLike, ...] = ()) -> Path:
    """Write a song's audio as a stereo WAV file, atomically (temporary file, then rename).

    Args:
        song: the song.
        path: destination ``.wav`` path; its folder must exist. An existing file is replaced.
        subtype: ``"PCM_16"``, ``"PCM_24"`` or ``"FLOAT"`` (32-bit float).
        inputs: files that must not be overwritten (e.g. the files this song is written beside).

    Returns:
        The destination path.

    Raises:
        ConfigError: ``song`` is not a :class:`Song` or ``subtype`` is unknown.
        UsageError: ``path`` is one of ``inputs``, or its folder does not exist.
    """
    import soundfile  # noqa: PLC0415 - only needed to write files

    if not isinstance(song, Song):
        raise ConfigError(f"write_song needs a Song, got {type(song).__name__}")
    if subtype not in _SUBTYPES:
        raise ConfigError(f"subtype must be one of {', '.join(_SUBTYPES)}, got {subtype!r}")
    ensure_distinct(path, *inputs)
    audio = np.asarray(song.audio, dtype=np.float32)
    buf = io.BytesIO()  # encoded in memory: soundfile turns a failed file write (full disk) into an assertion
    soundfile.write(buf, audio, song.sr, subtype=subtype, format="WAV")
    return atomic_write_bytes(path, buf.getbuffer())


# --------------------------------------------------------------------------------------------------
# Validation helpers
# --------------------------------------------------------------------------------------------------


def _resolve_style(style: str | Style) -> Style:
    if isinstance(style, Style):
        return style
    if isinstance(style, str) and style in STYLES:
        return STYLES[style]
    raise ConfigError(f"unknown style {style!r}; known styles: {', '.join(sorted(STYLES))}")


def _check_seed(seed: int) -> int:
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ConfigError(f"seed must be a non-negative integer, got {seed!r}")
    return int(seed)


def _check_sr(sr: int) -> int:
    if isinstance(sr, bool) or not isinstance(sr, (int, np.integer)) or not SR_RANGE[0] <= sr <= SR_RANGE[1]:
        raise ConfigError(f"sr must be an integer sample rate in [{SR_RANGE[0]}, {SR_RANGE[1]}] Hz, got {sr!r}")
    return int(sr)


# --------------------------------------------------------------------------------------------------
# Arrangement
# --------------------------------------------------------------------------------------------------


def _plan_sections(n_bars: int, st: Style, rng: np.random.Generator) -> list[tuple[str, int, int, float]]:
    """``(name, start_bar, n_bars, energy)`` for whole bars ``[0, n_bars)``."""
    if n_bars >= 24:
        edge = 4
    elif n_bars >= 10:
        edge = 2
    elif n_bars >= 5:
        edge = 1
    else:
        edge = 0
    body = n_bars - 2 * edge
    unit = 8 if body >= 32 else 4 if body >= 8 else 2 if body >= 4 else 1
    form = st.forms[int(rng.integers(0, len(st.forms)))]
    # After the form, its part after the first chorus repeats (verse-chorus-bridge-chorus ...).
    first = form.index("chorus") if "chorus" in form else 0
    repeat = form[first + 1:] or form
    names: list[tuple[str, int]] = []
    left, i = body, 0
    while left > 0:
        name = form[i] if i < len(form) else repeat[(i - len(form)) % len(repeat)]
        want = max(1, unit // 2) if name == "build" else unit
        length = min(want, left)
        if 0 < left - length < max(1, unit // 2):  # a remainder shorter than half a phrase joins this section
            length = left
        names.append((name, length))
        left -= length
        i += 1
    if len(names) >= 2 and names[-1][0] != "chorus":  # the body ends on a chorus
        if names[-2][0] == "chorus" and names[-1][1] <= max(1, unit // 2):
            names[-2:] = [("chorus", names[-2][1] + names[-1][1])]
        else:
            names[-1] = ("chorus", names[-1][1])
    plan_names = ([("intro", edge)] if edge else []) + names + ([("outro", edge)] if edge else [])
    out, bar, chorus_seen = [], 0, 0
    for name, length in plan_names:
        energy = SECTION_ENERGY[name] + float(rng.uniform(-_ENERGY_JITTER, _ENERGY_JITTER))
        if name == "chorus":
            energy += _CHORUS_RISE * chorus_seen
            chorus_seen += 1
        out.append((name, bar, length, float(np.clip(energy, 0.0, 1.0))))
        bar += length
    return out


def _section_progressions(st: Style, rng: np.random.Generator) -> dict[str, tuple[int, ...]]:
    """Chord progression (scale degrees, one per bar, cycled) for each section name."""
    k = len(st.progressions)
    verse = st.progressions[int(rng.integers(0, k))]
    chorus = verse if rng.random() < 0.4 else st.progressions[int(rng.integers(0, k))]
    bridge = st.progressions[int(rng.integers(0, k))]
    return {"intro": chorus, "verse": verse, "build": verse, "chorus": chorus, "bridge": bridge,
            "breakdown": chorus, "outro": chorus}


def _level(energy: float) -> int:
    """Pattern level of an energy: 0 low, 1 mid, 2 high."""
    return 0 if energy < _LEVEL_MID else 1 if energy < _LEVEL_HIGH else 2


def _parse_grid(grid: str) -> list[tuple[int, int, str]]:
    """``(step, length_in_steps, char)`` of each event of a grid (``-`` holds, ``.`` rests)."""
    events: list[tuple[int, int, str]] = []
    for step, ch in enumerate(grid):
        if ch == "-" and events and events[-1][0] + events[-1][1] == step:
            s, length, c = events[-1]
            events[-1] = (s, length + 1, c)
        elif ch not in "-.":
            events.append((step, 1, ch))
    return events


# --------------------------------------------------------------------------------------------------
# Rendering context, harmony and melody
# --------------------------------------------------------------------------------------------------


@dataclass
class _Context:
    st: Style
    sr: int
    n: int
    bpm: float
    tonic: int
    mode: tuple[int, ...]
    sections: tuple[Section, ...]
    progs: dict[str, tuple[int, ...]]
    ending: bool
    end_bars_s: float

    @property
    def step_s(self) -> float:
        return 60.0 / self.bpm / STEPS_PER_BEAT

    @property
    def bar_s(self) -> float:
        return 60.0 / self.bpm * BEATS_PER_BAR

    def time(self, bar: int, step: float) -> float:
        """Start time (s) of sixteenth ``step`` of ``bar``, swing applied to odd steps."""
        swing = self.st.swing if int(step) % 2 == 1 else 0.0
        return bar * self.bar_s + (step + swing) * self.step_s

    def bars(self) -> Iterator[tuple[int, Section, int, int]]:
        """``(bar, section, bar_in_section, chord_degree)`` for every bar."""
        for sec in self.sections:
            prog = self.progs[sec.name]
            for k in range(sec.n_bars):
                yield sec.start_bar + k, sec, k, prog[k % len(prog)]

    def chord_degrees(self, root: int) -> list[int]:
        """Scale degrees (0-based, may exceed 6) of the diatonic chord on ``root``."""
        return [root, root + 2, root + 4] + ([root + 6] if self.st.sevenths else [])

    def midi(self, degree: int, base: int) -> int:
        """MIDI note of scale ``degree`` (any integer) above the tonic in the octave starting at ``base``."""
        octave, d = divmod(degree, 7)
        return base + self.tonic + self.mode[d] + 12 * octave


def _hz(midi: float) -> float:
    return 440.0 * 2.0 ** ((midi - 69.0) / 12.0)


def _voicing(ctx: _Context, root: int, previous: list[int] | None, center: int = 62) -> list[int]:
    """Close chord voicing near ``center`` with smooth voice leading from ``previous``."""
    pcs = sorted(ctx.midi(d, 48) for d in ctx.chord_degrees(root))
    best, best_cost = pcs, math.inf
    for inv in range(len(pcs)):
        notes = pcs[inv:] + [p + 12 for p in pcs[:inv]]
        shift = 12 * round((center - float(np.mean(notes))) / 12.0)
        notes = [p + shift for p in notes]
        cost = abs(float(np.mean(notes)) - center) * 0.5
        if previous is not None and len(previous) == len(notes):
            cost += float(np.abs(np.asarray(notes) - np.asarray(previous)).sum())
        if cost < best_cost:
            best, best_cost = notes, cost
    return best


_CELLS = (  # one beat of melody rhythm: (cell, notes, syncopated)
    ("x---", 1, False), ("x-x-", 2, False), ("x-xx", 3, False), ("xxx-", 3, False),
    ("..x-", 1, True), ("x..x", 2, True), (".x-x", 2, True), ("x--x", 2, True), ("....", 0, False),
)


def _melody_phrase(
    ctx: _Context, rng: np.random.Generator, prog: tuple[int, ...], *, density: float, lo: int, hi: int
) -> list[tuple[int, int, int]]:
    """A 4-bar phrase: a 2-bar motif, repeated with re-harmonised strong beats and a new ending.

    Returns ``(step_in_phrase, length_steps, scale_degree)`` events (``step`` counts sixteenths from
    the phrase start; degrees are relative to the tonic, clipped to ``[lo, hi]``).
    """
    counts = np.array([c[1] for c in _CELLS], dtype=np.float64)
    sync = np.array([c[2] for c in _CELLS])
    weights = np.exp(-1.5 * np.abs(counts - density)) * np.where(sync, 0.3 + ctx.st.syncopation, 1.0)
    weights[-1] = 0.15  # rests now and then
    weights /= weights.sum()

    def rhythm(n_beats: int, breathe: bool) -> str:
        idx = rng.choice(len(_CELLS), size=n_beats, p=weights)
        cells = [_CELLS[i][0] for i in idx]
        if breathe:  # the motif ends on a held note or a rest
            cells[-1] = "x---" if rng.random() < 0.6 else "...."
        return "".join(cells)

    def snap(deg: int, root: int) -> int:
        tones = {d % 7 for d in ctx.chord_degrees(root)}
        cands = [d for d in range(lo, hi + 1) if d % 7 in tones]
        return min(cands, key=lambda d: (abs(d - deg), d))

    half = 2 * BEATS_PER_BAR
    motif_grid = rhythm(half, breathe=True)
    events = [(s, n, "x") for s, n, _ in _parse_grid(motif_grid)]
    notes: list[tuple[int, int, int]] = []
    deg = int(rng.integers(lo + (hi - lo) // 3, hi - (hi - lo) // 3 + 1))
    for step, length, _ in events:
        root = prog[(step // STEPS_PER_BAR) % len(prog)]
        if step % STEPS_PER_BEAT == 0:
            deg = snap(deg + int(rng.choice([-1, 0, 1])), root)
        else:
            deg = int(np.clip(deg + int(rng.choice([-2, -1, -1, 1, 1, 2])), lo, hi))
        notes.append((step, length, deg))
    # second half: same rhythm and contour, strong beats re-snapped to the new chords, new last beat
    offset = half * STEPS_PER_BEAT
    ending_start = offset + (half - 1) * STEPS_PER_BEAT
    second = [(s + offset, n, d) for s, n, d in notes if s + offset < ending_start]
    second = [(s, n, snap(d, prog[(s // STEPS_PER_BAR) % len(prog)]) if s % STEPS_PER_BEAT == 0 else d)
              for s, n, d in second]
    last_root = prog[(ending_start // STEPS_PER_BAR) % len(prog)]
    target = min(range(lo, hi + 1), key=lambda d: (d % 7 != last_root % 7, abs(d - (lo + hi) // 2)))
    second.append((ending_start, STEPS_PER_BEAT, target))
    return notes + second


# --------------------------------------------------------------------------------------------------
# Oscillators, envelopes and notes
# --------------------------------------------------------------------------------------------------


def _polyblep(ph: np.ndarray, dt: np.ndarray | float) -> np.ndarray:
    """PolyBLEP residual for a unit downward step at phase 0 (Välimäki & Huovilainen 2007)."""
    dt = np.broadcast_to(np.asarray(dt, dtype=np.float64), ph.shape)
    out = np.zeros_like(ph)
    m = ph < dt
    x = ph[m] / dt[m]
    out[m] = x + x - x * x - 1.0
    m = ph > 1.0 - dt
    x = (ph[m] - 1.0) / dt[m]
    out[m] = x * x + x + x + 1.0
    return out


def _wave(timbre: Timbre, phase: np.ndarray, dt: np.ndarray | float, t: np.ndarray) -> np.ndarray:
    """One oscillator over ``phase`` (cycles, unwrapped), ``dt`` = cycles per sample."""
    ph = np.mod(phase, 1.0)
    w = timbre.wave
    if w == "sine":
        return np.sin(2 * np.pi * ph)
    if w == "triangle":
        return 1.0 - 4.0 * np.abs(ph - 0.5)
    if w == "organ":
        return (np.sin(2 * np.pi * ph) + 0.5 * np.sin(4 * np.pi * ph) + 0.25 * np.sin(6 * np.pi * ph)) / 1.4
    if w == "fm":
        index = timbre.fm_index * (np.exp(-t / timbre.pluck) if timbre.pluck > 0 else 1.0)
        return np.sin(2 * np.pi * ph + index * np.sin(2 * np.pi * np.mod(phase * timbre.fm_ratio, 1.0)))
    if w == "saw":
        y = 2.0 * ph - 1.0 - _polyblep(ph, dt)
    elif w == "square":
        y = np.where(ph < 0.5, 1.0, -1.0) + _polyblep(ph, dt) - _polyblep(np.mod(ph + 0.5, 1.0), dt)
    else:  # pulse, 25 % duty
        y = np.where(ph < 0.25, 1.0, -1.0) + _polyblep(ph, dt) - _polyblep(np.mod(ph + 0.75, 1.0), dt) - 0.5
    if timbre.pluck > 0:
        dark = 1.0 - 4.0 * np.abs(ph - 0.5)
        b = 0.15 + 0.85 * np.exp(-t / timbre.pluck)
        y = dark + (y - dark) * b
    return y


def _envelope(timbre: Timbre, t: np.ndarray, gate: float) -> np.ndarray:
    """ADSR: linear attack, exponential decay to sustain, linear release after ``gate`` seconds."""
    a = timbre.attack
    env = np.where(t < a, t / a, timbre.sustain + (1.0 - timbre.sustain) * np.exp(-(t - a) / timbre.decay))
    if timbre.release > 0:
        env = env * np.clip(1.0 - (t - gate) / timbre.release, 0.0, 1.0)
    else:
        env = env * (t < gate)
    return env


def _note(timbre: Timbre, freq: float, gate: float, sr: int, rng: np.random.Generator) -> np.ndarray:
    """One note (float64 samples): unison voices, vibrato, envelope, drive, at amplitude ``gain``."""
    length = max(1, int(round((gate + timbre.release) * sr)))
    t = np.arange(length, dtype=np.float64) / sr
    out = np.zeros(length, dtype=np.float64)
    nv = timbre.voices
    if timbre.vibrato_cents > 0:  # f(t) = f (1 + c v(t)), c = ln 2 * cents / 1200 (first order of 2**(cents/1200))
        c = math.log(2.0) * timbre.vibrato_cents / 1200.0
        vib = np.minimum(t / 0.3, 1.0) * np.sin(2 * np.pi * timbre.vibrato_hz * t)
        warped = t + c * np.cumsum(vib) / sr  # seconds of "phase time": phase = f * warped
        rate = 1.0 + c * vib  # instantaneous frequency / f
    else:
        warped, rate = t, None
    for v in range(nv):
        cents = timbre.detune_cents * ((2 * v - (nv - 1)) / (nv - 1) if nv > 1 else 0.0)
        f = freq * 2.0 ** (cents / 1200.0)
        phase0 = float(rng.random()) if nv > 1 else 0.0
        dt = f / sr if rate is None else (f / sr) * rate
        out += _wave(timbre, phase0 + f * warped, dt, t)
    if nv > 1:
        out /= math.sqrt(nv)
    if timbre.drive > 0:
        out = np.tanh(timbre.drive * out) / math.tanh(timbre.drive)
    out *= _envelope(timbre, t, gate)
    out *= timbre.gain
    return out


def _render_notes(
    notes: list[tuple[float, float, float, float]], timbre: Timbre, n: int, sr: int, rng: np.random.Generator
) -> np.ndarray:
    """Sum of ``(start_s, gate_s, midi, velocity)`` notes into a float64 ``(n,)`` track.

    Notes with the same pitch and gate (to 0.1 ms) are rendered once and reused, like a sampler: the
    chord progressions and motifs repeat, so a song needs only a few hundred distinct notes.
    """
    track = np.zeros(n, dtype=np.float64)
    cache: dict[tuple[float, int], np.ndarray] = {}
    for start, gate, midi, vel in notes:
        s0 = int(round(start * sr))
        freq = _hz(midi)
        if s0 >= n or freq >= 0.45 * sr:
            continue
        key = (float(midi), int(round(gate * 1e4)))
        y = cache.get(key)
        if y is None:
            y = cache[key] = _note(timbre, freq, key[1] * 1e-4, sr, rng)
        m = min(y.shape[0], n - s0)
        track[s0:s0 + m] += vel * y[:m]
    return track


# --------------------------------------------------------------------------------------------------
# Drums
# --------------------------------------------------------------------------------------------------


def _filtered_noise(
    rng: np.random.Generator, length: int, sr: int, band: tuple[float | None, float | None]
) -> np.ndarray:
    """White noise band-limited by 2nd-order Butterworth high-pass ``band[0]`` / low-pass ``band[1]``."""
    x = rng.standard_normal(length)
    lo, hi = band
    nyq = sr / 2.0
    if lo is not None and lo < 0.9 * nyq:
        x = signal.sosfilt(signal.butter(2, lo, btype="highpass", fs=sr, output="sos"), x)
    if hi is not None and hi < 0.9 * nyq:
        x = signal.sosfilt(signal.butter(2, hi, btype="lowpass", fs=sr, output="sos"), x)
    return x


def _normalise(x: np.ndarray) -> np.ndarray:
    peak = float(np.abs(x).max())
    return x / peak if peak > 0 else x


def _drum_kit(st: Style, sr: int, rng: np.random.Generator) -> dict[str, list[np.ndarray]]:
    """Drum samples (peak 1, float64), a few noise variants each so repeated hits are not identical."""
    def t_of(seconds: float) -> np.ndarray:
        return np.arange(int(seconds * sr), dtype=np.float64) / sr

    kit: dict[str, list[np.ndarray]] = {}
    for name, low, decay in (("kick", 1.0, 1.0), ("kick_accent", _ACCENT_KICK_PITCH, _ACCENT_KICK_DECAY)):
        t = t_of(st.kick_decay * decay * 6)
        f = st.kick_hz * low * (1.0 + 2.5 * np.exp(-t / 0.03))  # pitch sweep down to kick_hz
        body = np.sin(2 * np.pi * np.cumsum(f) / sr) * np.exp(-t / (st.kick_decay * decay))
        click = _filtered_noise(rng, t.size, sr, (1500.0, 8000.0)) * np.exp(-t / 0.003)
        kick = np.tanh(1.6 * (body + 0.15 * _normalise(click))) * np.minimum(t / 0.0008, 1.0)
        kit[name] = [_normalise(kick)]
    snares, claps, hats, opens, crashes = [], [], [], [], []
    for _ in range(3):
        t = t_of(st.snare_decay * 5)
        tone = (np.sin(2 * np.pi * 238 * t) + 0.6 * np.sin(2 * np.pi * 410 * t)) * np.exp(-t / 0.04)
        noise = _normalise(_filtered_noise(rng, t.size, sr, (1200.0, 9000.0))) * np.exp(-t / st.snare_decay)
        snares.append(_normalise(0.5 * tone + noise) * np.minimum(t / 0.0005, 1.0))
        t = t_of(0.35)
        bursts = sum(np.exp(-np.clip(t - d, 0, None) / 0.006) * (t >= d) for d in (0.0, 0.009, 0.019))
        tail = np.exp(-np.clip(t - 0.028, 0, None) / 0.09) * (t >= 0.028)
        claps.append(_normalise(_filtered_noise(rng, t.size, sr, (900.0, 5500.0)) * (0.8 * bursts + tail)))
        metal_f = np.array([205.3, 304.4, 369.6, 522.7, 540.0, 800.0]) * 4.0
        for bucket, dur, dec in ((hats, 0.25, 0.035), (opens, 1.2, 0.22), (crashes, 3.0, 0.8)):
            t = t_of(dur)
            metal = np.sign(np.sin(2 * np.pi * metal_f[:, None] * t[None, :] + rng.random((6, 1)) * 6.28)).sum(0)
            hp = 7000.0 if bucket is not crashes else 4000.0
            src = _filtered_noise(rng, t.size, sr, (hp, None)) + 0.25 * _normalise(metal)
            src = signal.sosfilt(signal.butter(2, min(hp, 0.8 * sr / 2), btype="highpass", fs=sr, output="sos"), src)
            bucket.append(_normalise(src * np.exp(-t / dec) * np.minimum(t / 0.0005, 1.0)))
    kit.update(snare=snares, clap=claps, hat=hats, open_hat=opens, crash=crashes)
    return kit


_DRUM_MIX = {  # drum: (level, pan in [-1, 1], reverb send)
    "kick": (1.0, 0.0, 0.0),
    "kick_accent": (1.0, 0.0, 0.0),
    "snare": (0.62, 0.05, 0.25),
    "clap": (0.5, -0.12, 0.3),
    "hat": (0.2, 0.3, 0.05),
    "open_hat": (0.16, 0.35, 0.1),
    "crash": (0.22, -0.3, 0.2),
}


def _drum_hits(ctx: _Context, rng: np.random.Generator) -> list[tuple[str, float, float]]:
    """``(drum, time_s, velocity)`` of every drum hit of the song."""
    hits: list[tuple[str, float, float]] = []
    sections = ctx.sections
    for bar, sec, k, _ in ctx.bars():
        level = _level(sec.energy)
        grid = ctx.st.drums[level]
        idx = sections.index(sec)
        nxt = sections[idx + 1] if idx + 1 < len(sections) else None
        last_bar = k == sec.n_bars - 1
        patterns = {"kick": grid.kick, "snare": grid.snare, "clap": grid.clap, "hat": grid.hat,
                    "open_hat": grid.open_hat}
        if sec.name == "build":  # snare roll: eighths, then sixteenths in the second half, getting louder
            frac = k / max(1, sec.n_bars)
            roll = "x.x.x.x.x.x.x.x." if frac < 0.5 else "xxxxxxxxxxxxxxxx"
            patterns["snare"] = roll
            patterns["clap"] = "." * STEPS_PER_BAR
        elif last_bar and nxt is not None and nxt.energy > sec.energy + 0.15:  # fill into a louder section
            patterns["snare"] = patterns["snare"][:12] + "oxxX"
        for drum, grid_str in patterns.items():
            for step, ch in enumerate(grid_str):
                if ch == ".":
                    continue
                vel = _VELOCITY[ch]
                if sec.name == "build" and drum == "snare":
                    vel = 0.35 + 0.65 * (k * STEPS_PER_BAR + step) / (sec.n_bars * STEPS_PER_BAR)
                t = ctx.time(bar, step)
                if drum != "kick":
                    vel *= 1.0 + 0.08 * float(rng.standard_normal())
                    if drum in ("hat", "open_hat"):
                        t += 0.0006 * float(rng.standard_normal())
                name = "kick_accent" if drum == "kick" and ch == "X" else drum
                hits.append((name, max(t, 0.0), float(np.clip(vel, 0.05, 1.2))))
        if k == 0 and (sec.name == "chorus" or (idx > 0 and sections[idx - 1].name == "build")):
            hits.append(("crash", ctx.time(bar, 0), 0.9))
    if ctx.ending:
        hits += [("kick_accent", ctx.end_bars_s, 1.0), ("crash", ctx.end_bars_s, 1.0)]
    return hits


# --------------------------------------------------------------------------------------------------
# Mixing
# --------------------------------------------------------------------------------------------------


class _Bus:
    """Stereo dry bus plus a mono reverb send (float32)."""

    def __init__(self, n: int, sr: int) -> None:
        self.dry = np.zeros((2, n), dtype=np.float32)
        self.send = np.zeros(n, dtype=np.float32)
        self.sr = sr

    def add(self, track: np.ndarray, *, level: float, pan: float, send: float, width_ms: float = 0.0) -> None:
        theta = (pan + 1.0) * math.pi / 4.0
        gl, gr = math.cos(theta) * math.sqrt(2.0) * level, math.sin(theta) * math.sqrt(2.0) * level
        self.dry[0] += (gl * track).astype(np.float32)
        if width_ms > 0:  # Haas widening: the right channel hears a slightly delayed copy
            d = int(width_ms * 1e-3 * self.sr)
            delayed = np.concatenate([np.zeros(d), track[:-d]]) if d > 0 else track
            self.dry[1] += (gr * (0.5 * track + 0.5 * delayed)).astype(np.float32)
        else:
            self.dry[1] += (gr * track).astype(np.float32)
        if send > 0:
            self.send += (send * level * track).astype(np.float32)

    def add_hit(self, sample: np.ndarray, start: int, *, gain: float, pan: float, send: float) -> None:
        n = self.send.shape[0]
        if start >= n:
            return
        m = min(sample.shape[0], n - start)
        theta = (pan + 1.0) * math.pi / 4.0
        s = sample[:m] * gain
        self.dry[0, start:start + m] += s * (math.cos(theta) * math.sqrt(2.0))
        self.dry[1, start:start + m] += s * (math.sin(theta) * math.sqrt(2.0))
        if send > 0:
            self.send[start:start + m] += s * send


def _energy_curve(ctx: _Context) -> np.ndarray:
    """Per-sample section energy (float32 ``(n,)``): held per section, builds ramp up, 30 ms joins."""
    xs, ys = [0.0], [ctx.sections[0].energy]
    ramp = 0.03
    for i, sec in enumerate(ctx.sections):
        nxt = ctx.sections[i + 1].energy if i + 1 < len(ctx.sections) else sec.energy
        xs += [sec.start_s + (ramp if i else 0.0)]
        ys += [sec.energy]
        if sec.name == "build":
            xs += [sec.end_s]
            ys += [max(nxt, sec.energy)]
        else:
            xs += [sec.end_s]
            ys += [sec.energy]
    times = np.arange(ctx.n, dtype=np.float64) / ctx.sr
    return np.interp(times, xs, ys).astype(np.float32)


def _sidechain(kick_starts: np.ndarray, n: int, sr: int, depth: float) -> np.ndarray:
    """Gain that ducks by ``depth`` right after each kick and recovers in ~0.15 s (float32 ``(n,)``)."""
    if depth <= 0 or kick_starts.size == 0:
        return np.ones(n, dtype=np.float32)
    idx = np.arange(n)
    last = np.searchsorted(kick_starts, idx, side="right") - 1
    since = np.where(last >= 0, idx - kick_starts[np.clip(last, 0, None)], 10 * sr) / sr
    duck = (1.0 - np.exp(-since / 0.004)) * np.exp(-since / 0.12)
    return (1.0 - depth * duck).astype(np.float32)


def _brighten(track: np.ndarray, energy: np.ndarray, cutoff: float, sr: int) -> np.ndarray:
    """Cross-fade a low-passed copy (at ``cutoff`` Hz) into the track where the energy is low."""
    cutoff = min(cutoff, 0.45 * sr)
    dark = signal.sosfilt(signal.butter(2, cutoff, btype="lowpass", fs=sr, output="sos"), track)
    w = np.clip(0.15 + 0.9 * energy, 0.0, 1.0)
    return dark + (track - dark) * w


def _reverb(send: np.ndarray, sr: int, rt60: float, rng: np.random.Generator) -> np.ndarray:
    """Stereo convolution reverb ``(2, n)``: decaying filtered noise (different per channel), 15 ms pre-delay."""
    n_ir = int(rt60 * sr)
    t = np.arange(n_ir, dtype=np.float64) / sr
    pre = int(0.015 * sr)
    out = np.zeros((2, send.shape[0]), dtype=np.float32)
    damp = signal.butter(1, min(5000.0, 0.45 * sr), btype="lowpass", fs=sr, output="sos")
    for ch in range(2):
        ir = signal.sosfilt(damp, rng.standard_normal(n_ir)) * np.exp(-6.9 * t / rt60)
        ir = np.concatenate([np.zeros(pre), ir / math.sqrt(float((ir ** 2).sum()))]).astype(np.float32)
        out[ch] = signal.oaconvolve(send, ir)[: send.shape[0]]
    return out


def _limit(x: np.ndarray, sr: int, threshold: float) -> np.ndarray:
    """Look-ahead peak limiter on ``(2, n)``: never exceeds ``threshold`` (the gain is a moving mean of
    ``threshold / local peak``, and the local peak window contains the averaging window)."""
    a = np.abs(x).max(axis=0)
    w = max(1, int(0.008 * sr))
    peak = ndimage.maximum_filter1d(a, size=2 * w + 1)
    g = np.minimum(1.0, threshold / np.maximum(peak, 1e-9))
    g = ndimage.uniform_filter1d(g, size=2 * w + 1)
    return x * g[None, :].astype(np.float32)


# --------------------------------------------------------------------------------------------------
# The song
# --------------------------------------------------------------------------------------------------


def _render(
    ctx: _Context, *, rng_melody: np.random.Generator, rng_drums: np.random.Generator, rng_tone: np.random.Generator
) -> np.ndarray:
    """Render the arrangement to float32 ``(n, 2)`` audio."""
    st, sr, n = ctx.st, ctx.sr, ctx.n
    bus = _Bus(n, sr)
    energy = _energy_curve(ctx)
    bright = 0.5 + st.brightness

    # --- drums
    kit = _drum_kit(st, sr, rng_drums)
    hits = _drum_hits(ctx, rng_drums)
    kick_starts = []
    for drum, t, vel in hits:
        start = int(round(t * sr))
        variants = kit[drum]
        sample = variants[int(rng_drums.integers(0, len(variants)))] if len(variants) > 1 else variants[0]
        level, pan, send = _DRUM_MIX[drum]
        if drum in ("hat", "open_hat"):
            level *= 0.6 + 0.6 * st.brightness
        bus.add_hit(sample, start, gain=level * vel, pan=pan, send=send)
        if drum.startswith("kick"):
            kick_starts.append(start)
    duck = _sidechain(np.unique(np.asarray(kick_starts, dtype=np.int64)), n, sr, st.sidechain)

    # --- harmony: pads (every bar), comp (mid/high energy), bass
    pad_notes, comp_notes, bass_notes = [], [], []
    previous: list[int] | None = None
    for bar, sec, _, root in ctx.bars():
        level = _level(sec.energy)
        t0 = ctx.time(bar, 0)
        voicing = _voicing(ctx, root, previous)
        previous = voicing
        pad_vel = 0.8 if level == 0 else 0.6
        pad_notes += [(t0, ctx.bar_s * 0.97, m, pad_vel) for m in voicing]
        if level >= 1 and not (sec.name == "build" and st.sidechain > 0 and level < 2):
            grid = st.comp[level - 1]
            arp = 0
            for step, length, ch in _parse_grid(grid):
                ts = ctx.time(bar, step)
                gate = length * ctx.step_s * 0.85
                if st.comp_voicing == "power":
                    r = ctx.midi(root, 36)
                    comp_notes += [(ts, gate, m, 0.8) for m in (r, r + 7, r + 12)]
                elif st.comp_voicing == "arp" or ch == "a":
                    tones = voicing + [voicing[0] + 12]
                    comp_notes.append((ts, gate * 1.8, tones[arp % len(tones)], 0.7))
                    arp += 1
                else:
                    comp_notes += [(ts, gate, m, 0.7) for m in voicing]
        if sec.name not in ("intro", "outro"):
            root_midi = 33 + (ctx.tonic + ctx.mode[root % 7] - 9) % 12  # pitch class placed in [A1, G#2]
            for step, length, ch in _parse_grid(st.bass[level]):
                offs = {"R": 0, "O": 12, "5": ctx.midi(root + 4, 0) - ctx.midi(root, 0),
                        "3": ctx.midi(root + 2, 0) - ctx.midi(root, 0)}[ch]
                ts = ctx.time(bar, step)
                gate = min(length * ctx.step_s * 0.9, ctx.time(bar + 1, 0) - ts - ctx.step_s)
                if gate < 0.25 * ctx.step_s:  # no room before the downbeat's gap
                    continue
                bass_notes.append((ts, gate, root_midi + offs, 1.0 if step == 0 else 0.75))
    if ctx.ending:
        final = _voicing(ctx, 0, previous)
        pad_notes += [(ctx.end_bars_s, 1.2, m, 0.9) for m in final]
        comp_notes += [(ctx.end_bars_s, 1.0, m, 0.8) for m in final]
        bass_notes.append((ctx.end_bars_s, 1.0, 33 + (ctx.tonic - 9) % 12, 1.0))

    for notes, timbre_name, cutoff, level, pan, send, width, ducked in (
        (pad_notes, st.pad, 1800.0, 0.55, 0.0, 0.45, 14.0, True),
        (comp_notes, st.comp_timbre, 3500.0, 0.6, -0.2, 0.3, 9.0, True),
        (bass_notes, st.bass_timbre, 700.0, 0.85, 0.0, 0.0, 0.0, True),
    ):
        track = _render_notes(notes, TIMBRES[timbre_name], n, sr, rng_tone)
        track = _brighten(track, energy, cutoff * bright, sr)
        if ducked:
            track *= duck
        bus.add(track, level=level, pan=pan, send=send, width_ms=width)
        del track

    # --- lead melody (verse sparse and low, chorus dense and high, bridge long notes)
    plans: dict[str, list[tuple[int, int, int]]] = {}
    lead_notes = []
    shape = {"verse": (0.6, -2, 7, 0.65), "build": (0.5, 0, 7, 0.6), "chorus": (1.0, 2, 11, 0.95),
             "bridge": (0.45, 0, 9, 0.7)}
    for sec in ctx.sections:
        if sec.name not in shape:
            continue
        dens, lo, hi, vel = shape[sec.name]
        if sec.name not in plans:
            plans[sec.name] = _melody_phrase(ctx, rng_melody, ctx.progs[sec.name],
                                             density=st.melody_density * dens, lo=lo, hi=hi)
        for k0 in range(0, sec.n_bars, PHRASE_BARS):
            for step, length, deg in plans[sec.name]:
                bar_off, s = divmod(step, STEPS_PER_BAR)
                if k0 + bar_off >= sec.n_bars:
                    continue
                bar = sec.start_bar + k0 + bar_off
                lead_notes.append((ctx.time(bar, s), length * ctx.step_s * 0.9, ctx.midi(deg, 60), vel))
    track = _render_notes(lead_notes, TIMBRES[st.lead], n, sr, rng_tone)
    track = _brighten(track, energy, 4500.0 * bright, sr)
    bus.add(track, level=0.7, pan=0.08, send=0.3, width_ms=0.0)
    del track

    # --- master: reverb, high-pass, section gain, fades, limiter, normalisation
    wet = _reverb(bus.send, sr, st.reverb_s, rng_tone)
    mix = bus.dry + st.reverb_mix * wet
    del wet
    mix = signal.sosfilt(signal.butter(2, 28.0, btype="highpass", fs=sr, output="sos"), mix, axis=1).astype(np.float32)
    mix *= (0.4 + 0.6 * energy)[None, :]
    fade_in = min(n, max(1, int(0.003 * sr)))
    mix[:, :fade_in] *= np.linspace(0.0, 1.0, fade_in, dtype=np.float32)
    tail_s = ctx.n / sr - ctx.end_bars_s
    fade_s = min(3.0, tail_s) if ctx.ending else min(0.5, ctx.n / sr)
    m = min(n, max(1, int(round(fade_s * sr))))
    mix[:, n - m:] *= (0.5 + 0.5 * np.cos(np.linspace(0.0, np.pi, m))).astype(np.float32)
    if not np.isfinite(mix).all():  # cannot happen with finite parameters; fail loudly rather than write noise
        raise ConfigError("song rendering produced non-finite samples; check the style's parameters")
    peak = float(np.abs(mix).max())
    if peak > 0:
        mix /= peak
        mix = _limit(mix, sr, 0.7)
        mix *= PEAK / max(float(np.abs(mix).max()), 1e-12)
    return np.ascontiguousarray(np.clip(mix, -PEAK, PEAK).T, dtype=np.float32)
