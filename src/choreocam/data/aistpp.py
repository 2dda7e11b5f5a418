"""AIST++ as released (the annotation layout, spec dance.md §1.1) and its training windows (§1.2, §1.5).

Layout read here (nothing is downloaded)::

    <root>/motions/<seq_name>.pkl               one pickle per sequence: smpl_poses (N, 72), smpl_trans (N, 3),
                                                smpl_scaling (1,), [smpl_loss]; 60 fps, y-up
    <root>/splits/crossmodal_train.txt          one sequence name per line (also _val, _test)
    <root>/ignore_list.txt                      sequences with bad fits, excluded from every split (or
                                                ``<root>/splits/ignore_list.txt``, as EDGE ships it)
    <music_dir>/<music_id>.wav                  AIST Dance DB music, e.g. mBR0.wav; ``music_dir`` defaults to
                                                ``<root>/music`` or ``<root>/wavs`` (a separate download)
    <music_dir>/<sequence>.wav                  or one song per sequence (EDGE's wavs/, the stand-in songs of
                                                ``choreocam data standin-music``), used first when present

Pickles are read with :mod:`choreocam.formats.safe_pickle` (a pickle naming anything but numpy
arrays and plain containers is refused without executing anything). The translation in metres is
``smpl_trans / smpl_scaling`` (all three reference pipelines do this). Sequence names are parsed
with :func:`choreocam.audio.aistpp.parse_aistpp_name`; field 4 is the music id.

Windows (pure index rules; :class:`AistppWindowDataset` applies them):

* ``protocol="edge"`` (spec §1.2): windows of 300 frames every 30 at 60 fps, then every 2nd frame,
  i.e. :data:`~choreocam.data.windows.EDGE_AISTPP` = 150 frames every 15 at 30 fps over the 30-fps
  sequence ``frames[::2]``. EDGE also stops when the audio runs out, so a sequence of ``N`` frames
  (60 fps) with ``A`` seconds of music has ``min(⌊(N − 300)/30⌋ + 1, ⌊(A − 5)/0.5⌋ + 1)`` windows
  (never fewer than 0) — :func:`aistpp_window_count`. Vectors are EDGE's 151-d
  (:data:`~choreocam.data.representations.EDGE_151`), encoded per window as EDGE does (the
  contacts of each window's last frame are 1).
* ``protocol="enchantdance"`` (spec §1.5): :data:`~choreocam.data.windows.ENCHANTDANCE_AISTPP` =
  240 frames every 40 at 60 fps, capped by the music the same way; vectors are the 219-d root
  translation + 24 rotation matrices (:data:`~choreocam.data.representations.ENCHANTDANCE_219`).

The split is ``crossmodal_<split>.txt`` minus the ignore list (EDGE: 952 train, 20 test sequences on
the real data). Music features (any kind of :func:`choreocam.audio.features.music_features`) are
computed on the whole song at the protocol's frame rate, once per music id, and cut with the same
windows as the motion (frame ``k`` of both starts at ``k / fps``). EDGE computes its features per
5-s audio slice instead; features of whole songs differ from those only near the slice edges.
"""

from __future__ import annotations

import json
import math
import pickle
import warnings
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np
import torch
from torch import Tensor
from torch.utils.data import Dataset

from choreocam.audio.aistpp import AISTPP_GENRES, aistpp_music_bpm, parse_aistpp_name
from choreocam.audio.features import check_kind, music_features, n_frames
from choreocam.audio.io import load_audio
from choreocam.core.errors import ChoreocamError, ConfigError, FormatError
from choreocam.core.paths import PathLike, atomic_write, atomic_write_text
from choreocam.data.check import CheckReport
from choreocam.data.representations import EDGE_151, encode_edge151, encode_enchantdance219
from choreocam.data.windows import EDGE_AISTPP, ENCHANTDANCE_AISTPP, WindowSpec, n_windows, windows_from_counts
from choreocam.formats.safe_pickle import safe_pickle_load

