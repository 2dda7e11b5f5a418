"""Documented upper bounds on what choreocam computes, checked before any allocation (stdlib only).

They are set from what MMD and real songs need, far above both, and keep one number or one edited key frame from
asking for gigabytes:

* frame rates: at most :data:`MAX_FPS` (MMD plays at 30, AIST++ is 60, motion capture up to 240);
* VMD key frames and music offsets: at most :data:`MAX_VMD_FRAME` (10 hours at MMD's 30 fps); a key frame past
  it is refused where the motion is played;
* durations (songs read, seconds shown, timelines): at most :data:`MAX_SECONDS` (10 hours);
* a timeline's working memory: at most :data:`MEMORY_BUDGET_BYTES` (or half the machine's memory when less), so
  that a 10-hour dance on a 200-bone model is refused with a message instead of being killed by the kernel.
"""

from __future__ import annotations

import math
import numbers
import os

from choreocam.core.errors import ConfigError

__all__ = [
    "MAX_FPS",
    "MAX_SECONDS",
    "MAX_VMD_FRAME",
    "MEMORY_BUDGET_BYTES",
    "check_fps",
    "check_frame_offset",
    "check_memory",
    "check_seconds",
    "check_vmd_frame",
    "memory_budget",
]

#: Highest frame rate accepted anywhere (output of playback, music features, beats, rendering).
MAX_FPS = 240.0
#: Longest duration accepted anywhere, in seconds (10 hours).
MAX_SECONDS = 36000.0
#: Highest VMD key frame (and music offset) accepted for playback: 10 hours at 30 fps.
MAX_VMD_FRAME = int(MAX_SECONDS * 30)
#: Working memory one timeline may claim (8 GiB; less on a machine with less than 16 GiB).
MEMORY_BUDGET_BYTES = 8 << 30


def _number(value: object) -> bool:
    return not isinstance(value, bool) and isinstance(value, numbers.Real) and math.isfinite(float(value))


def check_fps(fps: object, *, name: str = "fps") -> float:
    """``fps`` as a float in (0, :data:`MAX_FPS`].

    Raises:
        ConfigError: not a finite number in that range.
    """
    if not _number(fps) or not 0 < float(fps) <= MAX_FPS:  # type: ignore[arg-type]
        raise ConfigError(f"{name} must be a frame rate in (0, {MAX_FPS:g}], got {fps!r}")
    return float(fps)  # type: ignore[arg-type]


def check_seconds(seconds: object, *, name: str = "duration", allow_zero: bool = False) -> float:
    """``seconds`` as a float in (0, :data:`MAX_SECONDS`] ([0, …] with ``allow_zero``).

    Raises:
        ConfigError: not a finite number in that range.
    """
    ok = _number(seconds) and (0 <= float(seconds) if allow_zero else 0 < float(seconds))  # type: ignore[arg-type]
    if not ok or float(seconds) > MAX_SECONDS:  # type: ignore[arg-type]
        low = "[0" if allow_zero else "(0"
        raise ConfigError(f"{name} must be in {low}, {MAX_SECONDS:g}] seconds (10 hours), got {seconds!r}")
    return float(seconds)  # type: ignore[arg-type]


def check_frame_offset(offset: object, *, name: str = "music offset") -> int:
    """A whole number of frames with ``|offset|`` ≤ :data:`MAX_VMD_FRAME`.

    Raises:
        ConfigError: not a whole number, or beyond 10 hours.
    """
    if not _number(offset) or float(offset) != int(offset):  # type: ignore[arg-type, call-overload]
        raise ConfigError(f"{name} must be a whole number of frames, got {offset!r}")
    if abs(int(offset)) > MAX_VMD_FRAME:  # type: ignore[call-overload]
        raise ConfigError(f"{name} must be at most {MAX_VMD_FRAME} frames (10 hours at 30 fps), got {offset!r}")
    return int(offset)  # type: ignore[call-overload]


def check_vmd_frame(frame: int, *, source: str) -> int:
    """Refuse a key frame past :data:`MAX_VMD_FRAME` (``source`` names the file or motion in the message)."""
    if int(frame) > MAX_VMD_FRAME:
        raise ConfigError(f"{source}: a key at frame {int(frame)} is past the last playable frame {MAX_VMD_FRAME} "
                          "(10 hours at 30 fps); is the file damaged or edited?")
    return int(frame)


def memory_budget() -> int:
    """Bytes one timeline may claim: :data:`MEMORY_BUDGET_BYTES`, or half the machine's memory when less."""
    try:
        total = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (ValueError, OSError, AttributeError):
        return MEMORY_BUDGET_BYTES
    return int(min(MEMORY_BUDGET_BYTES, total // 2))


def check_memory(n_bytes: float, *, what: str) -> None:
    """Refuse, before allocating, a computation whose working memory would pass :func:`memory_budget`.

    Args:
        n_bytes: the estimate.
        what: what is computed and for which input, e.g. ``"dance.vmd: playing 1080001 frames × 120 bones"``.

    Raises:
        ConfigError: over the budget (the message gives both sizes in GiB).
    """
    budget = memory_budget()
    if n_bytes > budget:
        raise ConfigError(f"{what} needs about {n_bytes / 2**30:.1f} GiB of memory, more than the "
                          f"{budget / 2**30:.1f} GiB allowed; use a shorter motion or a lower frame rate")
