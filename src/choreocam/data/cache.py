"""A content-addressed cache of computed arrays: music features, baked motions, anything reproducible.

An entry is keyed by what it was computed from: the SHA-256 of every input file's *content* (not
its name or time), the kind of computation, a format version and the configuration (canonical
JSON, including choreocam's version, so that new code recomputes). A changed input or setting
recomputes and an unchanged one never does, wherever the files are moved. Entries are ``.npz``
files of plain arrays under a folder the user chooses, written atomically (temporary file, then
rename), so an interrupted run leaves no corrupt entry; an unreadable entry (truncated by a disk
crash, edited by hand) is recomputed and replaced. Entries are read with ``allow_pickle=False``:
nothing in the cache is ever unpickled.
"""

from __future__ import annotations

import hashlib
import json
import os
import warnings
import zipfile
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from choreocam import __version__
from choreocam.core.errors import ConfigError
from choreocam.core.paths import PathLike, atomic_write, require_file

__all__ = ["ArrayCache", "cached_baked_motion", "cached_music_features", "file_digest"]

#: Bump when the layout of cached entries changes; old entries are then ignored.
CACHE_VERSION = 1
_CHUNK = 1 << 20
_digests: dict[tuple[str, int, int], str] = {}


def file_digest(path: PathLike) -> str:
    """SHA-256 (hex) of a file's bytes; remembered per (path, size, mtime) within the process."""
    p = require_file(path)
    st = p.stat()
    memo = (str(p.resolve()), st.st_size, st.st_mtime_ns)
    if memo in _digests:
        return _digests[memo]
    h = hashlib.sha256()
    with open(p, "rb") as fh:
        while chunk := fh.read(_CHUNK):
            h.update(chunk)
    _digests[memo] = h.hexdigest()
    return _digests[memo]


def _canonical(config: Mapping[str, Any]) -> str:
    try:
        return json.dumps(config, sort_keys=True, separators=(",", ":"), allow_nan=False, default=_plain)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"cache configuration must be JSON-able numbers, strings, lists and dicts: {exc}") from None


def _plain(x: Any) -> Any:
    if isinstance(x, np.generic):
        return x.item()
    if isinstance(x, Path):
        return str(x)
    raise TypeError(f"{type(x).__name__} is not JSON-able")


class ArrayCache:
    """Arrays computed from files, stored under ``root/<kind>/<key[:2]>/<key>.npz``.

    Args:
        root: the cache folder (created when first written).

    Attributes:
        hits, misses: how many lookups were served from the cache and how many were computed.
    """

    def __init__(self, root: PathLike) -> None:
        self.root = Path(root)
        if self.root.exists() and not self.root.is_dir():
            raise ConfigError(f"{self.root}: the cache folder is a file")
        self.hits = 0
        self.misses = 0

    def key(self, kind: str, inputs: Sequence[PathLike], config: Mapping[str, Any]) -> str:
        """The entry key: SHA-256 over the kind, the version, the inputs' content digests and the configuration."""
        if not kind or not kind.replace("-", "").replace("_", "").isalnum():
            raise ConfigError(f"cache kind must be a plain name (letters, digits, - and _), got {kind!r}")
        h = hashlib.sha256()
        h.update(f"{kind}\0{CACHE_VERSION}\0".encode())
        for p in inputs:
            h.update(file_digest(p).encode() + b"\0")
        h.update(_canonical(config).encode())
        return h.hexdigest()

    def path(self, kind: str, key: str) -> Path:
        return self.root / kind / key[:2] / f"{key}.npz"

    def _load(self, path: Path) -> dict[str, np.ndarray] | None:
        try:
            with np.load(path, allow_pickle=False) as z:
                return {k: z[k] for k in z.files}
        except (OSError, ValueError, EOFError, zipfile.BadZipFile) as exc:
            warnings.warn(f"{path}: unreadable cache entry ({exc}); recomputing it", stacklevel=3)
            return None

    def get_or_compute(
        self,
        kind: str,
        inputs: Sequence[PathLike],
        config: Mapping[str, Any],
        compute: Callable[[], Mapping[str, np.ndarray]],
    ) -> dict[str, np.ndarray]:
        """The cached arrays for (kind, inputs, config), computing and storing them on a miss.

        ``compute`` returns named arrays of plain dtypes (no objects). If it raises, nothing is stored.
        """
        path = self.path(kind, self.key(kind, inputs, config))
        if path.is_file():
            found = self._load(path)
            if found is not None:
                self.hits += 1
                return found
        self.misses += 1
        arrays = {str(k): np.asarray(v) for k, v in compute().items()}
        for name, a in arrays.items():
            if a.dtype.hasobject:
                raise ConfigError(f"cache entry {kind}: array {name!r} holds Python objects; only plain arrays "
                                  "are cached")
        path.parent.mkdir(parents=True, exist_ok=True)
        atomic_write(path, lambda fh: np.savez(fh, **arrays))
        return arrays

    def clear(self, kind: str | None = None) -> int:
        """Delete entries (of one kind, or all); returns how many were removed."""
        base = self.root / kind if kind else self.root
        n = 0
        if base.is_dir():
            for p in base.rglob("*.npz"):
                os.unlink(p)
                n += 1
        return n


def cached_music_features(song: PathLike, *, kind: str = "fact35", fps: float = 30.0,
                          cache: ArrayCache | None = None, start_bpm: float | None = None) -> np.ndarray:
    """:func:`choreocam.audio.features.music_features` of a song file, through ``cache`` when given.

    The key covers the song's bytes, ``kind``, ``fps`` and ``start_bpm``.
    """
    from choreocam.audio.features import feature_rate, music_features
    from choreocam.audio.io import load_audio

    def compute() -> dict[str, np.ndarray]:
        y, sr = load_audio(song, sr=feature_rate(fps), min_duration=1.0 / fps)
        return {"features": music_features(y, sr=sr, fps=fps, kind=kind, start_bpm=start_bpm)}

    if cache is None:
        return compute()["features"]
    config = {"kind": kind, "fps": float(fps), "start_bpm": start_bpm, "choreocam": __version__}
    return cache.get_or_compute("music-features", [song], config, compute)["features"]


def cached_baked_motion(motion: PathLike, *, model: PathLike | None = None, fps: float = 30.0,
                        cache: ArrayCache | None = None) -> dict[str, np.ndarray]:
    """A dance VMD played on a model (default: the mannequin), through ``cache`` when given.

    Returns ``positions`` (F, B, 3), ``world`` (F, B, 4, 4) and ``dcm_positions`` (F, 60, 3), right-handed.
    """
    from choreocam.convert.mannequin import build_mannequin
    from choreocam.convert.mmd_playback import bake_motion, dcm_joint_positions
    from choreocam.formats.model import read_model
    from choreocam.formats.vmd import read_vmd

    def compute() -> dict[str, np.ndarray]:
        mmd_model = read_model(model) if model is not None else build_mannequin()
        baked = bake_motion(mmd_model, read_vmd(motion), fps=fps)
        return {"positions": baked.positions, "world": baked.world,
                "dcm_positions": dcm_joint_positions(baked, warn=False)}

    if cache is None:
        return compute()
    inputs = [motion] + ([model] if model is not None else [])
    config = {"fps": float(fps), "model": "file" if model is not None else "mannequin", "choreocam": __version__}
    return cache.get_or_compute("baked-motion", inputs, config, compute)
