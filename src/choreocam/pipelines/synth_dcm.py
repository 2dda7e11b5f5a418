"""A synthetic DCM dataset: generated songs, procedural dances and the classical director's cameras, in DCM's layouts.

:func:`synth_dcm` writes, under ``out_dir``:

* ``raw/amc{i}/a{i}.wav, c{i}.vmd, m{i}.vmd`` — the raw layout (spec dancecamera3d.md §4.1): a song of
  :func:`choreocam.synth.music.generate_song` (stereo 16-bit PCM), a dance of
  :func:`choreocam.synth.dance.generate_dance` on the song's ground-truth beats, bars and sections,
  for the mannequin, and the classical director's camera (:func:`choreocam.director.direct_camera`)
  filming that dance played on the mannequin, on the song's beats, section energy and phrases;
* ``split/`` — ``music_categories.json`` (the four DCM categories, each with its own palette of
  music styles so that categories are audible), ``long2short.json`` (sequences longer than 35 s cut
  at camera keys into 17–35-s pieces by the reference's random cutter,
  :func:`choreocam.data.dcm_build.random_long2short`), ``train.json``/``validation.json``/``test.json``
  (pieces assigned per category with p = 0.8 / 0.1 / 0.1, each list made non-empty when there are
  three pieces or more) and ``file_size.json`` (the raw files' byte sizes);
* ``model.pmx`` — the mannequin (:func:`choreocam.convert.mannequin.write_mannequin`);
* ``amc_data_split_by_categories/{Train,Validation,Test}/`` — the processed release built from all
  of the above by :func:`choreocam.data.dcm_build.build_dcm` (as ``choreocam data dcm build`` would).

Everything is a pure function of ``(preset or minutes, seed)``: per-sequence seeds come from one
:class:`numpy.random.SeedSequence`.
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from choreocam.core.errors import ConfigError, UsageError
from choreocam.core.paths import PathLike, atomic_write_text

__all__ = ["CATEGORY_STYLES", "SYNTH_DCM_PRESETS", "SynthDcmPreset", "SynthDcmReport", "synth_dcm"]

FPS = 30.0
#: DCM's music categories, each with the synthetic music styles it draws from.
CATEGORY_STYLES: dict[str, tuple[str, ...]] = {
    "Chinese": ("ballad", "pop"),
    "Japanese": ("rock", "edm"),
    "Korean": ("house", "hiphop"),
    "English": ("funk", "rock"),
}
#: Folder names inside ``out_dir``.
RAW, SPLIT, RELEASE, MODEL = "raw", "split", "amc_data_split_by_categories", "model.pmx"
_SPLIT_P = (0.8, 0.1, 0.1)
Progress = Callable[[str, int, int], None]


@dataclass(frozen=True)
class SynthDcmPreset:
    """How much data and of what lengths.

    Attributes:
        minutes: total music minutes (ignored when ``durations`` is given).
        durations: explicit song lengths in seconds, one sequence each.
        sr: audio sample rate (Hz).
        long_seconds: range of a long (cut) song's length.
        uncut_seconds: range of a short (uncut, ≤ 35 s) song's length.
        uncut_fraction: share of short songs (DCM: 14 of 108).
    """

    minutes: float | None = None
    durations: tuple[float, ...] | None = None
    sr: int = 44100
    long_seconds: tuple[float, float] = (60.0, 150.0)
    uncut_seconds: tuple[float, float] = (18.0, 34.0)
    uncut_fraction: float = 0.13


#: ``tiny``: about a minute (one 40-s song cut in two, three short uncut ones), for tests;
#: ``small``: 10 minutes, for quick learning checks.
SYNTH_DCM_PRESETS: dict[str, SynthDcmPreset] = {
    "tiny": SynthDcmPreset(durations=(40.0, 8.0, 7.0, 9.0), sr=22050),
    "small": SynthDcmPreset(minutes=10.0),
}


@dataclass
class SynthDcmReport:
    """What :func:`synth_dcm` wrote.

    Attributes:
        out_dir, raw_dir, splits_dir, model_path, release_dir: the paths (``release_dir`` is None without a build).
        sequences: per sequence: id, category, style, seconds, tempo, pieces.
        pieces: split → piece names.
        minutes: total music minutes.
        seconds: wall seconds of ``generate`` and ``build``.
        build: the :class:`~choreocam.data.dcm_build.DcmBuildReport` (None without a build).
    """

    out_dir: Path
    raw_dir: Path
    splits_dir: Path
    model_path: Path
    release_dir: Path | None
    sequences: list[dict[str, Any]] = field(default_factory=list)
    pieces: dict[str, list[str]] = field(default_factory=dict)
    minutes: float = 0.0
    seconds: dict[str, float] = field(default_factory=dict)
    build: Any = None

    def to_dict(self) -> dict[str, Any]:
        return {"out_dir": str(self.out_dir), "raw_dir": str(self.raw_dir), "splits_dir": str(self.splits_dir),
                "model": str(self.model_path), "release_dir": str(self.release_dir) if self.release_dir else None,
                "minutes": round(self.minutes, 3), "sequences": self.sequences, "pieces": self.pieces,
                "seconds": {k: round(v, 3) for k, v in self.seconds.items()},
                "build": self.build.to_dict() if self.build is not None else None}


def _durations(preset: SynthDcmPreset, minutes: float | None, rng: np.random.Generator) -> list[float]:
    if minutes is None and preset.durations is not None:
        return [float(d) for d in preset.durations]
    total = float(minutes if minutes is not None else preset.minutes or 0.0) * 60.0
    if not total > 0:
        raise ConfigError(f"minutes must be a positive number, got {minutes!r}")
    out: list[float] = []
    left = total
    while left > 1e-6:
        lo, hi = preset.uncut_seconds if rng.random() < preset.uncut_fraction else preset.long_seconds
        d = float(np.round(rng.uniform(lo, hi), 1))
        if left - d < preset.uncut_seconds[0]:  # the last song takes the rest (at least a short song)
            d = max(left, preset.uncut_seconds[0]) if left < preset.long_seconds[1] else d
        out.append(d)
        left -= d
    return out


@dataclass(frozen=True)
class _SeqJob:
    seq: int
    seconds: float
    category: str
    style: str
    seed: np.random.SeedSequence
    folder: Path
    sr: int


def _make_sequence(job: _SeqJob) -> dict[str, Any]:
    """Song, dance and camera of one sequence, written as raw files; returns its keys and facts."""
    from choreocam.audio.beats import BeatInfo  # noqa: PLC0415
    from choreocam.convert.mannequin import build_mannequin  # noqa: PLC0415
    from choreocam.convert.mmd_playback import bake_motion, dcm_joint_positions  # noqa: PLC0415
    from choreocam.data.dcm_build import align_length, random_long2short  # noqa: PLC0415
    from choreocam.director import DirectorConfig, direct_camera  # noqa: PLC0415
    from choreocam.formats.vmd import write_vmd  # noqa: PLC0415
    from choreocam.synth.dance import generate_dance  # noqa: PLC0415
    from choreocam.synth.music import generate_song, write_song  # noqa: PLC0415

    s_song, s_dance, s_cam, s_cut = (int(s.generate_state(1)[0] & 0x7FFFFFFF) for s in job.seed.spawn(4))
    song = generate_song(duration_s=job.seconds, seed=s_song, style=job.style, sr=job.sr)
    job.folder.mkdir(parents=True, exist_ok=True)
    i = job.seq
    write_song(song, job.folder / f"a{i}.wav")
    sections = [(s.start_s, s.end_s, s.energy) for s in song.sections]
    dance = generate_dance(beat_times=song.beat_times, downbeat_times=song.downbeat_times, sections=sections,
                           duration_s=song.duration_s, seed=s_dance)
    write_vmd(dance.motion, job.folder / f"m{i}.vmd")
    baked = bake_motion(build_mannequin(), dance.motion, fps=FPS)
    # the camera covers the song (the shorter stream), so that its last key survives the alignment (spec §4.3)
    n = min(baked.n_frames, int(np.floor(song.audio.shape[0] / song.sr * FPS)))
    joints = dcm_joint_positions(baked, warn=False)[:n]
    beat_frames = np.unique(np.clip(np.round(song.beat_times * FPS).astype(np.int64), 0, n - 1))
    down = np.intersect1d(np.round(song.downbeat_times * FPS).astype(np.int64), beat_frames)
    onset = np.zeros(n, np.float32)
    onset[beat_frames] = 1.0
    energy = np.zeros(n)
    for s in song.sections:
        energy[int(round(s.start_s * FPS)): int(round(s.end_s * FPS)) + 1] = s.energy
    if song.sections:
        energy[int(round(song.sections[-1].end_s * FPS)):] = song.sections[-1].energy
    phrases = np.unique(np.clip(np.round(song.phrase_times * FPS).astype(np.int64), 0, n - 1))
    beats = BeatInfo(beat_frames=beat_frames, downbeat_frames=down, tempo=float(song.bpm), onset_strength=onset,
                     fps=FPS)
    cam = direct_camera(joints, beats=beats, fps=FPS, config=DirectorConfig(seed=s_cam),
                        energy=np.clip(energy, 0.0, 1.0), phrases=phrases)
    write_vmd(cam.motion, job.folder / f"c{i}.vmd")
    frames = cam.motion.cameras["frame"].astype(np.int64)
    n_aligned = align_length(song.audio.shape[0], song.sr, n, frames)
    l2s = random_long2short(frames[frames < n_aligned], np.random.default_rng(s_cut))
    return {"seq": i, "category": job.category, "style": job.style, "seconds": round(song.duration_s, 3),
            "tempo_bpm": float(song.bpm), "aligned_frames": n_aligned, "long2short": l2s}


def _assign(names_by_cat: dict[str, list[str]], rng: np.random.Generator) -> dict[str, list[str]]:
    lists: dict[str, list[str]] = {"Train": [], "Validation": [], "Test": []}
    order = list(lists)
    for cat in sorted(names_by_cat):
        for name in names_by_cat[cat]:
            lists[order[int(rng.choice(3, p=_SPLIT_P))]].append(name)
    total = sum(len(v) for v in lists.values())
    if total >= 3:
        for need in ("Validation", "Test"):
            if not lists[need]:
                donor = max(lists, key=lambda k: len(lists[k]))
                k = int(rng.integers(0, len(lists[donor])))
                lists[need].append(lists[donor].pop(k))
    return {k: sorted(v) for k, v in lists.items()}


def synth_dcm(
    out_dir: PathLike,
    *,
    minutes: float | None = None,
    preset: str = "tiny",
    seed: int = 0,
    build: bool = True,
    workers: int | None = None,
    progress: Progress | None = None,
    force: bool = False,
) -> SynthDcmReport:
    """Write a synthetic DCM dataset (module docstring) into ``out_dir``.

    Args:
        out_dir: the folder (created; must be empty or absent unless ``force``).
        minutes: total minutes of music; overrides the preset's amount (lengths drawn like DCM's).
        preset: ``"tiny"`` or ``"small"`` (:data:`SYNTH_DCM_PRESETS`).
        seed: non-negative integer; the same arguments give the same files.
        build: also build the processed release from the raw layout.
        workers: processes for generating and building (default: CPU count; 1 = in process).
        progress: called as ``progress(stage, done, total)`` with stages ``generate`` and ``sequences``.
        force: write into a non-empty ``out_dir``.

    Returns:
        A :class:`SynthDcmReport`.

    Raises:
        ConfigError: unknown preset, bad minutes or seed.
        UsageError: ``out_dir`` is a file, or not empty (without ``force``).
    """
    from choreocam.convert.mannequin import write_mannequin  # noqa: PLC0415
    from choreocam.data.dcm_build import CATEGORY_LETTERS, DcmSplits, PieceName, build_dcm, write_dcm_splits  # noqa: PLC0415

    if preset not in SYNTH_DCM_PRESETS:
        raise ConfigError(f"unknown synthetic DCM preset {preset!r}; known: {', '.join(SYNTH_DCM_PRESETS)}")
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise ConfigError(f"seed must be a non-negative integer, got {seed!r}")
    if minutes is not None and (isinstance(minutes, bool) or not isinstance(minutes, int | float) or
                                not 0 < float(minutes) <= 24 * 60):
        raise ConfigError(f"minutes must be a number in (0, 1440], got {minutes!r}")
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise UsageError(f"{out}: not a folder")
    if out.is_dir() and any(out.iterdir()) and not force:
        raise UsageError(f"{out}: exists and is not empty; choose another folder or pass force")
    t0 = time.perf_counter()
    cfg = SYNTH_DCM_PRESETS[preset]
    root = np.random.SeedSequence([int(seed), 0xDC3])
    s_plan, s_seqs = root.spawn(2)
    rng = np.random.default_rng(s_plan)
    durations = _durations(cfg, minutes, rng)
    cats = list(CATEGORY_STYLES)
    jobs = []
    raw_dir = out / RAW
    raw_dir.mkdir(parents=True, exist_ok=True)
    for i, (d, s) in enumerate(zip(durations, s_seqs.spawn(len(durations)), strict=True)):
        cat = cats[i % len(cats)] if i < len(cats) else cats[int(rng.integers(0, len(cats)))]
        styles = CATEGORY_STYLES[cat]
        jobs.append(_SeqJob(i, d, cat, styles[int(rng.integers(0, len(styles)))], s, raw_dir / f"amc{i}", cfg.sr))

    n_workers = max(1, min(len(jobs), os.cpu_count() or 1)) if workers is None else int(workers)
    if progress is not None:
        progress("generate", 0, len(jobs))
    results = []
    if n_workers == 1:
        for k, job in enumerate(jobs):
            results.append(_make_sequence(job))
            if progress is not None:
                progress("generate", k + 1, len(jobs))
    else:
        import multiprocessing  # noqa: PLC0415
        from concurrent.futures import ProcessPoolExecutor  # noqa: PLC0415

        ctx = multiprocessing.get_context("fork" if "fork" in multiprocessing.get_all_start_methods() else "spawn")
        with ProcessPoolExecutor(max_workers=n_workers, mp_context=ctx) as pool:
            for k, res in enumerate(pool.map(_make_sequence, jobs)):
                results.append(res)
                if progress is not None:
                    progress("generate", k + 1, len(jobs))

    by_cat: dict[str, list[str]] = {}
    seqs = []
    for res in results:
        letter = CATEGORY_LETTERS[res["category"]]
        n_pieces = len(res["long2short"])
        names = [str(PieceName(letter, res["seq"], None))] if n_pieces == 0 else \
            [str(PieceName(letter, res["seq"], k)) for k in range(n_pieces)]
        by_cat.setdefault(res["category"], []).extend(names)
        seqs.append({k: v for k, v in res.items() if k != "long2short"} | {"pieces": names})
    sizes = {"audio_file_size": {}, "camera_file_size": {}, "motion_file_size": {}}
    for job in jobs:
        i = job.seq
        for key, fname in (("audio_file_size", f"a{i}.wav"), ("camera_file_size", f"c{i}.vmd"),
                           ("motion_file_size", f"m{i}.vmd")):
            sizes[key][fname] = (job.folder / fname).stat().st_size
    splits = DcmSplits(
        music_categories={c: [r["seq"] for r in results if r["category"] == c] for c in cats},
        long2short={r["seq"]: [tuple(p) for p in r["long2short"]] for r in results},
        lists=_assign(by_cat, rng), file_size=sizes)
    splits_dir = out / SPLIT
    write_dcm_splits(splits, splits_dir)
    model_path = out / MODEL
    write_mannequin(model_path)
    report = SynthDcmReport(out_dir=out, raw_dir=raw_dir, splits_dir=splits_dir, model_path=model_path,
                            release_dir=None, sequences=seqs, pieces=splits.lists,
                            minutes=float(sum(durations)) / 60.0)
    report.seconds["generate"] = time.perf_counter() - t0
    atomic_write_text(out / "synth.json", json.dumps({"preset": preset, "minutes": minutes, "seed": int(seed)}) + "\n")
    if build:
        t1 = time.perf_counter()
        report.build = build_dcm(raw_dir, model=model_path, splits_dir=splits_dir, out_dir=out / RELEASE,
                                 progress=progress, workers=n_workers, force=force)
        report.release_dir = out / RELEASE
        report.seconds["build"] = time.perf_counter() - t1
    return report
