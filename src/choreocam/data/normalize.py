"""Per-channel normalisers fitted on training data, saved as plain tensors (safetensors or JSON), never pickled.

:class:`MinMaxNormalizer` is DanceCamera3D's scaler exactly (spec dancecamera3d.md §4.7, itself
sklearn's ``MinMaxScaler`` with ``feature_range=(-1, 1)`` and clipping): per channel, over every
frame of the training data,

* ``range = max − min``, and a range below ``10·eps(float32)`` (≈ 1.19e−6) is replaced by 1;
* ``scale = 2 / range``, ``offset = −1 − min·scale`` (computed in float32);
* forward ``x′ = clip(x·scale + offset, −1, 1)`` — the clip applies to any data, so test values
  outside the training range saturate at ±1;
* inverse ``x = (clip(x′, −1, 1) − offset) / scale``.

Unlike the reference (spec §10.2), :meth:`~MinMaxNormalizer.transform` never modifies its input.
:class:`ZScoreNormalizer` is ``(x − mean) / std`` (a std below the same threshold is replaced by 1),
without clipping. Both accept numpy arrays or torch tensors of shape ``(..., C)`` and return the
same kind; the parameters are float32 and are restored bit for bit by :func:`load_normalizers`.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from choreocam.core.errors import ConfigError, FormatError
from choreocam.core.paths import PathLike, atomic_write_bytes, atomic_write_text

__all__ = [
    "SMALL_RANGE",
    "MinMaxNormalizer",
    "Normalizer",
    "ZScoreNormalizer",
    "load_normalizers",
    "normalizer_from_state",
    "save_normalizers",
]

#: Ranges (and standard deviations) below this are replaced by 1: ``10 · eps(float32)``.
SMALL_RANGE = float(10.0 * np.finfo(np.float32).eps)
_FORMAT = "choreocam-normalizers"
_VERSION = 1


def _as_numpy(x: Any, what: str) -> np.ndarray:
    if hasattr(x, "detach"):
        x = x.detach().cpu().numpy()
    a = np.asarray(x)
    if a.ndim < 1 or a.shape[-1] < 1:
        raise ConfigError(f"{what} must have shape (..., channels), got {a.shape}")
    if not np.issubdtype(a.dtype, np.number) or np.issubdtype(a.dtype, np.complexfloating):
        raise ConfigError(f"{what} must be real numbers, got dtype {a.dtype}")
    return a


def _params_like(x: Any, *params: np.ndarray) -> tuple[Any, ...]:
    """The parameters in the kind (numpy / torch), device and floating dtype of ``x``."""
    if hasattr(x, "detach"):
        import torch  # noqa: PLC0415 - only when given tensors

        dtype = x.dtype if x.is_floating_point() else torch.float32
        return tuple(torch.as_tensor(p, device=x.device).to(dtype) for p in params)
    dtype = x.dtype if np.issubdtype(np.asarray(x).dtype, np.floating) else np.float32
    return tuple(p.astype(dtype, copy=False) for p in params)


def _check_channels(x: Any, n: int, name: str) -> None:
    shape = tuple(x.shape)
    if len(shape) < 1 or shape[-1] != n:
        raise ConfigError(f"{name}: expected shape (..., {n}), got {shape}")


def _float(x: Any) -> Any:
    if hasattr(x, "detach"):
        import torch  # noqa: PLC0415

        return x if x.is_floating_point() else x.to(torch.float32)
    a = np.asarray(x)
    return a if np.issubdtype(a.dtype, np.floating) else a.astype(np.float32)


def _clip(x: Any, lo: float, hi: float) -> Any:
    if hasattr(x, "detach"):
        return x.clamp(lo, hi)
    return np.clip(x, lo, hi)


class MinMaxNormalizer:
    """Per-channel min–max scaling to [−1, 1] with clipping (module docstring).

    Args:
        data_min, data_max: (C,) per-channel minimum and maximum of the training data.

    Attributes:
        data_min, data_max, scale, offset: (C,) float32 arrays.
    """

    kind = "minmax"

    def __init__(self, data_min: Any, data_max: Any) -> None:
        lo = _as_numpy(data_min, "data_min").astype(np.float32).reshape(-1)
        hi = _as_numpy(data_max, "data_max").astype(np.float32).reshape(-1)
        if lo.shape != hi.shape:
            raise ConfigError(f"data_min and data_max must have the same shape, got {lo.shape} and {hi.shape}")
        if not (np.isfinite(lo).all() and np.isfinite(hi).all()):
            raise ConfigError("data_min and data_max must be finite")
        if (hi < lo).any():
            c = int(np.argmax(hi < lo))
            raise ConfigError(f"channel {c}: data_max {hi[c]} is below data_min {lo[c]}")
        self.data_min, self.data_max = lo, hi
        rng = hi - lo
        rng = np.where(rng < np.float32(SMALL_RANGE), np.float32(1.0), rng).astype(np.float32)
        self.scale = (np.float32(2.0) / rng).astype(np.float32)
        self.offset = (np.float32(-1.0) - lo * self.scale).astype(np.float32)

    @property
    def n_channels(self) -> int:
        return int(self.data_min.shape[0])

    @classmethod
    def fit(cls, x: Any) -> MinMaxNormalizer:
        """Fit on data of shape (..., C): the minimum and maximum of every channel over all leading axes."""
        a = _as_numpy(x, "training data").astype(np.float32, copy=False).reshape(-1, np.shape(x)[-1])
        if a.shape[0] == 0:
            raise ConfigError("cannot fit a normaliser on zero frames")
        if not np.isfinite(a).all():
            raise ConfigError("training data contains NaN or infinite values")
        return cls(a.min(axis=0), a.max(axis=0))

    def transform(self, x: Any) -> Any:
        """``clip(x·scale + offset, −1, 1)`` on (..., C); a new array or tensor of the input's kind."""
        _check_channels(x, self.n_channels, "MinMaxNormalizer.transform")
        x = _float(x)
        scale, offset = _params_like(x, self.scale, self.offset)
        return _clip(x * scale + offset, -1.0, 1.0)

    def inverse(self, x: Any) -> Any:
        """``(clip(x′, −1, 1) − offset) / scale`` on (..., C)."""
        _check_channels(x, self.n_channels, "MinMaxNormalizer.inverse")
        x = _float(x)
        scale, offset = _params_like(x, self.scale, self.offset)
        return (_clip(x, -1.0, 1.0) - offset) / scale

    def state(self) -> dict[str, np.ndarray]:
        """The parameters that restore this normaliser exactly: ``{"min", "max"}`` float32 (C,)."""
        return {"min": self.data_min.copy(), "max": self.data_max.copy()}

    def __eq__(self, other: object) -> bool:
        return isinstance(other, MinMaxNormalizer) and np.array_equal(self.data_min, other.data_min) and \
            np.array_equal(self.data_max, other.data_max)

    def __repr__(self) -> str:
        return f"MinMaxNormalizer(channels={self.n_channels})"


