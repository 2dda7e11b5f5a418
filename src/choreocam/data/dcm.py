"""The DCM dataset as DanceCamera3D reads it: the processed release, its training windows and the dataset checks.

Layout (spec dancecamera3d.md §4.1–§4.2): ``root/{Train,Validation,Test}/`` with ``Audio/a{id}[_{piece}]_{Cat}.wav``,
``CameraCentric/c{id}[_{piece}].json`` (§3.2) and ``Simplified_MotionGlobalTransform/m{id}[_{piece}]_gt.json``
(§2.1); ``BoneMask/bm{id}[_{piece}].json`` is optional (it is recomputed). ``root`` may also be a
folder holding ``amc_data_split_by_categories/`` (``DCM_data``). A piece is named ``C_66_6``
(:class:`~choreocam.data.dcm_build.PieceName`).

:class:`DcmWindowDataset` yields, per window of ``windows.length`` frames every ``windows.stride``
(:data:`~choreocam.data.windows.DCM_TRAIN` 150/15; use :data:`~choreocam.data.windows.DCM_TEST` 150/75
for the long test mode), counted on the camera (spec §4.5 step 2; a partial tail is dropped), a dict of tensors:

* ``camera`` (L, 11) float32 — :data:`CAMERA_CHANNELS` ``[d, px, py, pz, rx, ry, rz, fov, ex, ey, ez]``
  (spec §4.7), normalised when normalisers are given; ``camera_polar`` = channels :data:`POLAR`
  (8-d), ``camera_centric`` = :data:`CENTRIC` (7-d ``[rx, ry, rz, fov, ex, ey, ez]``);
* ``mask`` (L, 60) float32 joint visibility (1 = inside the square pyramid of spec §6.2), from the raw values;
* ``pose`` (L, 180) float32 joint positions (joint-major, right-handed), normalised when given;
* ``music`` (L, D) float32 features of the piece's audio (not normalised, as in the reference),
  ``D`` = :data:`choreocam.audio.features.FEATURE_DIMS` of the kind; absent with ``music=None``;
* ``music_available`` (bool): False for a piece listed in its split folder's ``no_music.json`` (a dance
  and camera without their song, whose audio file is a silent placeholder; see
  :mod:`choreocam.data.dcm_build`): its ``music`` rows are zeros, and the camera task
  (:class:`choreocam.training.camera_task.CameraDiffusionTask`) forces the music condition off for it,
  as condition dropout does; the evaluation (:mod:`choreocam.pipelines.camera_eval`) samples it with the
  dance-only guidance branch. True everywhere for DCM itself;
* ``piece`` and ``start`` (int64): which piece and frame the window comes from.

Music features are computed once per piece on its whole audio and sliced per window (the reference
extracts them per 5-s wav slice; edge effects of the analysis differ slightly). Parsed pieces and
features are cached in ``cache_dir`` (:class:`choreocam.data.cache.ArrayCache`) when given.
Normalisers (:func:`fit_dcm_normalizers`): one :class:`~choreocam.data.normalize.MinMaxNormalizer`
per group (pose, distance, position, rotation, fov, eye), fitted on every frame covered by a
training window.
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from choreocam.core.errors import ConfigError, FormatError
from choreocam.core.paths import PathLike
from choreocam.data.check import CheckReport
from choreocam.data.dcm_build import (
    CAMERA_CENTRIC_KEYS,
    DCM_FPS,
    DCM_SPLITS,
    GT_KEYS,
    NO_MUSIC_FILE,
    SPLIT_FILES,
    DcmSplits,
    PieceName,
    align_length,
    raw_sequences,
    read_dcm_splits,
)
from choreocam.data.normalize import MinMaxNormalizer, load_normalizers, save_normalizers
from choreocam.data.windows import DCM_TEST, DCM_TRAIN, WindowSpec, n_windows, window_index

__all__ = [
    "CAMERA_CHANNELS",
    "CENTRIC",
    "NORMALIZER_GROUPS",
    "POLAR",
    "DcmCamera",
    "DcmNormalizers",
    "DcmPiece",
    "DcmWindowDataset",
    "check_dcm",
    "check_dcm_raw",
    "fit_dcm_normalizers",
    "list_dcm_pieces",
    "no_music_pieces",
    "piece_music",
    "read_camera_centric",
    "read_dcm_piece",
    "read_global_transforms",
    "release_root",
    "visibility_mask",
]

#: The 11 stored camera channels per frame (spec §4.7).
CAMERA_CHANNELS = ("d", "px", "py", "pz", "rx", "ry", "rz", "fov", "ex", "ey", "ez")
#: The polar (MMD) model target: [d, px, py, pz, rx, ry, rz, fov].
POLAR = slice(0, 8)
#: The centric model target: [rx, ry, rz, fov, ex, ey, ez].
CENTRIC = slice(4, 11)
#: Normaliser group → the camera channels it scales (``pose`` scales the 180 pose channels).
NORMALIZER_GROUPS: dict[str, slice] = {"distance": slice(0, 1), "position": slice(1, 4), "rotation": slice(4, 7),
                                       "fov": slice(7, 8), "eye": slice(8, 11)}
_SUBDIRS = ("Audio", "CameraCentric", "Simplified_MotionGlobalTransform")
_CAM_FILE = re.compile(r"^c(\d+)(?:_(\d+))?\.json$")
_MOTION_FILE = re.compile(r"^m(\d+)(?:_(\d+))?_gt\.json$")
_AUDIO_FILE = re.compile(r"^a(\d+)(?:_(\d+))?_([A-Z])\.wav$")
_MASK_FILE = re.compile(r"^bm(\d+)(?:_(\d+))?\.json$")
_RELEASE = "amc_data_split_by_categories"


# -- reading files ---------------------------------------------------------------------------------
def _load_json(path: Path) -> Any:
    if not path.is_file():
        raise FormatError(f"{path}: file is missing")
    try:
        return json.loads(path.read_bytes())
    except (ValueError, UnicodeDecodeError) as exc:
        raise FormatError(f"{path}: not valid JSON ({exc})") from None


def _array(path: Path, doc: Mapping[str, Any], key: str, tail: tuple[int, ...]) -> np.ndarray:
    if key not in doc:
        raise FormatError(f"{path}: key {key!r} is missing")
    try:
        a = np.asarray(doc[key], dtype=np.float64)
    except (TypeError, ValueError):
        raise FormatError(f"{path}: {key!r} must be a list of numbers{' of ' + str(tail[0]) if tail else ''}"
                          ) from None
    if a.ndim == len(tail) + 2 and tail == () and a.shape[-1] == 1:  # Fov stored as [T][1] in result files
        a = a[..., 0]
    if a.ndim != len(tail) + 1 or a.shape[1:] != tail:
        raise FormatError(f"{path}: {key!r} has shape {a.shape}, expected (frames{''.join(f', {t}' for t in tail)})")
    if not np.isfinite(a).all():
        raise FormatError(f"{path}: {key!r} contains NaN or infinite values")
    return a


@dataclass
class DcmCamera:
    """A camera-centric file (spec §3.2): each array has T frames.

    Attributes:
        distance: (T,) signed distance; position: (T, 3) left-handed interest point as stored;
        rotation: (T, 3) Euler angles (rad); fov: (T,) vertical view angle (deg);
        eye, x_axis, y_axis, z_axis: (T, 3) right-handed eye and unit right / up / facing axes.
    """

    distance: np.ndarray
    position: np.ndarray
    rotation: np.ndarray
    fov: np.ndarray
    eye: np.ndarray
    x_axis: np.ndarray
    y_axis: np.ndarray
    z_axis: np.ndarray

    @property
    def n_frames(self) -> int:
        return int(self.fov.shape[0])

    def vector(self) -> np.ndarray:
        """(T, 11) float64 :data:`CAMERA_CHANNELS`."""
        return np.concatenate([self.distance[:, None], self.position, self.rotation, self.fov[:, None], self.eye],
                              axis=1)


def read_camera_centric(path: PathLike) -> DcmCamera:
    """Read ``CameraCentric/c*.json``.

    Raises:
        FormatError: missing file, bad JSON, a missing key, a wrong shape or lists of different lengths.
    """
    p = Path(path)
    doc = _load_json(p)
    if not isinstance(doc, dict):
        raise FormatError(f"{p}: expected a JSON object with the keys {', '.join(CAMERA_CENTRIC_KEYS)}")
    arrays = {k: _array(p, doc, k, () if k in ("Distance", "Fov") else (3,)) for k in CAMERA_CENTRIC_KEYS[1:]}
    lengths = {k: len(v) for k, v in arrays.items()}
    if len(set(lengths.values())) != 1:
        raise FormatError(f"{p}: per-frame lists have different lengths: "
                          + ", ".join(f"{k} {n}" for k, n in lengths.items()))
    return DcmCamera(distance=arrays["Distance"], position=arrays["Position"], rotation=arrays["Rotation"],
                     fov=arrays["Fov"], eye=arrays["camera_eye"], x_axis=arrays["camera_x"],
                     y_axis=arrays["camera_y"], z_axis=arrays["camera_z"])


def read_global_transforms(path: PathLike) -> np.ndarray:
    """(F, 60, 4, 4) float64 global matrices of ``Simplified_MotionGlobalTransform/m*_gt.json`` (column vectors).

    Raises:
        FormatError: missing file, bad JSON, missing keys, a record without 960 floats, or a
            ``BoneKeyFrameNumber`` different from the number of records.
    """
    p = Path(path)
    doc = _load_json(p)
    if not isinstance(doc, dict) or any(k not in doc for k in GT_KEYS):
        raise FormatError(f"{p}: expected a JSON object with the keys {', '.join(GT_KEYS)}")
    recs = doc["BoneKeyFrameTransformRecord"]
    if not isinstance(recs, list):
        raise FormatError(f"{p}: 'BoneKeyFrameTransformRecord' must be a list of records")
    try:
        rows = [r["Transform"] for r in recs]
    except (TypeError, KeyError):
        raise FormatError(f"{p}: every record needs a 'Transform' list") from None
    try:
        a = np.asarray(rows, dtype=np.float64)
    except (TypeError, ValueError):
        bad = next((k for k, r in enumerate(rows) if not isinstance(r, list) or len(r) != 960), 0)
        raise FormatError(f"{p}: record {bad}: 'Transform' must be 960 numbers") from None
    if a.ndim != 2 or a.shape[1] != 960:
        raise FormatError(f"{p}: records must hold 960 floats (60 joints × 16) each, got shape {a.shape}")
    n = doc["BoneKeyFrameNumber"]
    if n != len(rows):
        raise FormatError(f"{p}: BoneKeyFrameNumber is {n} but there are {len(rows)} records")
    if not np.isfinite(a).all():
        raise FormatError(f"{p}: transforms contain NaN or infinite values")
    return np.swapaxes(a.reshape(len(rows), 60, 4, 4), -1, -2)  # column-major blocks → matrices


def visibility_mask(camera: DcmCamera, joints: np.ndarray) -> np.ndarray:
    """(T, 60) bool visibility of the joints (T = min of both lengths), DanceCamera3D's rule (spec §6.2)."""
    from choreocam.geometry.camera import CameraPose, joint_visibility  # noqa: PLC0415

    t = min(camera.n_frames, len(joints))
    pose = CameraPose(eye=camera.eye[:t], x_axis=camera.x_axis[:t], y_axis=camera.y_axis[:t],
                      z_axis=camera.z_axis[:t])
    return np.asarray(joint_visibility(np.asarray(joints[:t], np.float64), pose, camera.fov[:t], rule="dcm"))


