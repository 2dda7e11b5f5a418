"""Synthetic AIST++ and ChoreoSpectrum3D datasets: procedural songs with genre-styled SMPL dances (issue 7 §4).

Both writers pair songs of :func:`choreocam.synth.music.generate_song` with dances of
:func:`choreocam.synth.smpl_dance.generate_smpl_dance` on the songs' exact beat grids, one AIST++
genre per song (its move vocabulary, energy, easing and music style from
:data:`choreocam.synth.smpl_dance.GENRES`), and write them in the layouts the real datasets have, so
the readers of :mod:`choreocam.data.aistpp` and :mod:`choreocam.data.choreospectrum` read them like
the real ones. Everything is a pure function of ``(preset, minutes, seed, genres)``: every song and
dance draws its seed from ``SeedSequence([seed, crc32(name)])``.

**AIST++** (:func:`synth_aistpp`, spec dance.md §1.1)::

    <out>/motions/<seq>.pkl        smpl_poses (N, 72), smpl_trans (N, 3) = metres · smpl_scaling, smpl_scaling (1,),
                                   smpl_loss; 60 fps, y-up, the dancer facing +z, floor at y = 0 (EDGE's FK)
    <out>/splits/crossmodal_{train,val,test}.txt
    <out>/ignore_list.txt          one deliberately jittered train sequence ("bad fit"), as the release has
    <out>/music/<music_id>.wav     one song per music id at its AIST++ tempo (80 + 10·d, House 110 + 5·d),
                                   as long as its longest sequence; every sequence starts with the music

Sequence names follow AIST++ (``gBR_sBM_cAll_d04_mBR0_ch01``). As in AIST++'s cross-modal split,
val and test use the ten test music ids (mBR0 mPO1 mLO2 mMH3 mLH4 mHO5 mWA0 mKR2 mJS3 mJB5): val
the ``ch01`` dances, test the ``ch02`` dances; train uses the other music ids of each genre.

**ChoreoSpectrum3D** (:func:`synth_choreospectrum`, spec dance.md §1.6)::

    <out>/smpl/<name>.npy          float32 (200, 219): translation (metres) ‖ 24 row-major local rotation matrices
    <out>/feature/<name>.npy       float32 (200, D) music features of the same frames (fact35: 35, bailando438: 438)
    <out>/train.txt, test.txt      one name per line; test songs are never in train

Each song is cut into 10-s items (200 frames at 20 fps); names are ``g{GENRE}_song{k:03d}_clip{j:02d}``
(:func:`synth_genre_of` reads the genre back, e.g. for ``ChoreoSpectrumDataset(genre_of=...)``).
"""

from __future__ import annotations

import math
import time
import zlib
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from choreocam.audio.aistpp import AISTPP_GENRES, aistpp_music_bpm
from choreocam.audio.features import FEATURE_DIMS, music_features, n_frames
from choreocam.core.errors import ConfigError
from choreocam.core.paths import PathLike
from choreocam.data.aistpp import AISTPP_FPS, write_aistpp_motion, write_aistpp_splits
from choreocam.data.choreospectrum import (
    CHOREOSPECTRUM_FPS,
    write_choreospectrum_sequence,
    write_choreospectrum_split,
)
from choreocam.data.representations import encode_enchantdance219
from choreocam.synth.music import STYLES, Song, generate_song, write_song
from choreocam.synth.smpl_dance import GENRES, smpl_dance_for_song

__all__ = [
    "AISTPP_TEST_MUSIC",
    "PRESETS",
    "SynthPreset",
    "SynthSmplReport",
    "synth_aistpp",
    "synth_choreospectrum",
    "synth_genre_of",
]

#: The music id digit of each genre's test (and val) music in AIST++'s cross-modal split (spec §1.1).
AISTPP_TEST_MUSIC: Mapping[str, int] = {"BR": 0, "PO": 1, "LO": 2, "MH": 3, "LH": 4, "HO": 5, "WA": 0, "KR": 2,
                                        "JS": 3, "JB": 5}
_ITEM_FRAMES = 200  # ChoreoSpectrum3D item: 10 s at 20 fps
_FEATURE_KINDS = ("fact35", "bailando438")


