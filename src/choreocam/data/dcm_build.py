"""Build DCM's processed release from its raw layout: the DanceCamera3D pipeline (spec §0 steps 0–5.1), vectorized.

Input: ``raw_dir/amc{i}/a{i}.wav, c{i}.vmd, m{i}.vmd`` (i = 0, 1, …), a character model (PMX/PMD),
and the split folder (``music_categories.json``, ``long2short.json``, ``train.json``,
``validation.json``, ``test.json``, optionally ``file_size.json``; spec §4.1–§4.2). Output, in
``out_dir/{Train,Validation,Test}/``: ``Audio/``, ``CameraCentric/``,
``Simplified_MotionGlobalTransform/`` and ``BoneMask/`` with the reference's file names (§4.2).

choreocam addition (not in DCM): the split folder may hold ``no_music.json``, a list of sequence ids whose
``a{i}.wav`` is a silent placeholder (a dance and camera without their song, e.g. assembled by
:func:`choreocam.pipelines.dcm_assemble.assemble_dcm_raw`). The build then writes
``out_dir/{split}/no_music.json`` (the piece names of that split from those sequences), and the window
dataset, the camera training task and the evaluation drop the music condition of those pieces
(:class:`choreocam.data.dcm.DcmWindowDataset`'s ``music_available``).

Per sequence, exactly as the reference (spec sections in brackets):

0. *(external in the reference)* the motion VMD is played on the model
   (:func:`choreocam.convert.mmd_playback.bake_motion`, F frames = last bone key + 1) and the 60
   joints' right-handed global matrices are taken (joints the model lacks: rotation of the nearest
   DCM ancestor present, position from :func:`~choreocam.convert.mmd_playback.dcm_joint_positions`).
1. Alignment [§4.3]: with the audio at its native rate sr, ``L = min(⌊len/sr·30⌋, F)``; then
   ``L = K + 1`` with K the largest camera key frame below L; audio truncated to ``⌊L/30·sr⌋ + 1``
   samples (if longer), motion to L frames, camera keys to those < L.
2. Camera [§1.6, §3.2]: in-betweened in ``dcm`` mode (frames 0 … L−2; key A's target-X curve drives
   every channel), then camera-centric with the Saba rotation order and |d|; axes re-normalised.
3. Cutting [§4.4] by ``long2short.json``: piece [a, b] takes audio samples
   ``[⌊a/30·sr⌋, ⌈(b+1)/30·sr⌉)``, motion frames a…b and camera frames a…b (list slicing, so the
   last piece's camera has b − a frames); an empty list keeps the sequence whole.
4. Category split [§4.2]: a piece goes to the folder whose list names it (``C_66_6``); unlisted
   pieces are skipped (counted in the report).
5. Visibility masks [§4.5 step 1, §6.2]: T = min(camera, motion) frames, rule ``"dcm"``.

Numbers are written rounded to 6 decimals (float32 precision for MMD-sized values; the large motion
files as ``1234567e-6``, which any JSON reader parses to 1.234567); the masks are computed from the
rounded values, so recomputing them from the files gives the same masks.
Fixed reference bugs (spec §10.2): duplicate camera key frames keep the later key instead of stopping
the frame loop. Inferred details: ``FrameTime`` of a cut camera and ``BoneKeyFrameNumber`` of a cut
motion are the piece's frame counts; each motion record keeps its ``FrameTime`` of the aligned sequence.
The audio is written as mono 16-bit PCM at the native rate (the reference reads it with librosa's
default mono mix-down).
"""

from __future__ import annotations

import json
import math
import os
import re
import time
import warnings
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from choreocam.core.errors import ConfigError, FormatError, UsageError
from choreocam.core.paths import PathLike, atomic_write, atomic_write_text

__all__ = [
    "CAMERA_CENTRIC_KEYS",
    "CATEGORY_LETTERS",
    "DCM_FPS",
    "DCM_SPLITS",
    "GT_KEYS",
    "MAX_PIECE_FRAMES",
    "MIN_PIECE_FRAMES",
    "SPLIT_FILES",
    "DcmBuildReport",
    "NO_MUSIC_FILE",
    "DcmSplits",
    "PieceName",
    "align_length",
    "build_dcm",
    "camera_centric_arrays",
    "dcm_global_transforms",
    "missing_standard_bones",
    "random_long2short",
    "standard_bone_names",
    "raw_sequences",
    "read_dcm_splits",
    "write_dcm_splits",
]