def release_root(root: PathLike) -> Path:
    """The folder holding Train/Validation/Test: ``root`` itself, or ``root/amc_data_split_by_categories``."""
    r = Path(root)
    if not any((r / s).is_dir() for s in DCM_SPLITS) and (r / _RELEASE).is_dir():
        return r / _RELEASE
    return r


def _check_split(split: str) -> str:
    if split not in DCM_SPLITS:
        raise ConfigError(f"split must be one of {', '.join(DCM_SPLITS)}, got {split!r}")
    return split


def list_dcm_pieces(root: PathLike, split: str) -> list[PieceName]:
    """The pieces of a split folder, sorted by name, from its camera files (the audio names the category).

    Raises:
        FormatError: the split folder is missing, or a camera file has no audio file.
    """
    base = release_root(root) / _check_split(split)
    cam_dir, audio_dir = base / "CameraCentric", base / "Audio"
    for d in (cam_dir, audio_dir, base / "Simplified_MotionGlobalTransform"):
        if not d.is_dir():
            raise FormatError(f"{d}: folder is missing")
    cats: dict[tuple[int, int | None], str] = {}
    for p in audio_dir.iterdir():
        m = _AUDIO_FILE.match(p.name)
        if m:
            cats[(int(m.group(1)), None if m.group(2) is None else int(m.group(2)))] = m.group(3)
    out = []
    for p in cam_dir.iterdir():
        m = _CAM_FILE.match(p.name)
        if not m:
            continue
        key = (int(m.group(1)), None if m.group(2) is None else int(m.group(2)))
        if key not in cats:
            raise FormatError(f"{p}: no audio file {audio_dir}/a{p.stem[1:]}_<category>.wav for this camera")
        out.append(PieceName(cats[key], *key))
    return sorted(out, key=str)