@dataclass(frozen=True)
class SynthPreset:
    """Sizes of a synthetic dataset, per genre.

    Attributes:
        name: preset name.
        basic_s: length of a basic (``sBM``) AIST++ sequence, seconds (each varies by up to +10 %).
        advanced_s: length of an advanced (``sFM``) sequence, seconds (0: none).
        train_music: train music ids per genre (AIST++ has 5).
        train_basic: basic dances per train music id.
        train_advanced: advanced dances per train music id.
        eval_dances: val dances (``ch01``) and test dances (``ch02``) on the test music id.
        cs_songs: ChoreoSpectrum3D songs per genre (the last one is the test song; at least 2).
        cs_items: 10-s items per ChoreoSpectrum3D song.
    """

    name: str
    basic_s: float
    advanced_s: float
    train_music: int
    train_basic: int
    train_advanced: int
    eval_dances: int
    cs_songs: int
    cs_items: int

    def aistpp_seconds(self) -> float:
        """Nominal seconds of AIST++ motion per genre (without the +10 % jitter)."""
        train = self.train_music * (self.train_basic * self.basic_s + self.train_advanced * self.advanced_s)
        return train + 2 * self.eval_dances * self.basic_s


#: The presets: ``"tiny"`` (seconds of data, for tests) and ``"small"`` (minutes, for learning checks).
PRESETS: Mapping[str, SynthPreset] = {
    "tiny": SynthPreset("tiny", basic_s=6.0, advanced_s=0.0, train_music=1, train_basic=1, train_advanced=0,
                        eval_dances=1, cs_songs=2, cs_items=1),
    "small": SynthPreset("small", basic_s=12.0, advanced_s=30.0, train_music=5, train_basic=2, train_advanced=1,
                         eval_dances=2, cs_songs=4, cs_items=3),
}


@dataclass(frozen=True)
class SynthSmplReport:
    """What a synthetic SMPL dataset writer made.

    Attributes:
        layout: ``"aistpp"`` or ``"choreospectrum"``.
        root: the dataset folder.
        preset: the preset's name.
        seed: the seed.
        fps: motion frame rate.
        splits: split name → sequence / item names, in file order.
        genres: sequence / item name → AIST++ genre code.
        frames: sequence / item name → motion frames.
        music: music id (AIST++) or song name (ChoreoSpectrum3D) → (style, BPM, duration in seconds).
        ignored: names on the ignore list (AIST++ only).
        elapsed_s: wall time of the whole run, seconds.
    """

    layout: str
    root: Path
    preset: str
    seed: int
    fps: float
    splits: Mapping[str, tuple[str, ...]]
    genres: Mapping[str, str]
    frames: Mapping[str, int]
    music: Mapping[str, tuple[str, float, float]]
    ignored: tuple[str, ...] = ()
    elapsed_s: float = 0.0
    extra: Mapping[str, Any] = field(default_factory=dict)

    @property
    def motion_seconds(self) -> float:
        """Seconds of motion written (every sequence, ignored ones included)."""
        return sum(self.frames.values()) / self.fps

    def to_dict(self) -> dict[str, Any]:
        """JSON-able summary (counts, not the name lists)."""
        return {"layout": self.layout, "root": str(self.root), "preset": self.preset, "seed": self.seed,
                "fps": self.fps, "splits": {k: len(v) for k, v in self.splits.items()},
                "sequences": len(self.frames), "music": len(self.music), "ignored": len(self.ignored),
                "motion_minutes": round(self.motion_seconds / 60.0, 4), "elapsed_s": round(self.elapsed_s, 3),
                **dict(self.extra)}


# -- argument checks ------------------------------------------------------------------------------------------
def _preset(preset: str) -> SynthPreset:
    if preset not in PRESETS:
        raise ConfigError(f"preset {preset!r} is unknown: expected one of {', '.join(PRESETS)}")
    return PRESETS[preset]


def _music_style(style: str | None) -> str | None:
    if style is not None and style not in STYLES:
        raise ConfigError(f"music_style: unknown style {style!r}, expected None (each genre's own) or one of "
                          f"{', '.join(STYLES)}")
    return style


def _genres(genres: Iterable[str] | None) -> tuple[str, ...]:
    if genres is None:
        return AISTPP_GENRES
    if isinstance(genres, str):
        genres = [genres]
    out: list[str] = []
    for g in genres:
        code = g[1:] if isinstance(g, str) and len(g) == 3 and g.startswith("g") else g
        if not isinstance(code, str) or code not in GENRES:
            raise ConfigError(f"genres: unknown genre {g!r}, expected codes from {' '.join(AISTPP_GENRES)}")
        if code not in out:
            out.append(code)
    if not out:
        raise ConfigError("genres is empty: expected at least one AIST++ genre code")
    return tuple(out)


