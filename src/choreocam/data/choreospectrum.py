"""ChoreoSpectrum3D in the layout the EnchantDance code expects (spec dance.md §1.6), and its dataset.

Layout read here (nothing is downloaded)::

    <root>/smpl/<name>.npy       float (T, 219): root translation (3, metres, y-up) ‖ 24 row-major local
                                 rotation matrices (216); layout ENCHANTDANCE_219; 20 fps
    <root>/feature/<name>.npy    float (T, D) music features, frame-aligned with the motion (Jukebox: D = 4800)
    <split_dir>/<split>.txt      one <name> per line: train.txt, test.txt (the reference's val = test);
                                 ``split_dir`` defaults to ``<root>``

Differences from the reference loader, on purpose:

* the root translation (columns 0–2) is **kept**; the reference drops it (``[:, 3:]``) and so
  generates no global trajectory;
* items need not be exactly 200 frames: each sequence is cut into windows of
  :data:`CHOREOSPECTRUM_ITEM` (200 frames every 200 at 20 fps, i.e. one window per 200-frame item,
  the reference's sample); a shorter sequence gives no window (and a warning from the checker).

No normalisation is applied (the reference's ``inv_transform`` is the identity).
"""

from __future__ import annotations

import warnings
from collections.abc import Callable, Iterable
from pathlib import Path

import numpy as np
import torch
from torch.utils.data import Dataset

from choreocam.core.errors import ConfigError, FormatError
from choreocam.core.paths import PathLike, atomic_write, atomic_write_text
from choreocam.data.aistpp import DanceWindow, read_name_list
from choreocam.data.check import CheckReport
from choreocam.data.representations import ENCHANTDANCE_219
from choreocam.data.windows import WindowSpec, n_windows, windows_from_counts

__all__ = [
    "CHOREOSPECTRUM_FPS",
    "CHOREOSPECTRUM_ITEM",
    "ChoreoSpectrumDataset",
    "check_choreospectrum",
    "choreospectrum_sequences",
    "read_choreospectrum_sequence",
    "write_choreospectrum_sequence",
    "write_choreospectrum_split",
]

#: Frame rate of ChoreoSpectrum3D motion and features.
CHOREOSPECTRUM_FPS = 20.0
#: The reference's sample: 200 frames (10 s at 20 fps); non-overlapping windows of it.
CHOREOSPECTRUM_ITEM = WindowSpec(200, 200, fps=CHOREOSPECTRUM_FPS)
_SMPL = "smpl"
_FEATURE = "feature"


def _check_name(name: str) -> str:
    if not isinstance(name, str) or not name or "/" in name or "\\" in name or name in (".", ".."):
        raise ConfigError(f"a ChoreoSpectrum3D item name must be a plain file stem, got {name!r}")
    return name


def write_choreospectrum_sequence(
    root: PathLike, name: str, *, motion_219: np.ndarray, features: np.ndarray
) -> tuple[Path, Path]:
    """Write ``smpl/<name>.npy`` and ``feature/<name>.npy`` under ``root`` (folders created, atomic writes).

    Args:
        root: dataset folder.
        name: item name (file stem).
        motion_219: ``(T, 219)`` float (translation ‖ 24 row-major rotation matrices), 20 fps.
        features: ``(T, D)`` float music features on the same frames.

    Returns:
        The two paths written.

    Raises:
        ConfigError: bad name, shapes, frame counts that disagree, or non-finite values.
    """
    _check_name(name)
    motion = np.asarray(motion_219)
    feats = np.asarray(features)
    if motion.ndim != 2 or motion.shape[1] != ENCHANTDANCE_219.dim:
        raise ConfigError(f"motion_219 must have shape (T, 219), got {motion.shape}")
    if feats.ndim != 2 or feats.shape[0] != motion.shape[0]:
        raise ConfigError(f"features must have shape ({motion.shape[0]}, D) to match motion_219, got {feats.shape}")
    if not (np.isfinite(motion).all() and np.isfinite(feats).all()):
        raise ConfigError("motion_219 and features must be finite")
    root = Path(root)
    out = []
    for sub, arr in ((_SMPL, motion), (_FEATURE, feats)):
        (root / sub).mkdir(parents=True, exist_ok=True)
        arr = arr if arr.dtype.kind == "f" else arr.astype(np.float32)
        out.append(atomic_write(root / sub / f"{name}.npy", lambda fh, a=arr: np.save(fh, a, allow_pickle=False)))
    return out[0], out[1]