def no_music_pieces(root: PathLike, split: str) -> set[str]:
    """Names of the pieces of a split whose audio is a silent placeholder (its ``no_music.json``; empty if absent).

    Raises:
        FormatError: the file is not a JSON list of piece names.
    """
    p = release_root(root) / _check_split(split) / NO_MUSIC_FILE
    if not p.exists():
        return set()
    doc = _load_json(p)
    if not isinstance(doc, list) or not all(isinstance(n, str) for n in doc):
        raise FormatError(f"{p}: expected a list of piece names (like 'J_3') whose music condition is dropped")
    for n in doc:
        PieceName.parse(n, where=str(p))
    return set(doc)


@dataclass
class DcmPiece:
    """One piece of the processed release.

    Attributes:
        name: its :class:`~choreocam.data.dcm_build.PieceName`; split: its folder.
        audio_path, camera_path, motion_path: its files.
        camera: the camera (T frames); joints: (F, 60, 3) float64 positions (F ≥ T);
        transforms: (F, 60, 4, 4) global matrices when read with ``transforms=True``, else None.
        mask: (T, 60) bool visibility.
        has_music: False when the split's ``no_music.json`` lists the piece (its audio is a silent placeholder).
    """

    name: PieceName
    split: str
    audio_path: Path
    camera_path: Path
    motion_path: Path
    camera: DcmCamera
    joints: np.ndarray
    mask: np.ndarray
    transforms: np.ndarray | None = None
    has_music: bool = True


def _piece_paths(base: Path, pn: PieceName) -> tuple[Path, Path, Path]:
    return (base / "Audio" / pn.audio_file, base / "CameraCentric" / pn.camera_file,
            base / "Simplified_MotionGlobalTransform" / pn.motion_file)


def read_dcm_piece(root: PathLike, split: str, name: str | PieceName, *, transforms: bool = False) -> DcmPiece:
    """Read one piece (``name`` like ``"C_66_6"``) of a split folder.

    Raises:
        FormatError: a file is missing or malformed, or the motion is shorter than the camera (names the file).
    """
    base = release_root(root) / _check_split(split)
    pn = name if isinstance(name, PieceName) else PieceName.parse(name)
    audio, cam_path, motion_path = _piece_paths(base, pn)
    if not audio.is_file():
        raise FormatError(f"{audio}: audio file is missing")
    camera = read_camera_centric(cam_path)
    tr = read_global_transforms(motion_path)
    if len(tr) < camera.n_frames:
        raise FormatError(f"{motion_path}: {len(tr)} motion frames but the camera {cam_path.name} has "
                          f"{camera.n_frames}; lengths must agree (the motion may be one frame longer)")
    joints = np.ascontiguousarray(tr[:, :, :3, 3])
    return DcmPiece(name=pn, split=split, audio_path=audio, camera_path=cam_path, motion_path=motion_path,
                    camera=camera, joints=joints, mask=visibility_mask(camera, joints),
                    transforms=tr if transforms else None, has_music=str(pn) not in no_music_pieces(root, split))