def _seed(seed: object) -> int:
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or int(seed) < 0:
        raise ConfigError(f"seed = {seed!r}: expected a non-negative integer")
    return int(seed)


def _minutes(minutes: object) -> float | None:
    if minutes is None:
        return None
    if isinstance(minutes, bool) or not isinstance(minutes, (int, float, np.integer, np.floating)) or \
            not (math.isfinite(float(minutes)) and 0 < float(minutes) <= 600):
        raise ConfigError(f"minutes = {minutes!r}: expected a number in (0, 600] or None (the preset's size)")
    return float(minutes)


def _out_dir(out_dir: PathLike) -> Path:
    root = Path(out_dir)
    if root.exists() and not root.is_dir():
        raise ConfigError(f"out_dir {root} exists and is not a folder")
    if root.is_dir() and any(root.iterdir()):
        raise ConfigError(f"out_dir {root} is not empty: expected a new or empty folder")
    root.mkdir(parents=True, exist_ok=True)
    return root


def _sub_seed(seed: int, name: str) -> int:
    return int(np.random.SeedSequence([seed, zlib.crc32(name.encode("utf-8"))]).generate_state(1)[0])


def _song(style: str, bpm: float, duration: float, seed: int, name: str, sr: int) -> Song:
    bar = 240.0 / bpm
    return generate_song(duration_s=max(duration, bar), seed=_sub_seed(seed, "song/" + name), style=style, bpm=bpm,
                         sr=sr)


# -- AIST++ ---------------------------------------------------------------------------------------------------
@dataclass
class _Seq:
    name: str
    genre: str
    music_id: str
    split: str  # "train", "val", "test"
    seconds: float
    ignored: bool = False