__all__ = [
    "AISTPP_FPS",
    "AISTPP_PROTOCOLS",
    "AISTPP_SPLITS",
    "AistppMotion",
    "AistppProtocol",
    "AistppWindowDataset",
    "DanceBatch",
    "DanceWindow",
    "MUSIC_FOLDERS",
    "NEEDS_MUSIC",
    "aistpp_ignore_file",
    "aistpp_music_dir",
    "aistpp_music_path",
    "aistpp_sequences",
    "aistpp_used_sequences",
    "aistpp_window_count",
    "check_aistpp",
    "collate_dance_windows",
    "read_aistpp_motion",
    "read_name_list",
    "read_standin_marker",
    "write_aistpp_motion",
    "write_aistpp_splits",
]

#: Frame rate of AIST++ motions.
AISTPP_FPS = 60.0
#: Split names with a ``splits/crossmodal_<name>.txt`` file.
AISTPP_SPLITS = ("train", "val", "test")
_MOTIONS = "motions"
_SPLITS = "splits"
_IGNORE = "ignore_list.txt"
#: Names of the music folder inside an AIST++ folder, in the order they are looked for.
MUSIC_FOLDERS = ("music", "wavs")
#: What a music-dependent count of :func:`check_aistpp` reads when the folder has no music.
NEEDS_MUSIC = "needs music"
_KEYS = ("smpl_poses", "smpl_trans", "smpl_scaling")
#: The file that marks a music folder of procedural stand-in songs (choreocam.pipelines.aistpp_standin).
STANDIN_MARKER = "standin.json"
#: Its ``"format"``.
STANDIN_FORMAT = "choreocam-standin-music/1"


# -- files ---------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class AistppMotion:
    """One AIST++ motion pickle.

    Attributes:
        name: the sequence name (file stem).
        poses: ``(N, 72)`` float64 local axis-angle rotations (joint 0 = global orientation), 60 fps.
        trans: ``(N, 3)`` float64 root translation in the capture's scaled units (``smpl_trans``).
        scaling: the global scale ``smpl_scaling[0]`` (> 0).
    """

    name: str
    poses: np.ndarray
    trans: np.ndarray
    scaling: float

    @property
    def n_frames(self) -> int:
        return int(self.poses.shape[0])

    @property
    def translation(self) -> np.ndarray:
        """``(N, 3)`` root translation in metres, y-up: ``smpl_trans / smpl_scaling``."""
        return self.trans / self.scaling


def read_aistpp_motion(path: PathLike) -> AistppMotion:
    """Read ``motions/<name>.pkl`` with the restricted unpickler and validate its fields.

    Raises:
        FormatError: the file is missing, refused by the unpickler, not a dict with ``smpl_poses``
            ``(N, 72)``, ``smpl_trans`` ``(N, 3)`` and ``smpl_scaling`` (one positive number) of
            finite values, or the frame counts disagree; the message names the file.
    """
    p = Path(path)
    if not p.is_file():
        raise FormatError(f"{p}: motion file does not exist")
    data = safe_pickle_load(p)
    if not isinstance(data, dict):
        raise FormatError(f"{p}: expected a dict with keys {', '.join(_KEYS)}, got {type(data).__name__}")
    missing = [k for k in _KEYS if k not in data]
    if missing:
        raise FormatError(f"{p}: motion pickle lacks {', '.join(missing)} (has {', '.join(map(str, data))})")
    arrays = {}
    for key in _KEYS:
        try:
            arrays[key] = np.asarray(data[key], dtype=np.float64)
        except (TypeError, ValueError):
            raise FormatError(f"{p}: {key} is not numeric (got {type(data[key]).__name__})") from None
        if not np.isfinite(arrays[key]).all():
            raise FormatError(f"{p}: {key} contains NaN or infinite values")
    poses, trans, scaling = arrays["smpl_poses"], arrays["smpl_trans"], arrays["smpl_scaling"].reshape(-1)
    if poses.ndim == 3 and poses.shape[1:] == (24, 3):  # the loader comment's (N, 24, 3) form
        poses = poses.reshape(poses.shape[0], 72)
    if poses.ndim != 2 or poses.shape[1] != 72:
        raise FormatError(f"{p}: smpl_poses must have shape (N, 72), got {poses.shape}")
    if trans.ndim != 2 or trans.shape[1] != 3:
        raise FormatError(f"{p}: smpl_trans must have shape (N, 3), got {trans.shape}")
    if poses.shape[0] != trans.shape[0]:
        raise FormatError(f"{p}: smpl_poses has {poses.shape[0]} frames but smpl_trans has {trans.shape[0]}")
    if poses.shape[0] < 1:
        raise FormatError(f"{p}: motion has no frames")
    if scaling.shape != (1,) or not scaling[0] > 0:
        raise FormatError(f"{p}: smpl_scaling must be one positive number, got {scaling.tolist()}")
    return AistppMotion(name=p.stem, poses=poses, trans=trans, scaling=float(scaling[0]))