# -- normalisers -----------------------------------------------------------------------------------
@dataclass
class DcmNormalizers:
    """DanceCamera3D's six normalisers (spec §4.7).

    Channels: pose 180, distance 1, position 3, rotation 3, fov 1, eye 3.
    """

    pose: MinMaxNormalizer
    distance: MinMaxNormalizer
    position: MinMaxNormalizer
    rotation: MinMaxNormalizer
    fov: MinMaxNormalizer
    eye: MinMaxNormalizer

    def as_dict(self) -> dict[str, MinMaxNormalizer]:
        return {k: getattr(self, k) for k in ("pose", *NORMALIZER_GROUPS)}

    def camera(self, x: Any, *, inverse: bool = False) -> Any:
        """Normalise (or un-normalise) (..., 11) camera vectors group by group."""
        if tuple(x.shape)[-1:] != (len(CAMERA_CHANNELS),):
            raise ConfigError(f"camera vectors must have shape (..., {len(CAMERA_CHANNELS)}), got {tuple(x.shape)}")
        parts = []
        for group, sl in NORMALIZER_GROUPS.items():
            n = getattr(self, group)
            parts.append(n.inverse(x[..., sl]) if inverse else n.transform(x[..., sl]))
        return torch.cat(parts, dim=-1) if isinstance(x, torch.Tensor) else np.concatenate(parts, axis=-1)

    def save(self, path: PathLike) -> Path:
        """As ``.safetensors`` or ``.json`` (:func:`choreocam.data.normalize.save_normalizers`)."""
        return save_normalizers(self.as_dict(), path)

    @classmethod
    def load(cls, path: PathLike) -> DcmNormalizers:
        """Restore exactly what :meth:`save` wrote.

        Raises:
            FormatError: the file lacks one of the six groups or is not a normaliser file.
        """
        d = load_normalizers(path)
        names = ("pose", *NORMALIZER_GROUPS)
        missing = [n for n in names if n not in d]
        if missing:
            raise FormatError(f"{path}: DCM normaliser file lacks {', '.join(missing)}")
        if not all(isinstance(d[n], MinMaxNormalizer) for n in names):
            raise FormatError(f"{path}: DCM normalisers must be min-max normalisers")
        return cls(**{n: d[n] for n in names})  # type: ignore[arg-type]