def write_choreospectrum_split(split_dir: PathLike, split: str, names: Iterable[str]) -> Path:
    """Write ``<split_dir>/<split>.txt`` with one name per line (atomically)."""
    _check_name(split)
    d = Path(split_dir)
    d.mkdir(parents=True, exist_ok=True)
    return atomic_write_text(d / f"{split}.txt", "".join(f"{_check_name(n)}\n" for n in names))


def _load_npy(path: Path, what: str) -> np.ndarray:
    if not path.is_file():
        raise FormatError(f"{path}: {what} file does not exist")
    try:
        a = np.load(path, allow_pickle=False)
    except (ValueError, OSError, EOFError) as err:
        raise FormatError(f"{path}: not a readable .npy array ({err})") from None
    if not isinstance(a, np.ndarray) or a.dtype.kind not in "fiu":
        raise FormatError(f"{path}: expected a numeric array, got {getattr(a, 'dtype', type(a))}")
    if a.ndim != 2:
        raise FormatError(f"{path}: {what} must be 2-D (T, ·), got shape {a.shape}")
    if not np.isfinite(a).all():
        raise FormatError(f"{path}: {what} contains NaN or infinite values")
    return a


def read_choreospectrum_sequence(root: PathLike, name: str) -> tuple[np.ndarray, np.ndarray]:
    """``(motion (T, 219), features (T, D))`` of one item, float32.

    Raises:
        FormatError: a file is missing or unreadable, the motion is not 219 wide, or the two frame
            counts differ (the file is named).
    """
    root = Path(root)
    _check_name(name)
    motion_path, feature_path = root / _SMPL / f"{name}.npy", root / _FEATURE / f"{name}.npy"
    motion = _load_npy(motion_path, "motion")
    if motion.shape[1] != ENCHANTDANCE_219.dim:
        raise FormatError(f"{motion_path}: motion must have shape (T, 219), got {motion.shape}")
    feats = _load_npy(feature_path, "feature")
    if feats.shape[0] != motion.shape[0]:
        raise FormatError(f"{feature_path}: {feats.shape[0]} feature frames but {motion_path.name} has "
                          f"{motion.shape[0]} motion frames")
    return motion.astype(np.float32, copy=False), feats.astype(np.float32, copy=False)


def choreospectrum_sequences(split_dir: PathLike, split: str) -> list[str]:
    """Names in ``<split_dir>/<split>.txt`` (FormatError if it is missing)."""
    _check_name(split)
    return read_name_list(Path(split_dir) / f"{split}.txt")


class ChoreoSpectrumDataset(Dataset):
    """Windows of one ChoreoSpectrum3D split: 219-d motion (translation kept) and music features, 20 fps.

    Everything is read when the dataset is built and kept in memory; items are slices of it.

    Args:
        root: dataset folder (``smpl/``, ``feature/``).
        split: split file stem (``"train"``, ``"test"``).
        split_dir: folder of the split files; default ``root``.
        window: windows in frames; default :data:`CHOREOSPECTRUM_ITEM` (200 every 200).
        genre_of: ``name -> genre index`` (the layout carries no genre labels); default -1.

    Raises:
        FormatError: the split file or an item's files are missing or malformed, or items' feature
            widths differ (the file is named).
    """

    def __init__(
        self,
        root: PathLike,
        *,
        split: str = "train",
        split_dir: PathLike | None = None,
        window: WindowSpec = CHOREOSPECTRUM_ITEM,
        genre_of: Callable[[str], int] | None = None,
    ) -> None:
        if not isinstance(window, WindowSpec):
            raise ConfigError(f"window must be a WindowSpec, got {window!r}")
        self.root = Path(root)
        self.window = window
        self.names = choreospectrum_sequences(Path(split_dir) if split_dir is not None else self.root, split)
        self._motion: list[np.ndarray] = []
        self._music: list[np.ndarray] = []
        width = None
        for name in self.names:
            motion, feats = read_choreospectrum_sequence(self.root, name)
            if width is None:
                width = feats.shape[1]
            elif feats.shape[1] != width:
                raise FormatError(f"{self.root / _FEATURE / (name + '.npy')}: {feats.shape[1]} feature columns, "
                                  f"but earlier items have {width}")
            self._motion.append(motion)
            self._music.append(feats)
        self.genres = [(-1 if genre_of is None else int(genre_of(n))) for n in self.names]
        counts = np.array([n_windows(m.shape[0], window.length, window.stride) for m in self._motion], dtype=np.int64)
        self.window_counts = counts
        self._seq, self._start = windows_from_counts(counts, window.stride)
        if len(self._seq) == 0:
            warnings.warn(f"{self.root}: split {split!r} has no windows of {window.length} frames", stacklevel=2)

    def __len__(self) -> int:
        return int(self._seq.shape[0])

    def __getitem__(self, index: int) -> DanceWindow:
        if not -len(self) <= index < len(self):
            raise IndexError(f"window {index} out of range for {len(self)} windows")
        seq, start = int(self._seq[index]), int(self._start[index])
        end = start + self.window.length
        return DanceWindow(motion=torch.from_numpy(self._motion[seq][start:end].copy()),
                           music=torch.from_numpy(self._music[seq][start:end].copy()),
                           genre=self.genres[seq], sequence=seq, start=start)


