"""Fixed-length training windows over sequences, as pure index functions (no data is touched).

A sequence of ``n`` frames holds windows starting at ``0, stride, 2·stride, …`` while
``start + length <= n``; a partial tail is dropped (DanceCamera3D, EDGE and Bailando all do this).
So there are ``max(0, (n − length) // stride + 1)`` windows. The protocols' settings are named
constants here so that the datasets do not hide magic numbers.
"""

from __future__ import annotations

import numbers
from collections.abc import Sequence

import numpy as np

from choreocam.core.errors import ConfigError

__all__ = [
    "DCM_TEST",
    "DCM_TRAIN",
    "EDGE_AISTPP",
    "ENCHANTDANCE_AISTPP",
    "WindowSpec",
    "n_windows",
    "window_index",
    "window_starts",
    "windows_from_counts",
]


def _check(value: object, name: str, *, minimum: int = 1) -> int:
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or int(value) < minimum:
        raise ConfigError(f"{name} must be an integer >= {minimum}, got {value!r}")
    return int(value)


class WindowSpec(tuple):
    """(length, stride) in frames, with the frame rate they are meant for: ``WindowSpec(150, 15, fps=30)``."""

    def __new__(cls, length: int, stride: int, *, fps: float) -> WindowSpec:
        _check(length, "window length")
        _check(stride, "window stride")
        obj = super().__new__(cls, (int(length), int(stride)))
        obj.fps = float(fps)
        return obj

    @property
    def length(self) -> int:
        return self[0]

    @property
    def stride(self) -> int:
        return self[1]


#: DanceCamera3D training windows: 150 frames (5 s) every 15 (0.5 s) at 30 fps (spec dancecamera3d.md §4.5).
DCM_TRAIN = WindowSpec(150, 15, fps=30.0)
#: DanceCamera3D "long" test windows: 150 frames every 75 (2.5 s) at 30 fps (spec §7.1).
DCM_TEST = WindowSpec(150, 75, fps=30.0)
#: EDGE on AIST++: 5-s windows every 0.5 s at 30 fps (spec dance.md §1.2).
EDGE_AISTPP = WindowSpec(150, 15, fps=30.0)
#: EnchantDance's AIST++ protocol: 240 frames every 40 at 60 fps (spec dance.md §1.5).
ENCHANTDANCE_AISTPP = WindowSpec(240, 40, fps=60.0)


def n_windows(n_frames: int, length: int, stride: int) -> int:
    """Number of full windows of ``length`` frames every ``stride`` frames in ``n_frames`` frames."""
    n = _check(n_frames, "n_frames", minimum=0)
    length, stride = _check(length, "window length"), _check(stride, "window stride")
    return max(0, (n - length) // stride + 1)


def window_starts(n_frames: int, length: int, stride: int) -> np.ndarray:
    """int64 start frames of the full windows (see the module docstring)."""
    return np.arange(n_windows(n_frames, length, stride), dtype=np.int64) * int(stride)


def window_index(lengths: Sequence[int] | np.ndarray, length: int, stride: int) -> tuple[np.ndarray, np.ndarray]:
    """For sequences of the given frame counts: (sequence index, start frame) of every window, in order.

    Sequences are taken in the given order and their windows by increasing start.
    """
    lens = [int(n) for n in np.asarray(lengths, dtype=np.int64).reshape(-1)]
    counts = np.array([n_windows(n, length, stride) for n in lens], dtype=np.int64)
    return windows_from_counts(counts, stride)


def windows_from_counts(counts: Sequence[int] | np.ndarray, stride: int) -> tuple[np.ndarray, np.ndarray]:
    """(sequence index, start frame) of every window when sequence ``i`` holds ``counts[i]`` windows.

    For datasets whose window counts are capped by something else than the length (the music, for example).
    """
    c = np.asarray(counts, dtype=np.int64).reshape(-1)
    if np.any(c < 0):
        raise ConfigError("window counts must be >= 0")
    seq = np.repeat(np.arange(len(c), dtype=np.int64), c)
    first = np.concatenate([[0], np.cumsum(c)[:-1]]).astype(np.int64) if len(c) else np.zeros(0, np.int64)
    starts = (np.arange(int(c.sum()), dtype=np.int64) - np.repeat(first, c)) * int(_check(stride, "window stride"))
    return seq, starts