# -- the windowed dataset --------------------------------------------------------------------------
class DcmWindowDataset(torch.utils.data.Dataset):
    """Fixed-length windows of one split of the processed release (module docstring).

    Args:
        root: the release folder (or the folder holding ``amc_data_split_by_categories``).
        split: ``"Train"``, ``"Validation"`` or ``"Test"``.
        windows: window length and stride (:data:`~choreocam.data.windows.DCM_TRAIN` by default).
        music: feature kind of :func:`choreocam.audio.features.music_features` (``"fact35"``,
            ``"bailando438"``, ``"jukebox"``) or None for no music.
        normalizers: :class:`DcmNormalizers` to apply to camera and pose (None: raw values).
        cache_dir: folder of the array cache for parsed pieces and music features (None: no cache).
        music_options: extra arguments for the features (``jukebox_weights``, ``jukebox_backbone``, ``start_bpm``).

    Attributes:
        pieces: the piece names in order; piece_frames: (P,) camera frames of each;
        piece_has_music: (P,) bool, False for the pieces of the split's ``no_music.json``;
        window_piece, window_start: (N,) piece index and start frame of every window.

    Raises:
        FormatError: a malformed or missing file (named), or audio shorter than the camera.
        ConfigError: bad split, window spec or music kind.
    """

    def __init__(
        self,
        root: PathLike,
        *,
        split: str = "Train",
        windows: WindowSpec | tuple[int, int] = DCM_TRAIN,
        music: str | None = "fact35",
        normalizers: DcmNormalizers | None = None,
        cache_dir: PathLike | None = None,
        music_options: Mapping[str, Any] | None = None,
    ) -> None:
        from choreocam.audio.features import check_kind  # noqa: PLC0415

        self.root = release_root(root)
        self.split = _check_split(split)
        self.length, self.stride = int(windows[0]), int(windows[1])
        n_windows(0, self.length, self.stride)  # validates
        if music is not None:
            check_kind(music)
        self.music_kind = music
        opts = dict(music_options or {})
        unknown = set(opts) - {"jukebox_weights", "jukebox_backbone", "start_bpm"}
        if unknown:
            raise ConfigError(f"unknown music options: {', '.join(sorted(unknown))}")
        cache = None
        if cache_dir is not None:
            from choreocam.data.cache import ArrayCache  # noqa: PLC0415

            cache = ArrayCache(cache_dir)
        self.pieces = list_dcm_pieces(self.root, self.split)
        silent = no_music_pieces(self.root, self.split)
        unknown = sorted(silent - {str(pn) for pn in self.pieces})
        if unknown:
            raise FormatError(f"{self.root / self.split / NO_MUSIC_FILE}: names pieces that are not in the split: "
                              f"{', '.join(unknown[:5])}")
        self.piece_has_music = np.asarray([str(pn) not in silent for pn in self.pieces], bool)
        base = self.root / self.split
        cams, poses, masks, music_arrays, frames = [], [], [], [], []
        for pn in self.pieces:
            arrays = _load_piece(base, pn, cache)
            t = arrays["camera"].shape[0]
            cams.append(arrays["camera"])
            poses.append(arrays["pose"])
            masks.append(arrays["mask"])
            frames.append(t)
            if music is not None and str(pn) in silent:  # a silent placeholder: never analysed as music
                from choreocam.audio.features import FEATURE_DIMS  # noqa: PLC0415

                music_arrays.append(np.zeros((t, FEATURE_DIMS[music]), np.float32))
            elif music is not None:
                music_arrays.append(_piece_music(base / "Audio" / pn.audio_file, music, t, cache, opts))
        self.piece_frames = np.asarray(frames, np.int64)
        self.offsets = np.concatenate([[0], np.cumsum(self.piece_frames)]).astype(np.int64)
        def cat(xs: list[np.ndarray], w: int) -> np.ndarray:
            return np.concatenate(xs) if xs else np.zeros((0, w), np.float32)

        self._camera_raw = cat(cams, 11).astype(np.float32)
        self._pose_raw = cat(poses, 180).astype(np.float32)
        self._mask = torch.from_numpy(cat(masks, 60).astype(np.float32))
        self._music = [torch.from_numpy(np.ascontiguousarray(m, dtype=np.float32)) for m in music_arrays]
        self.window_piece, self.window_start = window_index(self.piece_frames, self.length, self.stride)
        self._has_music = torch.from_numpy(self.piece_has_music)
        self._frame_start = self.offsets[self.window_piece] + self.window_start
        self.normalizers: DcmNormalizers | None = None
        self.set_normalizers(normalizers)

    # -- normalisation ---------------------------------------------------------------------------
    def set_normalizers(self, normalizers: DcmNormalizers | None) -> None:
        """Use these normalisers from now on (every frame is normalised once, here)."""
        if normalizers is not None and not isinstance(normalizers, DcmNormalizers):
            raise ConfigError(f"normalizers must be DcmNormalizers, got {type(normalizers).__name__}")
        self.normalizers = normalizers
        cam, pose = self._camera_raw, self._pose_raw
        if normalizers is not None:
            cam = normalizers.camera(cam)
            pose = normalizers.pose.transform(pose)
        self._camera = torch.from_numpy(np.ascontiguousarray(cam, dtype=np.float32))
        self._pose = torch.from_numpy(np.ascontiguousarray(pose, dtype=np.float32))

    def covered_frames(self) -> np.ndarray:
        """(frames,) bool over the concatenated pieces: frames inside at least one window."""
        cover = np.zeros(len(self._camera_raw) + 1, np.int64)
        np.add.at(cover, self._frame_start, 1)
        np.add.at(cover, self._frame_start + self.length, -1)
        return np.cumsum(cover)[:-1] > 0

    def raw_arrays(self) -> dict[str, np.ndarray]:
        """Unnormalised concatenated frames of all pieces: ``camera`` (N, 11), ``pose`` (N, 180)."""
        return {"camera": self._camera_raw, "pose": self._pose_raw}

    # -- access ----------------------------------------------------------------------------------
    def __len__(self) -> int:
        return int(len(self.window_start))

    def _index(self, i: int) -> int:
        if isinstance(i, bool) or not isinstance(i, int | np.integer):
            raise ConfigError(f"window index must be an integer, got {i!r}")
        n = len(self)
        if not -n <= int(i) < n:
            raise IndexError(f"window {i} out of range for {n} windows")
        return int(i) % n

    def __getitem__(self, i: int) -> dict[str, torch.Tensor]:
        i = self._index(i)
        a = int(self._frame_start[i])
        sl = slice(a, a + self.length)
        cam = self._camera[sl]
        out = {"camera": cam, "camera_polar": cam[:, POLAR], "camera_centric": cam[:, CENTRIC],
               "mask": self._mask[sl], "pose": self._pose[sl],
               "music_available": self._has_music[int(self.window_piece[i])],
               "piece": torch.tensor(int(self.window_piece[i])), "start": torch.tensor(int(self.window_start[i]))}
        if self._music:
            s = int(self.window_start[i])
            out["music"] = self._music[int(self.window_piece[i])][s: s + self.length]
        return out

    def get_batch(self, indices: Any) -> dict[str, torch.Tensor]:
        """The windows ``indices`` stacked (B, L, …), by one gather per field (faster than a DataLoader)."""
        idx = np.asarray(indices, dtype=np.int64).reshape(-1)
        n = len(self)
        if idx.size and (idx.min() < -n or idx.max() >= n):
            raise IndexError(f"window indices out of range for {n} windows")
        idx = idx % max(n, 1)
        rows = torch.from_numpy(self._frame_start[idx][:, None] + np.arange(self.length)[None, :])
        cam = self._camera[rows]
        out = {"camera": cam, "camera_polar": cam[..., POLAR], "camera_centric": cam[..., CENTRIC],
               "mask": self._mask[rows], "pose": self._pose[rows],
               "music_available": self._has_music[torch.from_numpy(self.window_piece[idx])],
               "piece": torch.from_numpy(self.window_piece[idx]), "start": torch.from_numpy(self.window_start[idx])}
        if self._music:
            out["music"] = torch.stack([self._music[int(p)][int(s): int(s) + self.length]
                                        for p, s in zip(self.window_piece[idx], self.window_start[idx], strict=True)])
        return out

    def batches(self, batch_size: int, *, shuffle: bool = True, generator: torch.Generator | None = None,
                drop_last: bool = False) -> Iterator[dict[str, torch.Tensor]]:
        """One epoch of batches through :meth:`get_batch` (shuffled with ``generator`` when asked)."""
        if isinstance(batch_size, bool) or not isinstance(batch_size, int) or batch_size < 1:
            raise ConfigError(f"batch_size must be a positive integer, got {batch_size!r}")
        order = torch.randperm(len(self), generator=generator).numpy() if shuffle else np.arange(len(self))
        stop = len(order) - (len(order) % batch_size if drop_last else 0)
        for a in range(0, stop, batch_size):
            yield self.get_batch(order[a: a + batch_size])