def _aistpp_plan(preset: SynthPreset, genres: tuple[str, ...], minutes: float | None, seed: int) -> list[_Seq]:
    rng = np.random.default_rng(np.random.SeedSequence([seed, zlib.crc32(b"aistpp-plan")]))
    n_train_basic, n_train_adv = preset.train_basic, preset.train_advanced
    scale = 1.0
    if minutes is not None:
        per_genre = minutes * 60.0 / len(genres)
        train_nominal = preset.aistpp_seconds() - 2 * preset.eval_dances * preset.basic_s
        want = max(per_genre - 2 * preset.eval_dances * preset.basic_s, 0.0)
        scale = want / train_nominal if train_nominal > 0 else 1.0
    seqs: list[_Seq] = []
    for gi, g in enumerate(genres):
        test_digit = AISTPP_TEST_MUSIC[g]
        train_digits = [d for d in range(6) if d != test_digit][: preset.train_music]
        dancer = 1 + (3 * gi) % 30

        def add(situation: str, music: str, choreo: int, split: str, seconds: float, g: str = g) -> None:
            nonlocal dancer
            name = f"g{g}_s{situation}_cAll_d{dancer:02d}_{music}_ch{choreo:02d}"
            seqs.append(_Seq(name, g, music, split, seconds * (1.0 + 0.1 * rng.random())))
            dancer = dancer % 30 + 1

        test_music = f"m{g}{test_digit}"
        for _ in range(preset.eval_dances):
            add("BM", test_music, 1, "val", preset.basic_s)
            add("BM", test_music, 2, "test", preset.basic_s)
        # train: the preset's dances per music id, scaled (by count) to reach ``minutes``
        slots = [("BM", preset.basic_s)] * n_train_basic + [("FM", preset.advanced_s)] * n_train_adv
        per_music = len(slots)
        total = max(1, round(per_music * preset.train_music * scale)) if minutes is not None else \
            per_music * preset.train_music
        for k in range(total):
            digit = train_digits[k % len(train_digits)]
            situation, seconds = slots[(k // len(train_digits)) % len(slots)]
            choreo = 1 + k // len(train_digits) + (3 if situation == "FM" else 0)
            add(situation, f"m{g}{digit}", choreo, "train", seconds)
    # one extra train sequence with a bad fit, listed in ignore_list.txt (as 28 train names are in the release)
    g0 = genres[0]
    digit = [d for d in range(6) if d != AISTPP_TEST_MUSIC[g0]][0]
    seqs.append(_Seq(f"g{g0}_sBM_cAll_d30_m{g0}{digit}_ch09", g0, f"m{g0}{digit}", "train", preset.basic_s,
                     ignored=True))
    return seqs


def synth_aistpp(
    out_dir: PathLike,
    *,
    minutes: float | None = None,
    preset: str = "tiny",
    seed: int = 0,
    genres: Iterable[str] | None = None,
    sr: int = 22050,
    music_style: str | None = None,
) -> SynthSmplReport:
    """Write a synthetic dataset in the AIST++ annotation layout (module docstring).

    Args:
        out_dir: a new or empty folder (created).
        minutes: approximate total minutes of motion; ``None`` = the preset's size. The val/test
            dances stay as the preset has them; the number of train dances is scaled (at least one
            per genre).
        preset: ``"tiny"`` (6-s dances, 3 per genre) or ``"small"`` (12-s and 30-s dances, ~5 min per genre).
        seed: non-negative integer; the same arguments give the same files.
        genres: AIST++ genre codes (``"BR"`` or ``"gBR"``); default all ten.
        sr: sample rate of the music files (Hz).
        music_style: ``None``: each genre's songs in its own music style (the genre can be heard); a
            :data:`choreocam.synth.music.STYLES` key: every song in that style, so that only the tempo of a
            song hints at its genre (each dance still follows its own song's beats, bars and sections).

    Returns:
        A :class:`SynthSmplReport` (splits as written, ignore list included in train).

    Raises:
        ConfigError: unknown preset or genre, bad ``minutes``/``seed``/``sr``, or ``out_dir`` not empty.
    """
    t0 = time.perf_counter()
    cfg = _preset(preset)
    codes = _genres(genres)
    seed = _seed(seed)
    mins = _minutes(minutes)
    fixed_style = _music_style(music_style)
    root = _out_dir(out_dir)
    seqs = _aistpp_plan(cfg, codes, mins, seed)
    (root / "motions").mkdir(exist_ok=True)
    (root / "music").mkdir(exist_ok=True)

    by_music: dict[str, list[_Seq]] = {}
    for s in seqs:
        by_music.setdefault(s.music_id, []).append(s)
    frames: dict[str, int] = {}
    music: dict[str, tuple[str, float, float]] = {}
    for music_id, group in by_music.items():
        style = fixed_style or GENRES[group[0].genre].music_style
        bpm = aistpp_music_bpm(music_id)
        song = _song(style, bpm, max(s.seconds for s in group), seed, music_id, sr)
        write_song(song, root / "music" / f"{music_id}.wav")
        music[music_id] = (style, bpm, song.duration_s)
        for s in group:
            dance = smpl_dance_for_song(song, genre=s.genre, seed=_sub_seed(seed, "dance/" + s.name), fps=AISTPP_FPS,
                                        duration_s=min(s.seconds, song.duration_s))
            rng = np.random.default_rng(_sub_seed(seed, "fit/" + s.name))
            poses = dance.smpl_poses
            loss = float(rng.uniform(0.5, 2.0))
            if s.ignored:  # a bad fit: jittered joints
                poses = poses + rng.normal(0.0, 0.35, poses.shape)
                loss *= 40.0
            scaling = float(rng.uniform(80.0, 100.0))
            write_aistpp_motion(root / "motions" / f"{s.name}.pkl", smpl_poses=poses, smpl_trans=dance.trans * scaling,
                                smpl_scaling=np.array([scaling]), smpl_loss=loss)
            frames[s.name] = dance.n_frames
    splits = {sp: tuple(s.name for s in seqs if s.split == sp) for sp in ("train", "val", "test")}
    ignored = tuple(s.name for s in seqs if s.ignored)
    write_aistpp_splits(root, train=splits["train"], val=splits["val"], test=splits["test"], ignore=ignored)
    return SynthSmplReport(layout="aistpp", root=root, preset=cfg.name, seed=seed, fps=AISTPP_FPS, splits=splits,
                           genres={s.name: s.genre for s in seqs}, frames=frames, music=music, ignored=ignored,
                           elapsed_s=time.perf_counter() - t0)


# -- ChoreoSpectrum3D -----------------------------------------------------------------------------------------
def synth_genre_of(name: str) -> int:
    """Index in :data:`~choreocam.audio.aistpp.AISTPP_GENRES` of a synthetic item or sequence name (``gBR_…``).

    Raises:
        ConfigError: the name does not start with ``g`` + a genre code + ``_``.
    """
    code = name[1:3] if isinstance(name, str) and name.startswith("g") and name[3:4] == "_" else None
    if code not in AISTPP_GENRES:
        raise ConfigError(f"{name!r} is not a synthetic dataset name: expected g + a genre code + '_' "
                          f"(e.g. 'gBR_song000_clip00')")
    return AISTPP_GENRES.index(code)


def synth_choreospectrum(
    out_dir: PathLike,
    *,
    minutes: float | None = None,
    preset: str = "tiny",
    seed: int = 0,
    genres: Iterable[str] | None = None,
    feature_kind: str = "fact35",
    sr: int = 22050,
    music_style: str | None = None,
) -> SynthSmplReport:
    """Write a synthetic dataset in the ChoreoSpectrum3D layout of the EnchantDance code (module docstring).

    Args:
        out_dir: a new or empty folder (created).
        minutes: approximate total minutes of motion; ``None`` = the preset's size. Sets the number of
            10-s items per song (at least 1).
        preset: ``"tiny"`` (2 songs of 10 s per genre) or ``"small"`` (4 songs of 30 s per genre).
        seed: non-negative integer; the same arguments give the same files.
        genres: AIST++ genre codes (the dance styles); default all ten.
        feature_kind: ``"fact35"`` or ``"bailando438"`` (:func:`choreocam.audio.features.music_features` at 20 fps).
        sr: sample rate of the generated songs (Hz; the features resample to 20 · 512 Hz).
        music_style: ``None``: each genre's own music style; a :data:`choreocam.synth.music.STYLES` key: every
            song in that style (as :func:`synth_aistpp`).

    Returns:
        A :class:`SynthSmplReport`.

    Raises:
        ConfigError: unknown preset, genre or feature kind, bad ``minutes``/``seed``, or ``out_dir`` not empty.
    """
    t0 = time.perf_counter()
    cfg = _preset(preset)
    codes = _genres(genres)
    seed = _seed(seed)
    mins = _minutes(minutes)
    if feature_kind not in _FEATURE_KINDS:
        raise ConfigError(f"feature_kind {feature_kind!r}: expected one of {', '.join(_FEATURE_KINDS)}")
    fixed_style = _music_style(music_style)
    root = _out_dir(out_dir)
    fps = CHOREOSPECTRUM_FPS
    items = cfg.cs_items
    if mins is not None:
        items = max(1, round(mins * 60.0 / (len(codes) * cfg.cs_songs * _ITEM_FRAMES / fps)))
    item_s = _ITEM_FRAMES / fps
    rng = np.random.default_rng(np.random.SeedSequence([seed, zlib.crc32(b"choreospectrum-plan")]))
    splits: dict[str, list[str]] = {"train": [], "test": []}
    genres_of: dict[str, str] = {}
    frames: dict[str, int] = {}
    music: dict[str, tuple[str, float, float]] = {}
    song_index = 0
    for g in codes:
        style = fixed_style or GENRES[g].music_style
        for k in range(cfg.cs_songs):
            digit = int(rng.integers(0, 6))
            bpm = aistpp_music_bpm(f"m{g}{digit}")
            song_name = f"g{g}_song{song_index:03d}"
            song_index += 1
            song = _song(style, bpm, items * item_s + 0.5 / fps, seed, song_name, sr)
            music[song_name] = (style, bpm, song.duration_s)
            dance = smpl_dance_for_song(song, genre=g, seed=_sub_seed(seed, "dance/" + song_name), fps=fps)
            feats = music_features(song.mono, sr=song.sr, fps=fps, kind=feature_kind, start_bpm=bpm)
            n = min(dance.n_frames, feats.shape[0], n_frames(song.duration_s, fps))
            motion = np.asarray(encode_enchantdance219(dance.poses[:n], dance.trans[:n]), dtype=np.float32)
            split = "test" if k == cfg.cs_songs - 1 else "train"
            for j in range(n // _ITEM_FRAMES):
                name = f"{song_name}_clip{j:02d}"
                sl = slice(j * _ITEM_FRAMES, (j + 1) * _ITEM_FRAMES)
                write_choreospectrum_sequence(root, name, motion_219=motion[sl], features=feats[sl])
                splits[split].append(name)
                genres_of[name] = g
                frames[name] = _ITEM_FRAMES
    for split, names in splits.items():
        write_choreospectrum_split(root, split, names)
    return SynthSmplReport(layout="choreospectrum", root=root, preset=cfg.name, seed=seed, fps=fps,
                           splits={k: tuple(v) for k, v in splits.items()}, genres=genres_of, frames=frames,
                           music=music, elapsed_s=time.perf_counter() - t0,
                           extra={"feature_kind": feature_kind, "feature_dim": FEATURE_DIMS[feature_kind]})