def write_aistpp_motion(
    path: PathLike,
    *,
    smpl_poses: np.ndarray,
    smpl_trans: np.ndarray,
    smpl_scaling: np.ndarray | float,
    smpl_loss: float = 0.0,
) -> Path:
    """Write an AIST++ motion pickle (atomically) that :func:`read_aistpp_motion` reads back exactly.

    The pickle is a plain dict of numpy arrays (protocol 4), as in the release.

    Args:
        path: destination ``.pkl`` (its folder must exist).
        smpl_poses: ``(N, 72)`` axis-angle, radians.
        smpl_trans: ``(N, 3)`` translation in scaled units (metres × ``smpl_scaling``).
        smpl_scaling: ``(1,)`` array or a number, > 0.
        smpl_loss: stored as ``smpl_loss`` (unused by the readers).

    Returns:
        The path written.

    Raises:
        ConfigError: shapes disagree, values are not finite, or the scaling is not positive.
    """
    poses = np.asarray(smpl_poses)
    trans = np.asarray(smpl_trans)
    scaling = np.asarray(smpl_scaling, dtype=np.float64).reshape(-1)
    if poses.ndim != 2 or poses.shape[1] != 72:
        raise ConfigError(f"smpl_poses must have shape (N, 72), got {poses.shape}")
    if trans.shape != (poses.shape[0], 3):
        raise ConfigError(f"smpl_trans must have shape ({poses.shape[0]}, 3) to match smpl_poses, got {trans.shape}")
    if scaling.shape != (1,) or not (np.isfinite(scaling[0]) and scaling[0] > 0):
        raise ConfigError(f"smpl_scaling must be one positive number, got {scaling.tolist()}")
    if not (np.isfinite(poses).all() and np.isfinite(trans).all()):
        raise ConfigError("smpl_poses and smpl_trans must be finite")
    poses = poses if poses.dtype.kind == "f" else poses.astype(np.float64)
    trans = trans if trans.dtype.kind == "f" else trans.astype(np.float64)
    record = {"smpl_poses": poses, "smpl_trans": trans, "smpl_scaling": scaling, "smpl_loss": float(smpl_loss)}
    return atomic_write(path, lambda fh: pickle.dump(record, fh, protocol=4))


def read_name_list(path: PathLike) -> list[str]:
    """Names in a split or ignore file: one per line, blank lines and surrounding space ignored.

    Raises:
        FormatError: the file does not exist or is not UTF-8 text.
    """
    p = Path(path)
    if not p.is_file():
        raise FormatError(f"{p}: name list does not exist")
    try:
        text = p.read_text(encoding="utf-8")
    except UnicodeDecodeError as err:
        raise FormatError(f"{p}: not UTF-8 text ({err})") from None
    return [line.strip() for line in text.splitlines() if line.strip()]


def write_aistpp_splits(
    root: PathLike,
    *,
    train: Iterable[str],
    test: Iterable[str],
    val: Iterable[str] | None = None,
    ignore: Iterable[str] = (),
) -> None:
    """Write ``splits/crossmodal_{train,val,test}.txt`` and ``ignore_list.txt`` under ``root`` (atomically).

    ``val=None`` writes no val file (EDGE ships none).
    """
    root = Path(root)
    (root / _SPLITS).mkdir(parents=True, exist_ok=True)
    for split, names in (("train", train), ("val", val), ("test", test)):
        if names is not None:
            atomic_write_text(root / _SPLITS / f"crossmodal_{split}.txt", "".join(f"{n}\n" for n in names))
    atomic_write_text(root / _IGNORE, "".join(f"{n}\n" for n in ignore))


def _split_file(root: Path, split: str) -> Path:
    if split not in AISTPP_SPLITS:
        raise ConfigError(f"split must be one of {', '.join(AISTPP_SPLITS)}, got {split!r}")
    return root / _SPLITS / f"crossmodal_{split}.txt"