DCM_FPS = 30.0
#: The processed release's split folders, in order.
DCM_SPLITS = ("Train", "Validation", "Test")
#: Split folder → its list file in the split folder.
SPLIT_FILES = {"Train": "train.json", "Validation": "validation.json", "Test": "test.json"}
#: Music category → the letter that starts its piece names.
CATEGORY_LETTERS = {"Chinese": "C", "Japanese": "J", "Korean": "K", "English": "E"}
#: Split-folder file (sequence ids) and release split-folder file (piece names) of the music-less pieces.
NO_MUSIC_FILE = "no_music.json"
#: Piece lengths of the reference's cutter: 17 s … 35 s at 30 fps.
MIN_PIECE_FRAMES, MAX_PIECE_FRAMES = 17 * 30, 35 * 30
#: Keys of a ``CameraCentric/c*.json`` file, in the reference's order (spec §3.2).
CAMERA_CENTRIC_KEYS = ("FrameTime", "camera_eye", "camera_z", "camera_y", "camera_x", "Distance", "Position",
                       "Rotation", "Fov")
#: Keys of a ``Simplified_MotionGlobalTransform/m*_gt.json`` file and of its records (spec §2.1).
GT_KEYS = ("BoneKeyFrameNumber", "BoneKeyFrameTransformRecord")
GT_RECORD_KEYS = ("FrameTime", "Transform")
DECIMALS = 6
_NAME = re.compile(r"^([A-Z])_(\d+)(?:_(\d+))?$")
#: (stage, done, total)
Progress = Callable[[str, int, int], None]


# -- names and split files -------------------------------------------------------------------------
@dataclass(frozen=True, order=True)
class PieceName:
    """A piece of the processed release: ``C_66_6`` = category letter C, sequence 66, piece 6 (``C_6``: uncut)."""

    category: str
    seq: int
    piece: int | None = None

    @classmethod
    def parse(cls, name: str, *, where: str = "piece name") -> PieceName:
        """Parse ``"{Cat}_{id}_{piece}"`` or ``"{Cat}_{id}"``.

        Raises:
            FormatError: the name does not follow that pattern (``where`` names the file it came from).
        """
        m = _NAME.match(str(name))
        if not m:
            raise FormatError(f"{where}: {name!r} is not a DCM piece name like 'C_66_6' or 'K_28'")
        return cls(m.group(1), int(m.group(2)), None if m.group(3) is None else int(m.group(3)))

    def __str__(self) -> str:
        return f"{self.category}_{self.seq}" + ("" if self.piece is None else f"_{self.piece}")

    @property
    def stem(self) -> str:
        """``66_6`` (cut) or ``6`` (uncut): what follows the letter in the file names."""
        return f"{self.seq}" + ("" if self.piece is None else f"_{self.piece}")

    @property
    def audio_file(self) -> str:
        return f"a{self.stem}_{self.category}.wav"

    @property
    def camera_file(self) -> str:
        return f"c{self.stem}.json"

    @property
    def motion_file(self) -> str:
        return f"m{self.stem}_gt.json"

    @property
    def mask_file(self) -> str:
        return f"bm{self.stem}.json"


@dataclass
class DcmSplits:
    """The split folder's content (spec §4.1–§4.2).

    Attributes:
        music_categories: category name → sequence ids.
        long2short: sequence id → list of (start_frame, end_frame) pieces (empty: uncut).
        lists: split folder name (``Train``, ``Validation``, ``Test``) → piece names.
        file_size: ``file_size.json`` content, or None when absent.
        no_music: ``no_music.json`` content: sequence ids whose audio is a silent placeholder (the music
            condition is dropped for their pieces); empty when the file is absent (every DCM sequence has music).
    """

    music_categories: dict[str, list[int]]
    long2short: dict[int, list[tuple[int, int]]]
    lists: dict[str, list[str]]
    file_size: dict[str, dict[str, int]] | None = None
    no_music: list[int] = field(default_factory=list)

    def category_of(self) -> dict[int, str]:
        """Sequence id → category letter."""
        out: dict[int, str] = {}
        for cat, ids in self.music_categories.items():
            for i in ids:
                out[int(i)] = CATEGORY_LETTERS.get(cat, cat[:1].upper())
        return out

    def split_of(self) -> dict[str, str]:
        """Piece name → split folder."""
        return {name: split for split, names in self.lists.items() for name in names}

    def piece_names(self, seq: int) -> list[PieceName]:
        """The pieces a sequence is cut into (one uncut piece when its long2short list is empty)."""
        cat = self.category_of()[seq]
        n = len(self.long2short[seq])
        return [PieceName(cat, seq, None)] if n == 0 else [PieceName(cat, seq, k) for k in range(n)]