def _load_piece(base: Path, pn: PieceName, cache: Any) -> dict[str, np.ndarray]:
    audio, cam_path, motion_path = _piece_paths(base, pn)

    def compute() -> dict[str, np.ndarray]:
        camera = read_camera_centric(cam_path)
        tr = read_global_transforms(motion_path)
        t = camera.n_frames
        if len(tr) < t:
            raise FormatError(f"{motion_path}: {len(tr)} motion frames but the camera {cam_path.name} has {t}; "
                              "lengths must agree (the motion may be one frame longer)")
        joints = tr[:t, :, :3, 3]
        return {"camera": camera.vector().astype(np.float32), "pose": joints.reshape(t, 180).astype(np.float32),
                "mask": visibility_mask(camera, joints)}

    if not audio.is_file():
        raise FormatError(f"{audio}: audio file is missing")
    if cache is None:
        return compute()
    return cache.get_or_compute("dcm-piece", [cam_path, motion_path], {"version": 1}, compute)


def _piece_music(path: Path, kind: str, n: int, cache: Any, opts: Mapping[str, Any]) -> np.ndarray:
    from choreocam import __version__  # noqa: PLC0415
    from choreocam.audio.features import feature_rate, music_features  # noqa: PLC0415
    from choreocam.audio.io import load_audio  # noqa: PLC0415

    def compute() -> dict[str, np.ndarray]:
        sr = None if kind == "jukebox" else feature_rate(DCM_FPS)
        y, sr_out = load_audio(path, sr=sr, min_duration=1.0 / DCM_FPS)
        return {"features": music_features(y, sr=sr_out, fps=DCM_FPS, kind=kind, start_bpm=opts.get("start_bpm"),
                                           jukebox_weights=opts.get("jukebox_weights"),
                                           jukebox_backbone=opts.get("jukebox_backbone"))}

    if cache is None or opts.get("jukebox_backbone") is not None:
        feats = compute()["features"]
    else:
        config = {"kind": kind, "fps": DCM_FPS, "start_bpm": opts.get("start_bpm"), "choreocam": __version__}
        feats = cache.get_or_compute("music-features", [path], config, compute)["features"]
    if len(feats) < n - 2:
        raise FormatError(f"{path}: the audio covers {len(feats)} frames but the camera has {n}")
    if len(feats) < n:  # the sample rounding of the cut may lose the last frame or two
        feats = np.concatenate([feats, np.repeat(feats[-1:], n - len(feats), axis=0)])
    return feats[:n]


def piece_music(piece: DcmPiece, kind: str, *, cache: Any = None, **options: Any) -> np.ndarray:
    """(T, D) music features of a whole piece at 30 fps, one row per camera frame (what the windows slice);
    zeros for a piece without music (``piece.has_music`` False).

    Args:
        piece: a :func:`read_dcm_piece` result.
        kind: ``fact35``, ``bailando438`` or ``jukebox`` (:func:`choreocam.audio.features.music_features`).
        cache: an optional :class:`~choreocam.data.cache.ArrayCache`.
        **options: ``start_bpm``, ``jukebox_weights``, ``jukebox_backbone`` as for the window dataset.

    Raises:
        ConfigError: an unknown feature kind.
        FormatError: the audio is missing or shorter than the camera.
    """
    from choreocam.audio.features import FEATURE_DIMS  # noqa: PLC0415

    if kind not in FEATURE_DIMS:
        raise ConfigError(f"piece_music: unknown music features {kind!r}; expected one of {list(FEATURE_DIMS)}")
    if not piece.audio_path.is_file():
        raise FormatError(f"{piece.audio_path}: audio file is missing")
    if not piece.has_music:  # a silent placeholder (no_music.json): zeros, never analysed as music
        return np.zeros((piece.camera.n_frames, FEATURE_DIMS[kind]), np.float32)
    return _piece_music(piece.audio_path, kind, piece.camera.n_frames, cache, options)


def fit_dcm_normalizers(dataset: DcmWindowDataset) -> DcmNormalizers:
    """Fit the six min–max normalisers on every frame that a window of ``dataset`` covers (spec §4.7).

    Raises:
        ConfigError: the dataset has no window.
    """
    if not isinstance(dataset, DcmWindowDataset):
        raise ConfigError(f"fit_dcm_normalizers needs a DcmWindowDataset, got {type(dataset).__name__}")
    if len(dataset) == 0:
        raise ConfigError(f"{dataset.root / dataset.split}: no window to fit normalisers on")
    keep = dataset.covered_frames()
    raw = dataset.raw_arrays()
    cam = raw["camera"][keep]
    groups = {g: MinMaxNormalizer.fit(cam[:, sl]) for g, sl in NORMALIZER_GROUPS.items()}
    return DcmNormalizers(pose=MinMaxNormalizer.fit(raw["pose"][keep]), **groups)