def aistpp_ignore_file(root: PathLike) -> Path | None:
    """The ignore list: ``<root>/ignore_list.txt``, or ``<root>/splits/ignore_list.txt`` as EDGE ships it; ``None``
    when there is none."""
    for path in (Path(root) / _IGNORE, Path(root) / _SPLITS / _IGNORE):
        if path.is_file():
            return path
    return None


def aistpp_music_dir(root: PathLike) -> Path:
    """The music folder of an AIST++ folder: ``<root>/music`` or ``<root>/wavs`` (EDGE's and the AIST++ tools'
    name), the first that exists; ``<root>/music`` when neither does."""
    for name in MUSIC_FOLDERS:
        if (Path(root) / name).is_dir():
            return Path(root) / name
    return Path(root) / MUSIC_FOLDERS[0]


def read_standin_marker(music_dir: PathLike) -> dict[str, Any] | None:
    """The ``standin.json`` of a music folder of stand-in songs (``choreocam data standin-music``), or None when the
    folder has none (real music).

    Raises:
        FormatError: the marker exists but is not one.
    """
    path = Path(music_dir) / STANDIN_MARKER
    if not path.is_file():
        return None
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
        raise FormatError(f"{path}: not a stand-in music marker ({err})") from None
    if not isinstance(data, dict) or data.get("format") != STANDIN_FORMAT:
        raise FormatError(f"{path}: not a stand-in music marker: expected \"format\": \"{STANDIN_FORMAT}\"")
    return data


def aistpp_used_sequences(root: PathLike) -> list[str]:
    """The names of every ``motions/*.pkl`` of ``root`` not on its ignore list, sorted (the Bailando protocol's
    reference set; 1,363 on the real annotations). Empty when there is no ``motions/`` folder."""
    ignore_file = aistpp_ignore_file(root)
    ignored = set(read_name_list(ignore_file)) if ignore_file is not None else set()
    return sorted(p.stem for p in (Path(root) / _MOTIONS).glob("*.pkl") if p.stem not in ignored)


def aistpp_sequences(root: PathLike, split: str, *, apply_ignore: bool = True) -> list[str]:
    """Sequence names of ``crossmodal_<split>.txt``, in file order, minus the ignore list.

    Raises:
        ConfigError: unknown split.
        FormatError: the split file is missing; the ignore list is optional (absent = empty).
    """
    root = Path(root)
    names = read_name_list(_split_file(root, split))
    ignore_file = aistpp_ignore_file(root)
    if apply_ignore and ignore_file is not None:
        ignored = set(read_name_list(ignore_file))
        names = [n for n in names if n not in ignored]
    return names


def aistpp_music_path(name: str, music_dir: PathLike) -> Path:
    """The song of a sequence: ``<music_dir>/<sequence>.wav`` when the folder has one (EDGE's per-sequence wavs, the
    stand-in songs), else ``<music_dir>/<music_id>.wav`` (the AIST Dance DB). FormatError if the name does not
    parse."""
    music_id = parse_aistpp_name(name).music_id
    own = Path(music_dir) / f"{name}.wav"
    return own if own.is_file() else Path(music_dir) / f"{music_id}.wav"


# -- protocols and windows --------------------------------------------------------------------------------------


@dataclass(frozen=True)
class AistppProtocol:
    """How a paper cuts AIST++ into training samples.

    Attributes:
        name: ``"edge"`` or ``"enchantdance"``.
        window: windows in frames at the protocol's frame rate (``window.fps``).
        step: keep every ``step``-th 60-fps frame (EDGE: 2, i.e. 30 fps).
        representation: ``"edge151"`` or ``"enchantdance219"``.
    """

    name: str
    window: WindowSpec
    step: int
    representation: str

    @property
    def fps(self) -> float:
        return self.window.fps

    @property
    def dim(self) -> int:
        return 151 if self.representation == "edge151" else 219


#: The two protocols, by name.
AISTPP_PROTOCOLS: dict[str, AistppProtocol] = {
    "edge": AistppProtocol("edge", EDGE_AISTPP, 2, "edge151"),
    "enchantdance": AistppProtocol("enchantdance", ENCHANTDANCE_AISTPP, 1, "enchantdance219"),
}