def _load_json(path: Path) -> Any:
    if not path.is_file():
        raise FormatError(f"{path}: file is missing")
    try:
        return json.loads(path.read_bytes())
    except (ValueError, UnicodeDecodeError) as exc:
        raise FormatError(f"{path}: not valid JSON ({exc})") from None


def read_dcm_splits(splits_dir: PathLike) -> DcmSplits:
    """Read and validate the split folder.

    Raises:
        FormatError: a file is missing, is not JSON, or has the wrong structure; the message names the file.
    """
    d = Path(splits_dir)
    if not d.is_dir():
        raise FormatError(f"{d}: split folder does not exist")
    p = d / "music_categories.json"
    cats = _load_json(p)
    if not isinstance(cats, dict) or not all(isinstance(v, list) for v in cats.values()):
        raise FormatError(f"{p}: expected {{category: [sequence ids]}}")
    try:
        music = {str(k): [int(i) for i in v] for k, v in cats.items()}
    except (TypeError, ValueError):
        raise FormatError(f"{p}: sequence ids must be integers") from None
    seen: dict[int, str] = {}
    for cat, ids in music.items():
        for i in ids:
            if i in seen:
                raise FormatError(f"{p}: sequence {i} is in both {seen[i]!r} and {cat!r}")
            seen[i] = cat
    p = d / "long2short.json"
    raw = _load_json(p)
    if not isinstance(raw, dict):
        raise FormatError(f"{p}: expected {{sequence id: [[start, end], ...]}}")
    l2s: dict[int, list[tuple[int, int]]] = {}
    for k, v in raw.items():
        try:
            pieces = [(int(a), int(b)) for a, b in v]
            seq = int(k)
        except (TypeError, ValueError):
            raise FormatError(f"{p}: entry {k!r} must be a list of [start_frame, end_frame] pairs") from None
        for a, b in pieces:
            if not 0 <= a < b:
                raise FormatError(f"{p}: sequence {k}: piece [{a}, {b}] must have 0 <= start < end")
        l2s[seq] = pieces
    lists: dict[str, list[str]] = {}
    for split, fname in SPLIT_FILES.items():
        p = d / fname
        names = _load_json(p)
        if not isinstance(names, list) or not all(isinstance(n, str) for n in names):
            raise FormatError(f"{p}: expected a list of piece names")
        for n in names:
            PieceName.parse(n, where=str(p))
        lists[split] = list(names)
    sizes = None
    p = d / "file_size.json"
    if p.exists():
        doc = _load_json(p)
        want = ("audio_file_size", "camera_file_size", "motion_file_size")
        if not isinstance(doc, dict) or not all(isinstance(doc.get(k), dict) for k in want):
            raise FormatError(f"{p}: expected the keys {', '.join(want)}, each {{file name: bytes}}")
        try:
            sizes = {k: {str(f): int(n) for f, n in doc[k].items()} for k in want}
        except (TypeError, ValueError):
            raise FormatError(f"{p}: file sizes must be integers") from None
    no_music: list[int] = []
    p = d / NO_MUSIC_FILE
    if p.exists():
        doc = _load_json(p)
        if not isinstance(doc, list) or not all(isinstance(i, int) and not isinstance(i, bool) for i in doc):
            raise FormatError(f"{p}: expected a list of sequence ids (integers) whose audio is a silent placeholder")
        unknown = sorted(set(doc) - set(seen))
        if unknown:
            raise FormatError(f"{p}: sequences {unknown} are not in music_categories.json")
        no_music = sorted(set(doc))
    return DcmSplits(music, l2s, lists, sizes, no_music)


def _dumps(obj: Any) -> str:
    return json.dumps(obj, ensure_ascii=False, separators=(",", ":"))


def write_dcm_splits(splits: DcmSplits, splits_dir: PathLike) -> None:
    """Write a split folder (atomic JSON files) that :func:`read_dcm_splits` reads back."""
    d = Path(splits_dir)
    d.mkdir(parents=True, exist_ok=True)
    atomic_write_text(d / "music_categories.json", json.dumps(splits.music_categories, indent=1) + "\n")
    atomic_write_text(d / "long2short.json", json.dumps({str(k): [list(p) for p in v]
                                                         for k, v in sorted(splits.long2short.items())}) + "\n")
    for split, fname in SPLIT_FILES.items():
        atomic_write_text(d / fname, json.dumps(splits.lists.get(split, []), indent=1) + "\n")
    if splits.file_size is not None:
        atomic_write_text(d / "file_size.json", json.dumps(splits.file_size, indent=1) + "\n")
    if splits.no_music:
        atomic_write_text(d / NO_MUSIC_FILE, json.dumps(sorted(splits.no_music)) + "\n")