class ZScoreNormalizer:
    """Per-channel standardisation ``(x − mean) / std`` (a std below :data:`SMALL_RANGE` is replaced by 1).

    Args:
        mean, std: (C,) per-channel mean and (population) standard deviation of the training data.
    """

    kind = "zscore"

    def __init__(self, mean: Any, std: Any) -> None:
        m = _as_numpy(mean, "mean").astype(np.float32).reshape(-1)
        s = _as_numpy(std, "std").astype(np.float32).reshape(-1)
        if m.shape != s.shape:
            raise ConfigError(f"mean and std must have the same shape, got {m.shape} and {s.shape}")
        if not (np.isfinite(m).all() and np.isfinite(s).all()) or (s < 0).any():
            raise ConfigError("mean and std must be finite and std non-negative")
        self.mean, self.std = m, s
        self.divisor = np.where(s < np.float32(SMALL_RANGE), np.float32(1.0), s).astype(np.float32)

    @property
    def n_channels(self) -> int:
        return int(self.mean.shape[0])

    @classmethod
    def fit(cls, x: Any) -> ZScoreNormalizer:
        """Fit on (..., C): mean and standard deviation per channel (accumulated in float64)."""
        a = _as_numpy(x, "training data").reshape(-1, np.shape(x)[-1]).astype(np.float64)
        if a.shape[0] == 0:
            raise ConfigError("cannot fit a normaliser on zero frames")
        if not np.isfinite(a).all():
            raise ConfigError("training data contains NaN or infinite values")
        return cls(a.mean(axis=0), a.std(axis=0))

    def transform(self, x: Any) -> Any:
        _check_channels(x, self.n_channels, "ZScoreNormalizer.transform")
        x = _float(x)
        mean, div = _params_like(x, self.mean, self.divisor)
        return (x - mean) / div

    def inverse(self, x: Any) -> Any:
        _check_channels(x, self.n_channels, "ZScoreNormalizer.inverse")
        x = _float(x)
        mean, div = _params_like(x, self.mean, self.divisor)
        return x * div + mean

    def state(self) -> dict[str, np.ndarray]:
        return {"mean": self.mean.copy(), "std": self.std.copy()}

    def __eq__(self, other: object) -> bool:
        return isinstance(other, ZScoreNormalizer) and np.array_equal(self.mean, other.mean) and \
            np.array_equal(self.std, other.std)

    def __repr__(self) -> str:
        return f"ZScoreNormalizer(channels={self.n_channels})"


