"""``choreocam dance library build``: a motion library (:mod:`choreocam.synth.motion_library`) from real motion.

Sources:

* **An AIST++ folder** (``motions/*.pkl``, ``splits/``): the sequences of one split (default ``train``: the
  test and validation dances are the evaluation set and never enter a library built for shipping), without the
  ignore list. The tempo of each sequence is its music id's (``aistpp_music_bpm``); the beat phase is the one the
  stand-in music recorded (``music/standin.json``) or else measured the same way (:func:`envelope_phase` on the
  motion's speed envelope): the beats sit where the motion is slowest.
* **A folder of AMASS-layout ``.npz`` files** (what ``choreocam dance generate -o x.npz`` writes, or AMASS
  itself): every file is one sequence of genre ``--genre`` (default ``user``); its tempo is ``--bpm`` or estimated
  from the motion's speed envelope (librosa's tempo estimator on it), its phase as above.

Each sequence's floor is moved to ``y = 0`` (the 5th percentile of its lower ankle, put at the planted-ankle
height); the pelvis is the translation (EDGE's forward kinematics). **Capture glitches** are left out: frames where
a joint moves faster than :data:`GLITCH_JOINT_SPEED` or the body turns faster than :data:`GLITCH_ROOT_TURN`
(AIST++'s fits flip the body now and then: 2,228 of the training split's 801,802 frames) make the bars within
half a beat of them unusable.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from choreocam.core.errors import ConfigError, UsageError
from choreocam.core.paths import PathLike, check_output
from choreocam.evaluation.beat_align import motion_speed_envelope
from choreocam.geometry.smpl import SMPL_PELVIS_REST, smpl_forward_kinematics
from choreocam.pipelines.aistpp_standin import envelope_phase
from choreocam.synth.motion_library import (
    BAR_BEATS,
    MotionLibrary,
    SourceMotion,
    assemble_library,
    foot_contacts,
    resample_to_beats,
    write_motion_library,
)
from choreocam.synth.smpl_dance import ANKLE_HEIGHT

__all__ = [
    "AISTPP_ATTRIBUTION",
    "GLITCH_JOINT_SPEED",
    "GLITCH_ROOT_TURN",
    "LibraryBuildResult",
    "build_motion_library",
    "library_info",
    "motion_tempo",
]

#: The CC BY 4.0 attribution a library built from AIST++ carries (metadata ``license``).
AISTPP_ATTRIBUTION = (
    "Motion from the AIST++ dataset (Li, Yang, Ross, Kanazawa: AI Choreographer, ICCV 2021), (c) Google LLC, "
    "licensed CC BY 4.0 (https://creativecommons.org/licenses/by/4.0/); the choreography is from the AIST Dance "
    "Video Database (Tsuchida, Fukayama, Hamasaki, Goto, ISMIR 2019). Changed by choreocam: training split only, "
    "resampled onto each sequence's beat grid, floor moved to y = 0, ankle/toe/wrist/hand rotations (near zero in "
    "AIST++) dropped, rotations stored as float16, cut into 4-beat bars with a transition graph, bars near capture "
    "glitches left out."
)
_SPLITS = ("train", "val", "test", "all")
#: A joint faster than this (m/s, at 60 fps) is a capture glitch, not dance (AIST++'s 99.9th percentile: 12).
GLITCH_JOINT_SPEED = 14.0
#: The body turning faster than this (rad/s) is a capture glitch (the fastest pirouettes turn about 20).
GLITCH_ROOT_TURN = 25.0


@dataclass(frozen=True)
class LibraryBuildResult:
    """What :func:`build_motion_library` wrote and measured."""

    path: Path
    library: MotionLibrary
    bytes: int
    seconds_of_motion: float
    skipped: tuple[str, ...]

    def summary(self) -> str:
        lib = self.library
        genres = ", ".join(f"{g} {int((lib.bar_genre == i).sum())}" for i, g in enumerate(lib.genres))
        skipped = f"; skipped {len(self.skipped)} too short" if self.skipped else ""
        return (f"wrote {self.path} ({self.bytes / 1e6:.1f} MB): {len(lib.sequences)} sequences, "
                f"{self.seconds_of_motion / 60:.1f} min of motion, {lib.n_bars} bars ({genres}), "
                f"{lib.samples_per_beat} samples per beat, {len(lib.joints)} stored joints, float16 joint error "
                f"{lib.meta.get('joint_error_float16_mm', float('nan')):.2f} mm, "
                f"{lib.meta.get('bars_left_out_near_glitches', 0)} bars left out near capture glitches{skipped}")


def motion_tempo(joints: np.ndarray, fps: float, *, lo: float = 60.0, hi: float = 180.0) -> float:
    """A motion's tempo (BPM) from its speed envelope: librosa's tempo estimator on its decelerations (beats are
    where the motion slows), folded into ``[lo, hi)``, then refined within ±6 % (0.25-BPM steps) to the tempo whose
    folded envelope has the deepest minimum (:func:`envelope_phase`'s contrast)."""
    import librosa

    env = motion_speed_envelope(joints, fps=fps)
    onset = np.maximum(0.0, -np.diff(env, prepend=env[0]))  # deceleration: the motion arriving at a pose
    bpm = float(librosa.feature.tempo(onset_envelope=onset, sr=float(fps), hop_length=1, start_bpm=110.0,
                                      max_tempo=hi)[0])
    if not math.isfinite(bpm) or bpm <= 0:
        raise ConfigError("the motion has no measurable tempo; give --bpm")
    while bpm < lo:
        bpm *= 2
    while bpm >= hi:
        bpm /= 2
    candidates = np.arange(0.94 * bpm, 1.06 * bpm, 0.25)
    contrast = [envelope_phase(env, fps, float(c))[1] for c in candidates]
    return float(candidates[int(np.argmax(contrast))])


def _source(name: str, genre: str, poses: np.ndarray, pelvis: np.ndarray, fps: float, bpm: float, phase: float | None,
            samples_per_beat: int) -> SourceMotion:
    joints = np.asarray(smpl_forward_kinematics(poses, pelvis))
    if phase is None:
        phase, _ = envelope_phase(motion_speed_envelope(joints, fps=fps), fps, bpm)
    low = float(np.percentile(joints[:, [7, 8], 1].min(axis=1), 5))
    pelvis = pelvis.copy()
    pelvis[:, 1] -= low - ANKLE_HEIGHT
    p, t, times = resample_to_beats(poses, pelvis, fps=fps, bpm=bpm, phase_s=phase,
                                    samples_per_beat=samples_per_beat)
    contacts = foot_contacts(joints, fps=fps)
    frame = np.clip(np.rint(times * fps).astype(np.int64), 0, len(contacts) - 1)
    glitch = np.flatnonzero(_glitches(poses, joints, fps))
    usable = np.ones(times.size, bool)
    if glitch.size:  # samples within one sample spacing of a glitch step (between frames g and g + 1)
        step = 60.0 / bpm / samples_per_beat
        near = np.searchsorted((glitch + 0.5) / fps, times)
        before = np.abs(times - (glitch[np.clip(near - 1, 0, glitch.size - 1)] + 0.5) / fps)
        after = np.abs(times - (glitch[np.clip(near, 0, glitch.size - 1)] + 0.5) / fps)
        usable = np.minimum(before, after) > step
    return SourceMotion(name=name, genre=genre, bpm=bpm, poses=p, trans=t, contacts=contacts[frame], usable=usable)


def _glitches(poses: np.ndarray, joints: np.ndarray, fps: float) -> np.ndarray:
    """``(F − 1,)`` bool: the step from frame t to t + 1 is a capture glitch (module docstring)."""
    from choreocam.geometry.rotations import axis_angle_to_quaternion

    speed = (np.linalg.norm(np.diff(joints, axis=0), axis=-1) * fps).max(axis=1)
    q = np.asarray(axis_angle_to_quaternion(poses[:, 0]))
    turn = 2.0 * np.arccos(np.clip(np.abs(np.sum(q[1:] * q[:-1], axis=-1)), 0.0, 1.0)) * fps
    return (speed > GLITCH_JOINT_SPEED) | (turn > GLITCH_ROOT_TURN)


def _aistpp_sources(root: Path, split: str, samples_per_beat: int,
                    progress: Callable[[int, int], None] | None) -> tuple[list[SourceMotion], list[str], float]:
    from choreocam.audio.aistpp import aistpp_music_bpm, parse_aistpp_name
    from choreocam.data.aistpp import (
        AISTPP_FPS,
        aistpp_music_dir,
        aistpp_sequences,
        aistpp_used_sequences,
        read_aistpp_motion,
        read_standin_marker,
    )

    names = aistpp_used_sequences(root) if split == "all" else aistpp_sequences(root, split)
    if not names:
        raise UsageError(f"{root}: the {split} split has no sequence")
    marker = read_standin_marker(aistpp_music_dir(root)) if (root / "music").is_dir() else None
    phases = {s["name"]: float(s["phase_s"]) for s in (marker or {}).get("sequences", [])}
    out, skipped, seconds = [], [], 0.0
    for k, name in enumerate(names):
        m = read_aistpp_motion(root / "motions" / f"{name}.pkl")
        parsed = parse_aistpp_name(name)
        bpm = aistpp_music_bpm(parsed.music_id)
        try:
            out.append(_source(name, parsed.genre, m.poses.reshape(-1, 24, 3), m.translation + SMPL_PELVIS_REST,
                               AISTPP_FPS, bpm, phases.get(name), samples_per_beat))
            seconds += m.n_frames / AISTPP_FPS
        except ConfigError:
            skipped.append(name)
        if progress is not None:
            progress(k + 1, len(names))
    return out, skipped, seconds


def _npz_sources(folder: Path, genre: str, bpm: float | None, samples_per_beat: int,
                 progress: Callable[[int, int], None] | None) -> tuple[list[SourceMotion], list[str], float]:
    from choreocam.convert.smpl_export import read_amass_npz
    from choreocam.geometry.rotations import matrix_to_axis_angle

    files = sorted(folder.glob("*.npz"))
    if not files:
        raise UsageError(f"{folder}: no .npz file (a motion folder holds AMASS-layout .npz files or is an AIST++ "
                         f"folder with motions/)")
    out, skipped, seconds = [], [], 0.0
    for k, f in enumerate(files):
        seq = read_amass_npz(f)
        poses = np.asarray(matrix_to_axis_angle(seq.rotations))
        joints = np.asarray(smpl_forward_kinematics(seq.rotations, seq.translation, rotation_format="matrix"))
        tempo = float(bpm) if bpm is not None else motion_tempo(joints, seq.fps)
        try:
            out.append(_source(f.stem, genre, poses, np.asarray(seq.translation, np.float64), seq.fps, tempo, None,
                               samples_per_beat))
            seconds += seq.n_frames / seq.fps
        except ConfigError:
            skipped.append(f.stem)
        if progress is not None:
            progress(k + 1, len(files))
    return out, skipped, seconds


def build_motion_library(source: PathLike, out: PathLike, *, split: str = "train", samples_per_beat: int = 8,
                         neighbours: int = 12, genre: str = "user", bpm: float | None = None, force: bool = False,
                         progress: Callable[[int, int], None] | None = None) -> LibraryBuildResult:
    """Build a motion library from an AIST++ folder or a folder of AMASS ``.npz`` files (module docstring).

    Args:
        source: the folder.
        out: the ``.safetensors`` file to write.
        split: AIST++ only: ``train`` (default), ``val``, ``test`` or ``all``.
        samples_per_beat: beat resolution (8: 0.27 cm mean joint error against the 60-fps AIST++ motion).
        neighbours: transitions kept per bar.
        genre, bpm: ``.npz`` folders only: the genre code of every file, and their tempo (default: estimated).
        force: overwrite ``out``.
        progress: called with (done, total) per source file.

    Raises:
        UsageError: a missing folder, an existing output (without ``force``), no usable sequence.
        ConfigError: bad options. FormatError: an unreadable motion file.
    """
    src, dst = Path(source), Path(out)
    if not src.is_dir():
        raise UsageError(f"{src}: not a folder (give an AIST++ folder or a folder of .npz motions)")
    if dst.suffix.lower() != ".safetensors":
        raise UsageError(f"{dst}: -o must end in .safetensors")
    if split not in _SPLITS:
        raise UsageError(f"--split must be one of {', '.join(_SPLITS)}, got {split!r}")
    if not (isinstance(samples_per_beat, int) and 2 <= samples_per_beat <= 32):
        raise UsageError(f"--samples-per-beat must be an integer in 2..32, got {samples_per_beat!r}")
    if not (isinstance(neighbours, int) and 1 <= neighbours <= 64):
        raise UsageError(f"--neighbours must be an integer in 1..64, got {neighbours!r}")
    if bpm is not None and not (math.isfinite(bpm) and 30 <= bpm <= 300):
        raise UsageError(f"--bpm must be in 30..300, got {bpm!r}")
    if not genre or not genre.isascii() or not genre.replace("-", "").replace("_", "").isalnum():
        raise UsageError(f"--genre must be a short ASCII code such as 'user' or 'PO', got {genre!r}")
    check_output(dst, force=force, inputs=[])
    if (src / "motions").is_dir():
        sources, skipped, seconds = _aistpp_sources(src, split, samples_per_beat, progress)
        meta: dict[str, Any] = {"source": "AIST++", "split": split, "license": AISTPP_ATTRIBUTION}
    else:
        sources, skipped, seconds = _npz_sources(src, genre, bpm, samples_per_beat, progress)
        meta = {"source": "npz folder", "license": "the licence of the source motion"}
    if not sources:
        raise UsageError(f"{src}: no sequence is at least one bar long")
    meta["build"] = {"samples_per_beat": samples_per_beat, "neighbours": neighbours}
    library = assemble_library(sources, samples_per_beat=samples_per_beat, neighbours=neighbours, meta=meta)
    path = write_motion_library(library, dst)
    return LibraryBuildResult(path=path, library=library, bytes=path.stat().st_size, seconds_of_motion=seconds,
                              skipped=tuple(skipped))



def library_info(path: PathLike | None = None) -> str:
    """``choreocam dance library info``: a library's source, size, genres (bars, tempi) and licence."""
    from choreocam.synth.motion_library import bundled_library_path, read_motion_library

    p = Path(path) if path is not None else bundled_library_path()
    lib = read_motion_library(p)
    bpm = lib.bar_bpm
    seconds = sum(s.length for s in lib.sequences) / lib.samples_per_beat
    minutes = float(np.sum([s.length / lib.samples_per_beat * 60.0 / s.bpm for s in lib.sequences])) / 60.0
    lines = [f"{p}: {p.stat().st_size / 1e6:.1f} MB, {lib.meta.get('source')} ({lib.meta.get('split', '-')}), "
             f"{len(lib.sequences)} sequences, {minutes:.0f} min of motion ({seconds:.0f} beats), {lib.n_bars} bars "
             f"of {BAR_BEATS} beats, {lib.samples_per_beat} samples per beat, {lib.graph_next.shape[1]} transitions "
             f"per bar",
             "| genre | bars | tempo (BPM) |", "|---|---|---|"]
    for i, g in enumerate(lib.genres):
        sel = lib.bar_genre == i
        lines.append(f"| {g} | {int(sel.sum())} | {bpm[sel].min():.0f}-{bpm[sel].max():.0f} |")
    lines.append(f"licence: {lib.meta.get('license', 'not recorded')}")
    return "\n".join(lines)