def raw_sequences(raw_dir: PathLike) -> dict[int, Path]:
    """``amc{i}`` folders of a raw release by sequence id (sorted by the integer, as the reference does)."""
    d = Path(raw_dir)
    if not d.is_dir():
        raise UsageError(f"{d}: raw DCM folder does not exist")
    out = {}
    for p in d.iterdir():
        m = re.fullmatch(r"amc(\d+)", p.name)
        if m and p.is_dir():
            out[int(m.group(1))] = p
    return dict(sorted(out.items()))


# -- the steps, as pure functions ----------------------------------------------------------------
def align_length(n_audio_samples: int, sr: float, n_motion_frames: int, camera_frames: np.ndarray) -> int:
    """The aligned frame count L of spec §4.3 (audio, motion and camera keys → L; camera frames 0 … L−2).

    Raises:
        FormatError: no camera key lies before the shorter of audio and motion.
    """
    n = min(int(math.floor(n_audio_samples / sr * DCM_FPS)), int(n_motion_frames))
    frames = np.asarray(camera_frames, np.int64)
    before = frames[frames < n]
    if before.size == 0:
        raise FormatError(f"no camera key before frame {n} (the end of the shorter of audio and motion)")
    return int(before.max()) + 1


def random_long2short(key_frames: Sequence[int] | np.ndarray, rng: np.random.Generator, *,
                      min_frames: int = MIN_PIECE_FRAMES, max_frames: int = MAX_PIECE_FRAMES) -> list[tuple[int, int]]:
    """The reference's random cutter (spec §4.4): pieces between camera keys, 17–35 s each.

    While the span from the current start to the last key exceeds ``max_frames``, a key between
    ``min_frames`` and ``max_frames`` after the start that leaves at least ``min_frames`` is drawn
    uniformly (the reference draws any key and rejects those; the accepted key has this
    distribution); then the last piece ends at the last key. A sequence of at most ``max_frames``
    is not cut (empty list). When no key qualifies, the rest is kept as one longer piece (with a warning).
    """
    keys = np.unique(np.asarray(key_frames, np.int64))
    if keys.size == 0:
        raise ConfigError("random_long2short needs at least one key frame")
    last = int(keys[-1])
    start = 0
    if last - start <= max_frames:
        return []
    out: list[tuple[int, int]] = []
    while last - start > max_frames:
        ok = keys[(keys - start >= min_frames) & (keys - start <= max_frames) & (last - keys >= min_frames)]
        if ok.size == 0:
            warnings.warn(f"no camera key 17–35 s after frame {start}; the piece to {last} stays longer",
                          stacklevel=2)
            break
        key = int(ok[int(rng.integers(0, ok.size))])
        out.append((start, key))
        start = key
    out.append((start, last))
    return out


def camera_centric_arrays(distance: np.ndarray, target: np.ndarray, rotation: np.ndarray, fov: np.ndarray
                          ) -> dict[str, np.ndarray]:
    """Camera-centric arrays of spec §3.2 (Saba's order, |d|, axes re-normalised) from in-betweened MMD values.

    Returns:
        ``camera_eye``, ``camera_z``, ``camera_y``, ``camera_x`` (T, 3) right-handed; ``Distance`` (T,)
        signed, ``Position`` (T, 3) left-handed as stored, ``Rotation`` (T, 3) radians, ``Fov`` (T,) degrees.
    """
    from choreocam.geometry.camera import mmd_camera_pose  # noqa: PLC0415

    distance = np.asarray(distance, np.float64)
    target = np.asarray(target, np.float64)
    rotation = np.asarray(rotation, np.float64)
    pose = mmd_camera_pose(distance, target, rotation, convention="dcm")

    def unit(v: np.ndarray) -> np.ndarray:
        return v / np.linalg.norm(v, axis=-1, keepdims=True)

    return {"camera_eye": np.asarray(pose.eye), "camera_z": unit(pose.z_axis), "camera_y": unit(pose.y_axis),
            "camera_x": unit(pose.x_axis), "Distance": distance, "Position": target, "Rotation": rotation,
            "Fov": np.asarray(fov, np.float64)}