def check_choreospectrum(
    root: PathLike, *, split_dir: PathLike | None = None, splits: tuple[str, ...] = ("train", "test")
) -> CheckReport:
    """Validate a ChoreoSpectrum3D folder (``choreocam data check --layout choreospectrum``).

    Errors: missing ``smpl/`` or ``feature/`` folder or split file, a split item whose files are
    missing, an unreadable or non-finite array, a motion not 219 wide, frame counts that differ
    between an item's motion and features, feature widths that differ between items. Warnings:
    items that are not exactly 200 frames (the reference loader assumes 200; here they give
    ``⌊T/200⌋`` windows), unpaired files, items in no split.

    Counts: ``items``, ``minutes``, ``feature_dim``, ``split_<s>``, ``windows_<s>``.
    """
    root = Path(root)
    split_root = Path(split_dir) if split_dir is not None else root
    report = CheckReport("choreospectrum", root)
    if not root.is_dir():
        report.error(f"{root}: not a folder")
        return report
    stems = {}
    for sub in (_SMPL, _FEATURE):
        d = root / sub
        if not d.is_dir():
            report.error(f"{d}: folder does not exist")
            stems[sub] = set()
        else:
            stems[sub] = {p.stem for p in d.glob("*.npy")}
    for only, other in ((_SMPL, _FEATURE), (_FEATURE, _SMPL)):
        for name in sorted(stems[only] - stems[other]):
            report.warn(f"{root / only / (name + '.npy')}: no matching {other}/{name}.npy")
    frames: dict[str, int] = {}
    widths: dict[int, str] = {}
    for name in sorted(stems[_SMPL] & stems[_FEATURE]):
        try:
            motion, feats = read_choreospectrum_sequence(root, name)
        except FormatError as err:
            report.error(str(err))
            continue
        frames[name] = motion.shape[0]
        widths.setdefault(feats.shape[1], name)
        if motion.shape[0] != CHOREOSPECTRUM_ITEM.length:
            report.warn(f"{root / _SMPL / (name + '.npy')}: {motion.shape[0]} frames, not the "
                        f"{CHOREOSPECTRUM_ITEM.length} the reference loader assumes")
    if len(widths) > 1:
        desc = ", ".join(f"{w} ({root / _FEATURE / (n + '.npy')})" for w, n in widths.items())
        report.error(f"feature widths differ between items: {desc}")
    report.counts["items"] = len(frames)
    report.counts["minutes"] = round(sum(frames.values()) / CHOREOSPECTRUM_FPS / 60.0, 3)
    report.counts["feature_dim"] = next(iter(widths)) if len(widths) == 1 else None
    listed: set[str] = set()
    for split in splits:
        path = split_root / f"{split}.txt"
        if not path.is_file():
            report.error(f"{path}: split file does not exist")
            continue
        names = read_name_list(path)
        listed.update(names)
        report.counts[f"split_{split}"] = len(names)
        total = 0
        for name in names:
            if name in frames:
                total += n_windows(frames[name], CHOREOSPECTRUM_ITEM.length, CHOREOSPECTRUM_ITEM.stride)
            elif name not in stems[_SMPL] or name not in stems[_FEATURE]:
                missing = _SMPL if name not in stems[_SMPL] else _FEATURE
                report.error(f"{root / missing / (name + '.npy')}: file of {split} item {name} does not exist")
        report.counts[f"windows_{split}"] = total
    stray = sorted(set(frames) - listed)
    if stray:
        report.warn(f"{root}: {len(stray)} item(s) in no split, e.g. {stray[0]}")
    return report