Normalizer = MinMaxNormalizer | ZScoreNormalizer
_KINDS: dict[str, tuple[type, tuple[str, str]]] = {
    "minmax": (MinMaxNormalizer, ("min", "max")),
    "zscore": (ZScoreNormalizer, ("mean", "std")),
}


def normalizer_from_state(kind: str, state: Mapping[str, Any]) -> Normalizer:
    """Rebuild a normaliser from its kind and :meth:`state` arrays.

    Raises:
        ConfigError: unknown kind or missing parameters.
    """
    if kind not in _KINDS:
        raise ConfigError(f"unknown normaliser kind {kind!r}; known: {', '.join(_KINDS)}")
    cls, names = _KINDS[kind]
    missing = [n for n in names if n not in state]
    if missing:
        raise ConfigError(f"{kind} normaliser state lacks {', '.join(missing)}")
    return cls(*(np.asarray(state[n]) for n in names))


def _check_names(normalizers: Mapping[str, Normalizer]) -> None:
    if not normalizers:
        raise ConfigError("no normalisers to save")
    for name, norm in normalizers.items():
        if not isinstance(name, str) or not name or "." in name:
            raise ConfigError(f"normaliser names must be non-empty strings without '.', got {name!r}")
        if not isinstance(norm, MinMaxNormalizer | ZScoreNormalizer):
            raise ConfigError(f"{name}: not a normaliser ({type(norm).__name__})")


def save_normalizers(normalizers: Mapping[str, Normalizer], path: PathLike) -> Path:
    """Save named normalisers atomically: ``.safetensors`` (tensors ``<name>.<param>``, kinds in the
    metadata) or ``.json`` (float32 values written as exact decimal floats). Nothing is pickled.

    Raises:
        ConfigError: bad names or objects, or an extension other than .safetensors / .json.
    """
    _check_names(normalizers)
    p = Path(path)
    if p.suffix == ".json":
        doc = {"format": _FORMAT, "version": _VERSION,
               "normalizers": {name: {"kind": n.kind, **{k: [float(v) for v in a.tolist()]
                                                       for k, a in n.state().items()}}
                               for name, n in normalizers.items()}}
        return atomic_write_text(p, json.dumps(doc, indent=1) + "\n")
    if p.suffix == ".safetensors":
        from safetensors.numpy import save  # noqa: PLC0415

        tensors = {f"{name}.{k}": np.ascontiguousarray(a) for name, n in normalizers.items()
                   for k, a in n.state().items()}
        meta = {"format": _FORMAT, "version": str(_VERSION),
                "kinds": json.dumps({name: n.kind for name, n in normalizers.items()})}
        return atomic_write_bytes(p, save(tensors, metadata=meta))
    raise ConfigError(f"{p}: normalisers are saved as .safetensors or .json, not {p.suffix or 'no extension'!r}")


def load_normalizers(path: PathLike) -> dict[str, Normalizer]:
    """Load what :func:`save_normalizers` wrote, exactly.

    Raises:
        FormatError: the file is not a normaliser file (names the file and what is wrong).
    """
    p = Path(path)
    if not p.is_file():
        raise FormatError(f"{p}: normaliser file does not exist")
    try:
        if p.suffix == ".json":
            doc = json.loads(p.read_text(encoding="utf-8"))
            if not isinstance(doc, dict) or doc.get("format") != _FORMAT:
                raise FormatError(f"{p}: not a choreocam normaliser file (format field missing)")
            return {name: normalizer_from_state(entry["kind"], {k: np.asarray(v, np.float32)
                                                                 for k, v in entry.items() if k != "kind"})
                    for name, entry in doc["normalizers"].items()}
        if p.suffix == ".safetensors":
            from safetensors import safe_open  # noqa: PLC0415

            with safe_open(str(p), framework="numpy") as fh:
                meta = fh.metadata() or {}
                if meta.get("format") != _FORMAT:
                    raise FormatError(f"{p}: not a choreocam normaliser file (metadata format missing)")
                kinds = json.loads(meta["kinds"])
                arrays = {k: fh.get_tensor(k) for k in fh.keys()}  # noqa: SIM118 - safe_open has no __iter__
            return {name: normalizer_from_state(kind, {k.split(".", 1)[1]: a for k, a in arrays.items()
                                                       if k.split(".", 1)[0] == name})
                    for name, kind in kinds.items()}
    except FormatError:
        raise
    except Exception as exc:  # noqa: BLE001 - json/safetensors raise many types (SafetensorError is a bare Exception)
        raise FormatError(f"{p}: unreadable normaliser file ({type(exc).__name__}: {exc})") from None
    raise FormatError(f"{p}: normalisers are read from .safetensors or .json files")