def dcm_global_transforms(baked: Any) -> np.ndarray:
    """(F, 60, 4, 4) float64 right-handed global matrices of the 60 DCM joints of a baked motion.

    Joints the model lacks take the rotation of their nearest DCM ancestor present (identity if none)
    and the position of :func:`~choreocam.convert.mmd_playback.dcm_joint_positions`.
    """
    from choreocam.convert.mmd_playback import dcm_joint_positions  # noqa: PLC0415
    from choreocam.geometry.skeletons import DCM_JOINTS, DCM_PARENTS  # noqa: PLC0415

    index = {n: i for i, n in enumerate(baked.bone_names)}
    f = baked.world.shape[0]
    out = np.zeros((f, len(DCM_JOINTS), 4, 4))
    out[..., :, :] = np.eye(4)
    for j in range(len(DCM_JOINTS)):
        k, src = j, None
        while k >= 0 and src is None:
            src = index.get(DCM_JOINTS[k])
            k = DCM_PARENTS[k]
        if src is not None:
            out[:, j, :3, :3] = baked.world[:, src, :3, :3]
    out[:, :, :3, 3] = dcm_joint_positions(baked, warn=False)
    return out


def _visibility(joints: np.ndarray, cam: Mapping[str, np.ndarray]) -> np.ndarray:
    from choreocam.geometry.camera import CameraPose, joint_visibility  # noqa: PLC0415

    pose = CameraPose(eye=cam["camera_eye"], x_axis=cam["camera_x"], y_axis=cam["camera_y"], z_axis=cam["camera_z"])
    return joint_visibility(joints, pose, cam["Fov"], rule="dcm")


# -- writing ---------------------------------------------------------------------------------------
def _r(a: np.ndarray) -> np.ndarray:
    return np.round(np.asarray(a, np.float64), DECIMALS) + 0.0  # + 0.0: no "-0.0" in the files


def _camera_doc(cam: Mapping[str, np.ndarray]) -> dict[str, Any]:
    doc: dict[str, Any] = {"FrameTime": int(len(cam["Fov"]))}
    for k in CAMERA_CENTRIC_KEYS[1:]:
        doc[k] = cam[k].tolist()
    return doc


def _gt_text(transforms: np.ndarray, frame_times: np.ndarray) -> str:
    """The gt JSON text of (F, 960) column-major matrices (already rounded to :data:`DECIMALS`).

    The numbers are written as integers with a decimal exponent (``1234567e-6``): valid JSON numbers
    that every reader parses to the same float as ``1.234567``, at half the cost of float formatting.
    """
    q = np.rint(np.asarray(transforms) * 10.0 ** DECIMALS).astype(np.int64)
    if len(q) == 0:
        return _dumps({"BoneKeyFrameNumber": 0, "BoneKeyFrameTransformRecord": []})
    exp = f"e-{DECIMALS}"
    rows = json.dumps(q.tolist(), separators=(",", ":"))[2:-2].replace(",", exp + ",").split(f"]{exp},[")
    recs = ",".join(f'{{"FrameTime":{t},"Transform":[{r}{exp}]}}'
                    for t, r in zip(frame_times.tolist(), rows, strict=True))
    return f'{{"BoneKeyFrameNumber":{len(rows)},"BoneKeyFrameTransformRecord":[{recs}]}}'


def _write_wav(path: Path, y: np.ndarray, sr: float) -> None:
    import soundfile  # noqa: PLC0415

    atomic_write(path, lambda fh: soundfile.write(fh, y, int(round(sr)), subtype="PCM_16", format="WAV"))


# -- the build -------------------------------------------------------------------------------------
@dataclass
class DcmBuildReport:
    """What :func:`build_dcm` did.

    Attributes:
        out_dir: the release folder (holding Train/, Validation/, Test/).
        counts: sequences, pieces written, pieces skipped (unlisted), listed pieces whose sequence is missing,
            frames and minutes written.
        seconds: wall seconds per stage (summed over sequences; ``total`` is the wall time of the build).
        pieces: split → piece names written.
        warnings: recoverable problems met.
    """

    out_dir: Path
    counts: dict[str, Any] = field(default_factory=dict)
    seconds: dict[str, float] = field(default_factory=dict)
    pieces: dict[str, list[str]] = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)

    def to_dict(self) -> dict[str, Any]:
        return {"out_dir": str(self.out_dir), "counts": self.counts,
                "seconds": {k: round(v, 3) for k, v in self.seconds.items()},
                "pieces": self.pieces, "warnings": self.warnings}