def _protocol(protocol: str | AistppProtocol) -> AistppProtocol:
    if isinstance(protocol, AistppProtocol):
        return protocol
    if protocol not in AISTPP_PROTOCOLS:
        raise ConfigError(f"protocol must be one of {', '.join(AISTPP_PROTOCOLS)}, got {protocol!r}")
    return AISTPP_PROTOCOLS[protocol]


def aistpp_window_count(n_frames_60: int, *, protocol: str = "edge", audio_seconds: float | None = None) -> int:
    """Windows of one AIST++ sequence (module docstring): motion windows, capped by the music's.

    Args:
        n_frames_60: motion frames at 60 fps.
        protocol: ``"edge"`` (300/30 at 60 fps = 150/15 at 30 fps) or ``"enchantdance"`` (240/40 at 60 fps).
        audio_seconds: the music's duration; ``None`` = no cap.

    Raises:
        ConfigError: unknown protocol or negative counts.
    """
    proto = _protocol(protocol)
    w = proto.window
    count = n_windows(n_frames_60, w.length * proto.step, w.stride * proto.step)
    if audio_seconds is not None:
        count = min(count, n_windows(n_frames(audio_seconds, w.fps), w.length, w.stride))
    return count


# -- dataset ------------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class DanceWindow:
    """One training window.

    Attributes:
        motion: ``(T, D)`` float32 frame vectors (raw, not normalised).
        music: ``(T, M)`` float32 music features on the same frames, or ``None``.
        genre: genre index (AIST++: into :data:`~choreocam.audio.aistpp.AISTPP_GENRES`; -1 if unknown).
        sequence: index of the sequence in the dataset's ``names``.
        start: first frame of the window in the sequence (at the window's frame rate).
    """

    motion: Tensor
    music: Tensor | None
    genre: int
    sequence: int
    start: int


@dataclass(frozen=True)
class DanceBatch:
    """Stacked :class:`DanceWindow` s: ``motion (B, T, D)``, ``music (B, T, M)`` or ``None``, ``genre``,
    ``sequence`` and ``start`` as int64 ``(B,)``."""

    motion: Tensor
    music: Tensor | None
    genre: Tensor
    sequence: Tensor
    start: Tensor


def collate_dance_windows(items: Sequence[DanceWindow]) -> DanceBatch:
    """``collate_fn`` for a DataLoader over :class:`AistppWindowDataset` or the ChoreoSpectrum3D dataset.

    Raises:
        ConfigError: no items, or some items have music and others not.
    """
    if not items:
        raise ConfigError("cannot collate an empty list of windows")
    has_music = {it.music is not None for it in items}
    if len(has_music) != 1:
        raise ConfigError("some windows carry music features and others do not")
    return DanceBatch(
        motion=_stack([it.motion for it in items]),
        music=_stack([it.music for it in items]) if items[0].music is not None else None,  # type: ignore[misc]
        genre=torch.tensor([it.genre for it in items], dtype=torch.int64),
        sequence=torch.tensor([it.sequence for it in items], dtype=torch.int64),
        start=torch.tensor([it.start for it in items], dtype=torch.int64),
    )


def _stack(tensors: list[Tensor]) -> Tensor:
    # CPU windows are stacked by NumPy: torch's intra-op-parallel copy is ~100x slower when the cores are busy
    # (measured: 64 windows of 240x219 float32, 5 ms vs 300-600 ms on 2 loaded cores).
    if all(t.device.type == "cpu" and not t.requires_grad for t in tensors):
        return torch.from_numpy(np.stack([t.numpy() for t in tensors]))
    return torch.stack(tensors)


#: ``feature_fn(wav_path, fps) -> (T, M)`` computes (or reads from a cache) one song's features.
FeatureFn = Callable[[Path, float], np.ndarray]


def _default_feature_fn(kind: str) -> FeatureFn:
    def compute(path: Path, fps: float) -> np.ndarray:
        y, sr = load_audio(path, sr=None)
        stem = path.stem  # <music_id>.wav, or <sequence>.wav (per-sequence wavs)
        music_id = parse_aistpp_name(stem).music_id if stem.count("_") == 5 else stem
        bpm = aistpp_music_bpm(music_id) if kind == "fact35" else None  # FACT/EDGE's tempo prior
        return music_features(y, sr=sr, fps=fps, kind=kind, start_bpm=bpm)

    return compute