# -- checks ----------------------------------------------------------------------------------------
def _audio_info(path: Path) -> tuple[int, float]:
    """(samples, sample rate) of an audio file, from its header."""
    import soundfile  # noqa: PLC0415

    try:
        info = soundfile.info(str(path))
    except Exception as exc:  # noqa: BLE001 - soundfile raises several types for unreadable files
        raise FormatError(f"{path}: unreadable audio ({exc})") from None
    return int(info.frames), float(info.samplerate)


def _audio_seconds(path: Path) -> float:
    n, sr = _audio_info(path)
    return n / sr


def _find_splits(root: Path) -> Path | None:
    for cand in (root / "split", root.parent / "split", root.parent.parent / "split"):
        if (cand / "long2short.json").is_file():
            return cand
    return None


def check_dcm(root: PathLike, *, splits_dir: PathLike | None = None) -> CheckReport:
    """Check a processed release: folders, pairing, parsing, lengths; counts of pieces, minutes and windows.

    ``splits_dir`` (default: a ``split/`` folder beside the release, if any) also checks that every listed
    piece is present in its folder.
    """
    r = release_root(root)
    rep = CheckReport(layout="dcm", root=r)
    if not r.is_dir():
        rep.error(f"{r}: folder does not exist")
        return rep
    found = [s for s in DCM_SPLITS if (r / s).is_dir()]
    if not found:
        rep.error(f"{r}: none of the split folders {', '.join(DCM_SPLITS)} exists")
        return rep
    total_frames = 0
    present: dict[str, set[str]] = {}
    for split in DCM_SPLITS:
        base = r / split
        if not base.is_dir():
            rep.error(f"{base}: split folder is missing")
            continue
        missing_dirs = [d for d in _SUBDIRS if not (base / d).is_dir()]
        for d in missing_dirs:
            rep.error(f"{base / d}: folder is missing")
        if missing_dirs:
            continue
        cams, motions, audios, masks = {}, {}, {}, {}
        for folder, pattern, store in ((base / "CameraCentric", _CAM_FILE, cams),
                                       (base / "Simplified_MotionGlobalTransform", _MOTION_FILE, motions),
                                       (base / "Audio", _AUDIO_FILE, audios), (base / "BoneMask", _MASK_FILE, masks)):
            if not folder.is_dir():
                continue
            for p in sorted(folder.iterdir()):
                m = pattern.match(p.name)
                if not m:
                    rep.warn(f"{p}: unexpected file name")
                    continue
                store[(int(m.group(1)), None if m.group(2) is None else int(m.group(2)))] = p
        keys = sorted(set(cams) | set(motions) | set(audios), key=lambda k: (k[0], -1 if k[1] is None else k[1]))
        n_ok = frames = w_train = w_test = 0
        present[split] = set()
        for key in keys:
            stem = f"{key[0]}" + ("" if key[1] is None else f"_{key[1]}")
            lacks = [what for what, store in (("camera", cams), ("motion", motions), ("audio", audios))
                     if key not in store]
            if lacks:
                have = next(store[key] for store in (cams, motions, audios) if key in store)
                rep.error(f"{have}: unpaired piece {stem}: no {' and no '.join(lacks)} file")
                continue
            try:
                camera = read_camera_centric(cams[key])
                tr = read_global_transforms(motions[key])
                t = camera.n_frames
                if len(tr) < t:
                    raise FormatError(f"{motions[key]}: {len(tr)} motion frames but the camera has {t}")
                secs = _audio_seconds(audios[key])
                if secs * DCM_FPS < t - 2:
                    raise FormatError(f"{audios[key]}: {secs:.3f} s of audio but the camera has {t} frames "
                                      f"({t / DCM_FPS:.3f} s)")
                if key in masks:
                    doc = _load_json(masks[key])
                    bm = np.asarray(doc.get("bone_mask", []) if isinstance(doc, dict) else [])
                    if bm.shape != (min(t, len(tr)), 60):
                        raise FormatError(f"{masks[key]}: bone_mask has shape {bm.shape}, expected "
                                          f"({min(t, len(tr))}, 60)")
            except FormatError as exc:
                rep.error(str(exc))
                continue
            cat = audios[key].name.rsplit("_", 1)[1][0]
            present[split].add(str(PieceName(cat, *key)))
            if t < DCM_TRAIN.length:
                rep.warn(f"{cams[key]}: {t} frames, shorter than one {DCM_TRAIN.length}-frame window")
            n_ok += 1
            frames += t
            w_train += n_windows(t, *DCM_TRAIN)
            w_test += n_windows(t, *DCM_TEST)
        total_frames += frames
        rep.counts[f"{split}_pieces"] = n_ok
        rep.counts[f"{split}_minutes"] = round(frames / DCM_FPS / 60.0, 3)
        rep.counts[f"{split}_windows_150_15"] = w_train
        rep.counts[f"{split}_windows_150_75"] = w_test
    rep.counts["minutes"] = round(total_frames / DCM_FPS / 60.0, 3)
    sd = Path(splits_dir) if splits_dir is not None else _find_splits(r)
    if sd is not None:
        try:
            splits = read_dcm_splits(sd)
        except FormatError as exc:
            rep.error(str(exc))
        else:
            for split, names in splits.lists.items():
                absent = [n for n in names if n not in present.get(split, set())]
                if absent:
                    rep.error(f"{sd / SPLIT_FILES[split]}: {len(absent)} listed pieces missing from {r / split}: "
                              + ", ".join(absent[:10]))
    if sum(rep.counts.get(f"{s}_pieces", 0) for s in DCM_SPLITS) == 0:
        rep.error(f"{r}: no usable piece")
    return rep