@dataclass(frozen=True)
class _Job:
    seq: int
    folder: Path
    pieces: tuple[tuple[str, int, int] | tuple[str, None, None], ...]  # (name, a, b); a is None: uncut
    targets: tuple[str | None, ...]  # split folder per piece (None: skip)
    out_dir: Path


_MODEL: Any = None


def _init_worker(model: Any) -> None:
    global _MODEL
    _MODEL = model


_STANDARD_BONES: frozenset[str] | None = None


def standard_bone_names() -> frozenset[str]:
    """The MMD standard bone names: those of choreocam's mannequin (全ての親, センター, グルーブ, 腰, 上半身2, ...)."""
    global _STANDARD_BONES
    if _STANDARD_BONES is None:
        from choreocam.convert.mannequin import build_mannequin  # noqa: PLC0415

        _STANDARD_BONES = frozenset(build_mannequin().skeleton.names)
    return _STANDARD_BONES


def missing_standard_bones(motion: Any, model: Any) -> dict[str, int]:
    """Standard MMD bones that ``motion`` keys and ``model`` lacks → their key counts (their motion is lost when
    the motion is played on that model: グルーブ carries the vertical bounce of many dances, 上半身2 the chest)."""
    names = set(model.skeleton.names)
    std = standard_bone_names()
    out: dict[str, int] = {}
    for n in motion.bone_names():
        if n in std and n not in names:
            out[n] = out.get(n, 0) + 1
    return dict(sorted(out.items(), key=lambda kv: -kv[1]))


def _process(job: _Job) -> dict[str, Any]:
    """One raw sequence → its pieces in the release folders. Returns stats and seconds per stage."""
    from choreocam.audio.io import load_audio  # noqa: PLC0415
    from choreocam.convert.mmd_playback import bake_motion, camera_keys  # noqa: PLC0415
    from choreocam.formats.vmd import read_vmd  # noqa: PLC0415
    from choreocam.geometry.interpolation import sample_camera  # noqa: PLC0415

    sec: dict[str, float] = {}
    t = time.perf_counter()

    def lap(stage: str) -> None:
        nonlocal t
        now = time.perf_counter()
        sec[stage] = sec.get(stage, 0.0) + now - t
        t = now

    i = job.seq
    wav, cvmd, mvmd = (job.folder / f"{p}{i}.{e}" for p, e in (("a", "wav"), ("c", "vmd"), ("m", "vmd")))
    for p in (wav, cvmd, mvmd):
        if not p.is_file():
            raise FormatError(f"{p}: raw file is missing")
    y, sr = load_audio(wav, sr=None, mono=True)
    lap("audio")
    motion = read_vmd(mvmd)
    if len(motion.bones) == 0:
        raise FormatError(f"{mvmd}: the motion has no bone keys")
    notes = []
    lost = missing_standard_bones(motion, _MODEL)
    if lost:
        notes.append(f"{mvmd}: keys standard bones the model lacks, whose motion is lost: "
                     + ", ".join(f"{n} ({k} keys)" for n, k in list(lost.items())[:6])
                     + "; play it on a model with the full standard bone set (e.g. choreocam model mannequin)")
    camera = read_vmd(cvmd)
    if len(camera.cameras) == 0:
        raise FormatError(f"{cvmd}: the camera file has no camera keys")
    lap("read")
    baked = bake_motion(_MODEL, motion, fps=DCM_FPS)
    lap("bake")
    try:
        n = align_length(len(y), sr, baked.n_frames, camera.cameras["frame"])
    except FormatError as exc:
        raise FormatError(f"{cvmd}: {exc}") from None
    y = y[: int(math.floor(n / DCM_FPS * sr)) + 1]
    keys = camera_keys(camera)
    keep = keys.frame < n
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        s = sample_camera(keys.select(np.nonzero(keep)[0]), fps=DCM_FPS, mode="dcm")
    cam = {k: _r(v) for k, v in camera_centric_arrays(s.distance, s.target, s.rotation, s.fov).items()}
    lap("camera")
    tr = dcm_global_transforms(baked)[:n]
    tr = _r(np.swapaxes(tr, -1, -2).reshape(n, 960))  # column-major 4×4 blocks, joint-major
    joints = tr.reshape(n, 60, 16)[:, :, 12:15]
    lap("transforms")
    written = []
    frames = 0
    for (name, a, b), split in zip(job.pieces, job.targets, strict=True):
        if split is None:
            continue
        pn = PieceName.parse(name)
        if a is None:
            a, b = 0, n - 1
        if b > n - 1:
            raise FormatError(f"long2short.json: piece {name} ends at frame {b}, after the aligned sequence "
                              f"{i} (frames 0..{n - 1})")
        ya = y[int(math.floor(a / DCM_FPS * sr)): int(math.ceil((b + 1) / DCM_FPS * sr))]
        pc = {k: v[a: b + 1] for k, v in cam.items()}
        pj, pt = joints[a: b + 1], tr[a: b + 1]
        lap("cut")
        tcm = min(len(pc["Fov"]), len(pj))
        mask = _visibility(pj[:tcm], {k: v[:tcm] for k, v in pc.items()}).astype(np.int64)
        lap("masks")
        base = job.out_dir / split
        _write_wav(base / "Audio" / pn.audio_file, ya, sr)
        atomic_write_text(base / "CameraCentric" / pn.camera_file, _dumps(_camera_doc(pc)))
        atomic_write_text(base / "Simplified_MotionGlobalTransform" / pn.motion_file,
                          _gt_text(pt, np.arange(a, b + 1)))
        atomic_write_text(base / "BoneMask" / pn.mask_file, _dumps({"bone_mask": mask.tolist()}))
        lap("write")
        written.append((split, name))
        frames += len(pc["Fov"])
    return {"seq": i, "written": written, "frames": frames, "aligned": n, "seconds": sec, "warnings": notes}