def _audio_seconds(path: Path) -> float:
    y, sr = load_audio(path, sr=None)
    return y.shape[0] / float(sr)


def _encode(proto: AistppProtocol, motion: AistppMotion) -> np.ndarray:
    poses = motion.poses[:: proto.step]
    trans = motion.translation[:: proto.step]
    enc = encode_edge151 if proto.representation == "edge151" else encode_enchantdance219
    return np.ascontiguousarray(enc(poses, trans), dtype=np.float32)


class AistppWindowDataset(Dataset):
    """Training windows of one AIST++ split under EDGE's or EnchantDance's protocol (module docstring).

    Every sequence is read, encoded and kept in memory when the dataset is built (float32: about
    18 KiB per second of motion for EDGE, 51 KiB for EnchantDance); items are slices of it.

    Args:
        root: the annotation folder.
        split: ``"train"``, ``"val"`` or ``"test"``.
        protocol: ``"edge"`` or ``"enchantdance"``.
        music_dir: folder of ``<music_id>.wav``; default ``<root>/music``.
        music_kind: a kind of :func:`~choreocam.audio.features.music_features` (``"fact35"``,
            ``"bailando438"``, ``"jukebox"``) to return with each window, or ``None`` for none.
        feature_fn: ``(wav_path, fps) -> (T, M)`` used instead of computing ``music_kind`` (e.g. a cache).
        cap_by_audio: stop each sequence's windows where the music ends (EDGE); needs the wav files.
        apply_ignore: drop the ignore list's sequences.

    Raises:
        ConfigError: unknown split, protocol or feature kind.
        FormatError: the split file, a motion or a wav is missing or malformed (the file is named),
            or a feature array is not ``(T, M)``.
    """

    def __init__(
        self,
        root: PathLike,
        *,
        split: str = "train",
        protocol: Literal["edge", "enchantdance"] | AistppProtocol = "edge",
        music_dir: PathLike | None = None,
        music_kind: str | None = None,
        feature_fn: FeatureFn | None = None,
        cap_by_audio: bool = True,
        apply_ignore: bool = True,
    ) -> None:
        self.root = Path(root)
        self.protocol = _protocol(protocol)
        self.music_dir = Path(music_dir) if music_dir is not None else aistpp_music_dir(self.root)
        if music_kind is not None:
            check_kind(music_kind)
            feature_fn = feature_fn or _default_feature_fn(music_kind)
        self.names = aistpp_sequences(self.root, split, apply_ignore=apply_ignore)
        w = self.protocol.window
        self._motion: list[np.ndarray] = []
        self._music: list[np.ndarray | None] = []
        self._genres: list[int] = []
        features: dict[str, np.ndarray] = {}
        durations: dict[str, float] = {}
        counts = []
        for name in self.names:
            info = parse_aistpp_name(name)
            motion = read_aistpp_motion(self.root / _MOTIONS / f"{name}.pkl")
            vectors = _encode(self.protocol, motion)
            music = None
            wav = aistpp_music_path(name, self.music_dir)
            if (feature_fn is not None or cap_by_audio) and not wav.is_file():
                raise FormatError(f"{wav}: music file of {name} does not exist")
            count = n_windows(vectors.shape[0], w.length, w.stride)
            if self.protocol.step > 1:  # EDGE slices at 60 fps: a window must fit in the 60-fps frames
                count = n_windows(motion.n_frames, w.length * self.protocol.step, w.stride * self.protocol.step)
            if feature_fn is not None:
                if wav.name not in features:  # one song's features serve all its sequences
                    features[wav.name] = _check_features(feature_fn(wav, w.fps), wav)
                music = features[wav.name]
                count = min(count, n_windows(music.shape[0], w.length, w.stride))
            elif cap_by_audio:
                if wav.name not in durations:
                    durations[wav.name] = _audio_seconds(wav)
                count = min(count, n_windows(n_frames(durations[wav.name], w.fps), w.length, w.stride))
            self._motion.append(vectors)
            self._music.append(music)
            self._genres.append(AISTPP_GENRES.index(info.genre))
            counts.append(count)
        counts_a = np.asarray(counts, dtype=np.int64)
        self.window_counts = counts_a
        self._seq, self._start = windows_from_counts(counts_a, w.stride)
        if len(self._seq) == 0:
            warnings.warn(f"{self.root}: split {split!r} has no {self.protocol.name} windows", stacklevel=2)

    def __len__(self) -> int:
        return int(self._seq.shape[0])

    def __getitem__(self, index: int) -> DanceWindow:
        if not -len(self) <= index < len(self):
            raise IndexError(f"window {index} out of range for {len(self)} windows")
        seq, start = int(self._seq[index]), int(self._start[index])
        end = start + self.protocol.window.length
        motion = torch.from_numpy(self._motion[seq][start:end].copy())
        if self.protocol.representation == "edge151":
            motion[-1, EDGE_151.contacts] = 1.0  # EDGE encodes each window: its last frame is in contact
        music = self._music[seq]
        return DanceWindow(motion=motion, music=None if music is None else torch.from_numpy(music[start:end].copy()),
                           genre=self._genres[seq], sequence=seq, start=start)