def check_dcm_raw(root: PathLike, *, splits_dir: PathLike | None = None) -> CheckReport:
    """Check a raw release (``amc{i}/a{i}.wav, c{i}.vmd, m{i}.vmd``): presence, parsing, lengths; with the
    split folder (``splits_dir``, default a ``split/`` folder beside ``root``), also ``file_size.json``,
    categories and that every ``long2short`` piece fits the aligned sequence.
    """
    from choreocam.formats.vmd import read_vmd  # noqa: PLC0415

    r = Path(root)
    if r.is_dir() and not any(p.name.startswith("amc") for p in r.iterdir()) and (r / "amc_raw_data").is_dir():
        r = r / "amc_raw_data"
    rep = CheckReport(layout="dcm-raw", root=r)
    if not r.is_dir():
        rep.error(f"{r}: folder does not exist")
        return rep
    seqs = raw_sequences(r)
    for p in sorted(r.iterdir()):
        if p.is_dir() and p.name.startswith("amc") and not re.fullmatch(r"amc\d+", p.name):
            rep.warn(f"{p}: not an amc{{i}} folder name")
    if not seqs:
        rep.error(f"{r}: no amc{{i}} folders")
        return rep
    sd = Path(splits_dir) if splits_dir is not None else _find_splits(r)
    splits: DcmSplits | None = None
    if sd is not None:
        try:
            splits = read_dcm_splits(sd)
        except FormatError as exc:
            rep.error(str(exc))
    aligned: dict[int, int] = {}
    seconds = 0.0
    for i, folder in seqs.items():
        files = {"audio": folder / f"a{i}.wav", "camera": folder / f"c{i}.vmd", "motion": folder / f"m{i}.vmd"}
        lacks = [f"{p.name}" for p in files.values() if not p.is_file()]
        for p in sorted(folder.iterdir()):
            if p not in files.values():
                rep.warn(f"{p}: unexpected file")
        if lacks:
            rep.error(f"{folder}: missing {', '.join(lacks)}")
            continue
        try:
            n_samples, sr = _audio_info(files["audio"])
            secs = n_samples / sr
            motion = read_vmd(files["motion"])
            if len(motion.bones) == 0:
                raise FormatError(f"{files['motion']}: the motion has no bone keys")
            camera = read_vmd(files["camera"])
            if len(camera.cameras) == 0:
                raise FormatError(f"{files['camera']}: the camera file has no camera keys")
        except FormatError as exc:
            rep.error(str(exc))
            continue
        m_frames = int(motion.bones["frame"].max()) + 1
        c_last = int(camera.cameras["frame"].max())
        a_frames = int(math.floor(secs * DCM_FPS))
        seconds += secs
        if abs(a_frames - m_frames) > DCM_FPS or abs(c_last + 1 - min(a_frames, m_frames)) > DCM_FPS:
            rep.warn(f"{folder}: lengths disagree by more than 1 s: audio {a_frames} frames, motion {m_frames}, "
                     f"camera to frame {c_last} (the alignment keeps the shortest)")
        try:
            aligned[i] = align_length(n_samples, sr, m_frames, camera.cameras["frame"])
        except FormatError as exc:
            rep.error(f"{files['camera']}: {exc}")
    rep.counts["sequences"] = len(seqs)
    rep.counts["sequences_ok"] = len(aligned)
    rep.counts["audio_minutes"] = round(seconds / 60.0, 3)
    rep.counts["aligned_minutes"] = round(sum(aligned.values()) / DCM_FPS / 60.0, 3)
    if splits is not None:
        _check_raw_against_splits(rep, seqs, aligned, splits, sd)  # type: ignore[arg-type]
    return rep


def _check_raw_against_splits(rep: CheckReport, seqs: dict[int, Path], aligned: dict[int, int],
                              splits: DcmSplits, sd: Path) -> None:
    if splits.file_size is not None:
        from choreocam.data.dcm_build import _check_sizes  # noqa: PLC0415

        for msg in _check_sizes(seqs, splits.file_size, sd / "file_size.json"):
            rep.error(msg)
        listed = {int(re.sub(r"\D", "", f)) for f in splits.file_size["audio_file_size"]}
        for i in sorted(listed - set(seqs)):
            rep.warn(f"{sd / 'file_size.json'}: lists sequence {i}, which has no amc{i} folder")
    cats = splits.category_of()
    for i in seqs:
        if i not in cats:
            rep.error(f"{sd / 'music_categories.json'}: sequence {i} has no category")
        if i not in splits.long2short:
            rep.error(f"{sd / 'long2short.json'}: sequence {i} has no entry")
            continue
        if i in aligned:
            for k, (_a, b) in enumerate(splits.long2short[i]):
                if b > aligned[i] - 1:
                    rep.error(f"{sd / 'long2short.json'}: sequence {i} piece {k} ends at frame {b}, after the "
                              f"aligned sequence (frames 0..{aligned[i] - 1})")
    names = [n for v in splits.lists.values() for n in v]
    rep.counts["listed_pieces"] = len(names)
    absent = sorted({PieceName.parse(n).seq for n in names} - set(seqs))
    if absent:
        rep.warn(f"{len(absent)} sequences named in the split lists have no amc folder: "
                 + ", ".join(map(str, absent[:10])))