def _resolve_model(model: Any) -> Any:
    from choreocam.formats.mmd_model import MmdModel  # noqa: PLC0415
    from choreocam.formats.model import read_model  # noqa: PLC0415

    if isinstance(model, MmdModel):
        return model
    if isinstance(model, str | os.PathLike):
        p = Path(model)
        if not p.is_file():
            raise UsageError(f"{p}: model file does not exist")
        return read_model(p)
    raise ConfigError(f"model must be a PMX/PMD path or an MmdModel, got {type(model).__name__}")


def _check_sizes(raw: dict[int, Path], sizes: dict[str, dict[str, int]], where: Path) -> list[str]:
    problems = []
    for section, prefix, ext in (("audio_file_size", "a", "wav"), ("camera_file_size", "c", "vmd"),
                                 ("motion_file_size", "m", "vmd")):
        for i, folder in raw.items():
            fname = f"{prefix}{i}.{ext}"
            want = sizes[section].get(fname)
            if want is None:
                continue
            p = folder / fname
            got = p.stat().st_size if p.is_file() else None
            if got != want:
                problems.append(f"{p}: {got if got is not None else 'missing'} bytes, {where} says {want}")
    return problems


def build_dcm(
    raw_dir: PathLike,
    *,
    model: PathLike | Any,
    splits_dir: PathLike,
    out_dir: PathLike,
    check_sizes: bool = True,
    progress: Progress | None = None,
    workers: int | None = None,
    force: bool = False,
) -> DcmBuildReport:
    """Build the processed DCM release (module docstring) from the raw layout.

    Args:
        raw_dir: folder of ``amc{i}/`` sub-folders.
        model: the character model (PMX/PMD path, or an :class:`~choreocam.formats.mmd_model.MmdModel`).
        splits_dir: the split folder.
        out_dir: the release folder to create (Train/, Validation/, Test/ inside).
        check_sizes: compare the raw files' byte sizes with ``file_size.json`` when the split folder has one.
        progress: called as ``progress("sequences", done, total)``.
        workers: processes (default: up to the CPU count, at most the number of sequences; 1 = in process).
        force: write into existing, non-empty split folders (files of the same names are replaced).

    Returns:
        A :class:`DcmBuildReport`.

    Raises:
        FormatError: a raw or split file is missing, malformed or the wrong size (the message names it).
        UsageError: missing folders, outputs that exist (without ``force``) or that are the inputs.
    """
    t0 = time.perf_counter()
    raw_path, splits_path, out = Path(raw_dir), Path(splits_dir), Path(out_dir)
    for a, b in ((out, raw_path), (out, splits_path)):
        if a.resolve() == b.resolve():
            raise UsageError(f"{out}: output folder is the input folder {b}")
    raw = raw_sequences(raw_path)
    if not raw:
        raise UsageError(f"{raw_path}: no amc{{i}} folders found (expected amc0/a0.wav, c0.vmd, m0.vmd, ...)")
    splits = read_dcm_splits(splits_path)
    report = DcmBuildReport(out_dir=out)
    if check_sizes and splits.file_size is not None:
        bad = _check_sizes(raw, splits.file_size, splits_path / "file_size.json")
        if bad:
            more = f" (and {len(bad) - 10} more)" if len(bad) > 10 else ""
            raise FormatError("raw files differ from file_size.json: " + "; ".join(bad[:10]) + more)
    cats = splits.category_of()
    for i in raw:
        if i not in cats:
            raise FormatError(f"{splits_path / 'music_categories.json'}: sequence {i} (folder amc{i}) has no category")
        if i not in splits.long2short:
            raise FormatError(f"{splits_path / 'long2short.json'}: sequence {i} (folder amc{i}) has no entry")
    split_of = splits.split_of()
    for name in split_of:
        pn = PieceName.parse(name)
        if pn.seq in cats and cats[pn.seq] != pn.category:
            raise FormatError(f"{splits_path / SPLIT_FILES[split_of[name]]}: {name} is category {pn.category} but "
                              f"music_categories.json puts sequence {pn.seq} in {cats[pn.seq]}")
    missing = sorted(n for n in split_of if PieceName.parse(n).seq not in raw)
    if missing:
        report.warnings.append(f"{len(missing)} listed pieces have no raw sequence: {', '.join(missing[:10])}")
        warnings.warn(report.warnings[-1], stacklevel=2)
    for split in DCM_SPLITS:
        base = out / split
        if base.is_dir() and any(base.iterdir()) and not force:
            raise UsageError(f"{base}: exists and is not empty; choose another output folder or pass force")
        for sub in ("Audio", "CameraCentric", "Simplified_MotionGlobalTransform", "BoneMask"):
            (base / sub).mkdir(parents=True, exist_ok=True)
    mmd_model = _resolve_model(model)

    jobs = []
    skipped = 0
    for i, folder in raw.items():
        names = splits.piece_names(i)
        ranges = splits.long2short[i] or [(None, None)]
        targets = tuple(split_of.get(str(pn)) for pn in names)
        skipped += sum(t is None for t in targets)
        pieces = tuple((str(pn), a, b) for pn, (a, b) in zip(names, ranges, strict=True))
        jobs.append(_Job(i, folder, pieces, targets, out))  # type: ignore[arg-type]
    n_workers = max(1, min(len(jobs), os.cpu_count() or 1)) if workers is None else int(workers)
    if n_workers < 1:
        raise ConfigError(f"workers must be >= 1, got {workers!r}")
    results = []
    if progress is not None:
        progress("sequences", 0, len(jobs))
    if n_workers == 1:
        _init_worker(mmd_model)
        for k, job in enumerate(jobs):
            results.append(_process(job))
            if progress is not None:
                progress("sequences", k + 1, len(jobs))
    else:
        import multiprocessing  # noqa: PLC0415

        ctx = multiprocessing.get_context("fork" if "fork" in multiprocessing.get_all_start_methods() else "spawn")
        with ProcessPoolExecutor(max_workers=n_workers, mp_context=ctx, initializer=_init_worker,
                                 initargs=(mmd_model,)) as pool:
            for k, res in enumerate(pool.map(_process, jobs)):
                results.append(res)
                if progress is not None:
                    progress("sequences", k + 1, len(jobs))
    pieces: dict[str, list[str]] = {s: [] for s in DCM_SPLITS}
    frames = 0
    for res in results:
        for split, name in res["written"]:
            pieces[split].append(name)
        frames += res["frames"]
        for w in res.get("warnings", []):
            report.warnings.append(w)
            warnings.warn(w, stacklevel=2)
        for k, v in res["seconds"].items():
            report.seconds[k] = report.seconds.get(k, 0.0) + v
    report.pieces = {s: sorted(v) for s, v in pieces.items()}
    silent = set(splits.no_music)
    for split, names in report.pieces.items():
        path = out / split / NO_MUSIC_FILE
        flagged = [n for n in names if PieceName.parse(n).seq in silent]
        if flagged:
            atomic_write_text(path, json.dumps(flagged, indent=1) + "\n")
        elif path.is_file():  # a stale list of an earlier build into the same folder (force)
            path.unlink()
    report.counts = {"sequences": len(raw), "pieces_written": sum(len(v) for v in pieces.values()),
                     "pieces_unlisted": skipped, "listed_pieces_missing": len(missing),
                     **{f"pieces_{s.lower()}": len(v) for s, v in pieces.items()},
                     "frames": frames, "minutes": round(frames / DCM_FPS / 60.0, 3), "workers": n_workers,
                     "pieces_without_music": sum(PieceName.parse(n).seq in silent
                                                 for v in pieces.values() for n in v)}
    report.seconds["total"] = time.perf_counter() - t0
    return report