def _check_features(features: np.ndarray, source: Path) -> np.ndarray:
    a = np.asarray(features)
    if a.ndim != 2 or a.shape[0] < 1:
        raise FormatError(f"{source}: music features must have shape (T, M), got {a.shape}")
    return np.ascontiguousarray(a, dtype=np.float32)


# -- check -------------------------------------------------------------------------------------------------------


def check_aistpp(root: PathLike, *, music_dir: PathLike | None = None) -> CheckReport:
    """Validate an AIST++ annotation folder without training on it (``choreocam data check --layout aistpp``).

    Reads every motion pickle (restricted unpickler), the split and ignore files (:func:`aistpp_ignore_file`) and
    every wav that a split sequence needs. Errors (dataset unusable): missing ``motions/`` or train/test split
    file, a split sequence whose motion is missing, a name that does not parse, a pickle that is refused or
    malformed (unless the sequence is on the ignore list: it is reported as ignored), songs missing from a music
    folder (one line), or a wav that does not decode. Warnings: no val split (EDGE ships none), motions in no
    split, ignore-list names that are not motions, music shorter than its motion (windows are cut at the end of
    the music).

    A folder without music (no ``music/`` nor ``wavs/``: the annotations are released without the AIST Dance DB
    songs) is **usable for motion work** (``report.usable_for``): motion counts as usual, the music-dependent
    counts (windows, music files) read ``"needs music"``, and the missing songs are one warning line. A music
    folder of stand-in songs (:data:`STANDIN_MARKER`, ``choreocam data standin-music``) is named as such (count
    ``music``, one warning).

    Counts: ``files`` (pickles in ``motions/``), ``motions`` (those that read), ``ignored`` (on the ignore list),
    ``used`` (readable and not ignored), ``minutes`` (of the used motion), ``music_files``, ``split_<s>`` and
    ``usable_<s>`` (after the ignore list), and ``windows_<protocol>_<s>`` for both protocols.

    Args:
        root: the annotation folder.
        music_dir: folder of the wavs; default :func:`aistpp_music_dir`.
    """
    root = Path(root)
    report = CheckReport("aistpp", root)
    if not root.is_dir():
        report.error(f"{root}: not a folder")
        return report
    music_root = Path(music_dir) if music_dir is not None else aistpp_music_dir(root)
    has_music = music_root.is_dir()
    ignore_file = aistpp_ignore_file(root)
    ignored: set[str] = set(read_name_list(ignore_file)) if ignore_file is not None else set()
    if ignore_file is None:
        report.warn(f"{root / _IGNORE}: no ignore list (nor in {_SPLITS}/); every split sequence is used")
    motions_dir = root / _MOTIONS
    files: list[Path] = []
    frames: dict[str, int] = {}
    if not motions_dir.is_dir():
        report.error(f"{motions_dir}: motions folder does not exist")
    else:
        files = sorted(motions_dir.glob("*.pkl"))
        for path in files:
            try:
                parse_aistpp_name(path.stem)
                frames[path.stem] = read_aistpp_motion(path).n_frames
            except ChoreocamError as err:
                message = str(err) if str(path) in str(err) else f"{path}: {err}"
                if path.stem in ignored:
                    report.warn(f"ignored (on the ignore list), not read: {message}")
                else:
                    report.error(message)
    stems = {p.stem for p in files}
    for name in sorted(ignored - stems):
        report.warn(f"{ignore_file}: {name} is not in motions/")
    used = {n: f for n, f in frames.items() if n not in ignored}
    report.counts["files"] = len(files)
    report.counts["motions"] = len(frames)
    report.counts["ignored"] = len(ignored & stems)
    report.counts["used"] = len(used)
    report.counts["minutes"] = round(sum(used.values()) / AISTPP_FPS / 60.0, 3)
    in_split: set[str] = set()
    durations: dict[str, float | None] = {}
    missing_songs: set[str] = set()
    for split in AISTPP_SPLITS:
        path = _split_file(root, split)
        if not path.is_file():
            (report.warn if split == "val" else report.error)(f"{path}: split file does not exist")
            continue
        names = read_name_list(path)
        in_split.update(names)
        usable = [n for n in names if n not in ignored]
        report.counts[f"split_{split}"] = len(names)
        report.counts[f"usable_{split}"] = len(usable)
        totals = dict.fromkeys(AISTPP_PROTOCOLS, 0)
        for name in usable:
            try:
                music_id = parse_aistpp_name(name).music_id
            except FormatError as err:
                report.error(f"{path}: {err}")
                continue
            if name not in frames:
                if not (motions_dir / f"{name}.pkl").is_file():
                    report.error(f"{motions_dir / (name + '.pkl')}: motion of {split} sequence {name} does not exist")
                continue
            wav = aistpp_music_path(name, music_root) if has_music else music_root / f"{music_id}.wav"
            if not has_music or not wav.is_file():
                missing_songs.add(wav.name)
                continue
            if wav.name not in durations:
                durations[wav.name] = _check_wav(wav, report)
            seconds = durations[wav.name]
            if seconds is None:
                continue
            motion_seconds = frames[name] / AISTPP_FPS
            if seconds + 1e-6 < motion_seconds:
                report.warn(f"{wav}: music ({seconds:.2f} s) is shorter than motion {name} ({motion_seconds:.2f} s)")
            for proto in AISTPP_PROTOCOLS:
                totals[proto] += aistpp_window_count(frames[name], protocol=proto, audio_seconds=seconds)
        for proto, total in totals.items():
            report.counts[f"windows_{proto}_{split}"] = total if has_music else NEEDS_MUSIC
    report.counts["music_files"] = sum(1 for d in durations.values() if d is not None) if has_music else NEEDS_MUSIC
    if missing_songs:
        shown = ", ".join(sorted(missing_songs)[:4]) + (", …" if len(missing_songs) > 4 else "")
        if has_music:
            report.error(f"{music_root}: {len(missing_songs)} songs the splits need are missing ({shown})")
        else:
            report.warn(f"{root}: no music folder (music/ or wavs/): the {len(missing_songs)} AIST Dance DB songs "
                        f"the splits need ({shown}) are a separate download; windows and music features need them")
            report.usable_for = "motion work (no music)"
    stray = sorted(set(frames) - in_split - ignored)
    if stray:
        report.warn(f"{motions_dir}: {len(stray)} motion(s) in no split, e.g. {stray[0]}")
    if has_music:
        try:
            standin = read_standin_marker(music_root)
        except FormatError as err:
            report.error(str(err))
        else:
            report.counts["music"] = "AIST Dance DB" if standin is None else "stand-in (procedural songs)"
            if standin is not None:
                report.warn(f"{music_root}: stand-in songs ({STANDIN_MARKER}), not the AIST Dance DB: whatever is "
                            "trained or scored with this music is a stand-in result")
    return report


def _check_wav(wav: Path, report: CheckReport) -> float | None:
    if not wav.is_file():
        report.error(f"{wav}: music file does not exist")
        return None
    try:
        seconds = _audio_seconds(wav)
    except ChoreocamError as err:
        report.error(str(err) if str(wav) in str(err) else f"{wav}: {err}")
        return None
    if not math.isfinite(seconds) or seconds <= 0:
        report.error(f"{wav}: music holds no samples")
        return None
    return seconds
