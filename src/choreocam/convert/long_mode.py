"""The "long" generation mode of DanceCamera3D as pure index and weight functions (spec dancecamera3d.md §7.1, §5.5).

A song longer than one model window is generated as a batch of overlapping windows of ``length``
frames (150 = 5 s at 30 fps) every ``hop`` frames (75). During sampling, after every update the
frames that a window shares with earlier windows are overwritten by the earlier window's values
(EDGE-style in-painting, :func:`inpaint_sources` / :func:`overlap_mask`), and the guidance
weights ramp from their start value over the first half of the steps (:func:`guidance_ramp`).
The final window outputs are reassembled with a linear cross-fade (:func:`crossfade_weights`,
:func:`blend_windows`).

**The whole song is covered** (the reference drops the tail after the last full window). Windows
start at 0, hop, 2·hop, … while they fit; if the last of them ends before the song does, one more
window is placed **aligned to the end** (start = n_frames − length). It overlaps its predecessor
by more than the regular ``length − hop`` frames (so its seam is at least as smooth as the others)
and, when ``hop ≤ length / 2``, also reaches into the window before that: a few frames are then
covered by three windows. Both mechanisms are written for any such layout:

* in-painting: every frame is owned by the **earliest** window that contains it, and all later
  windows copy it from there. For the regular layout this is exactly the reference: the first
  ``length − hop`` frames of window i + 1 are the last ones of window i. The end window copies
  everything but its last r = n_frames − (end of the previous window) frames.
* cross-fade: window i's weight ramps linearly from 0 to 1 over its overlap with window i − 1 and
  from 1 to 0 over its overlap with window i + 1 (``linspace`` as in the reference, the smaller of
  the two where they meet), and the weights of all windows covering a frame are normalised to sum
  to 1. In the regular layout the two ramps already sum to one, so the weights are the reference's.

Alternatives not taken: padding the song to the next regular window (the model would see made-up
dance and music on the padded frames) and moving the last regular window to the end (its overlap
with the one before could shrink to a single frame, a hard seam).

A song shorter than one window gets the single window ``[0]``; it runs past the end, the caller
pads the conditions to ``length`` frames and :func:`blend_windows` keeps the first ``n_frames``.
"""

from __future__ import annotations

import numbers

import numpy as np

from choreocam.core.errors import ConfigError

__all__ = [
    "HOP",
    "LENGTH",
    "RAMP_FRACTION",
    "blend_windows",
    "crossfade_weights",
    "guidance_ramp",
    "inpaint_sources",
    "long_windows",
    "overlap_mask",
]

#: Window length and hop of the reference's long mode, in frames at 30 fps (spec §7.1).
LENGTH = 150
HOP = 75
#: The guidance weights reach their full value after this fraction of the steps (spec §5.5).
RAMP_FRACTION = 0.5


def _int(value: object, name: str, *, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or int(value) < minimum:
        raise ConfigError(f"{name} must be an integer >= {minimum}, got {value!r}")
    return int(value)


def _starts(starts: object, length: int) -> np.ndarray:
    """Validated window starts: 0 first, strictly increasing, no gap between consecutive windows."""
    s = np.asarray(starts)
    if s.ndim != 1 or s.size == 0 or not np.issubdtype(s.dtype, np.integer):
        raise ConfigError(f"starts must be a non-empty 1-D integer array, got {s.dtype} {s.shape}")
    s = s.astype(np.int64)
    if s[0] != 0:
        raise ConfigError(f"starts must begin at frame 0, got {int(s[0])}")
    steps = np.diff(s)
    if np.any(steps <= 0) or np.any(steps > length):
        raise ConfigError(
            f"starts must increase by 1 to length={length} frames (no gaps between windows), got {s.tolist()}"
        )
    return s


def long_windows(n_frames: int, *, length: int = LENGTH, hop: int = HOP) -> np.ndarray:
    """Start frames of the long-mode windows covering all ``n_frames`` frames (module docstring).

    Args:
        n_frames: frames of the song (≥ 1).
        length: window length (≥ 1).
        hop: distance between regular windows, 1 ≤ hop ≤ length.

    Returns:
        (W,) int64 starts: 0, hop, 2·hop, … while start + length ≤ n_frames, then n_frames − length
        if the regular windows end early. ``[0]`` if n_frames ≤ length.

    Example:
        ``long_windows(900)`` → [0, 75, …, 750] (11 windows, as the reference);
        ``long_windows(1000)`` → [0, 75, …, 825, 850] (the last one aligned to the end).
    """
    n = _int(n_frames, "n_frames", minimum=1)
    length = _int(length, "length", minimum=1)
    hop = _int(hop, "hop", minimum=1)
    if hop > length:
        raise ConfigError(f"hop must be <= length={length} (windows must overlap or touch), got {hop}")
    if n <= length:
        return np.zeros(1, np.int64)
    starts = np.arange(0, n - length + 1, hop, dtype=np.int64)
    if starts[-1] + length < n:
        starts = np.append(starts, n - length)
    return starts


def inpaint_sources(starts: object, *, length: int = LENGTH) -> tuple[np.ndarray, np.ndarray]:
    """Gather indices of the overlap in-painting: every frame from the earliest window that has it.

    With windows stacked as ``x`` of shape (W, length, C), ``x[win, frame]`` (numpy or torch
    advanced indexing) is ``x`` with every shared frame replaced by its owner's value; frames a
    window owns map to themselves.

    Args:
        starts: (W,) window starts (e.g. :func:`long_windows`).
        length: window length.

    Returns:
        ``(win, frame)``: two (W, length) int64 arrays.
    """
    length = _int(length, "length", minimum=1)
    s = _starts(starts, length)
    g = s[:, None] + np.arange(length)[None, :]  # global frame of every window frame
    owner = np.searchsorted(s + length, g, side="right")  # first window whose end lies past g
    return owner, g - s[owner]


def overlap_mask(starts: object, *, length: int = LENGTH) -> np.ndarray:
    """(W, length) bool: True on the frames that in-painting overwrites (owned by an earlier window).

    In the regular layout: the first ``length − hop`` frames of every window but the first.
    """
    win, _ = inpaint_sources(starts, length=length)
    return win != np.arange(len(win))[:, None]


def crossfade_weights(starts: object, n_frames: int, *, length: int = LENGTH) -> np.ndarray:
    """(W, length) linear cross-fade weights; over every frame < n_frames the covering windows' weights sum to 1.

    Window i ramps ``linspace(0, 1, o_in)`` over its first o_in = s_{i−1} + length − s_i frames
    and ``linspace(1, 0, o_out)`` over its last o_out = s_i + length − s_{i+1} frames (the first
    window has no ramp in, the last none out), taking the smaller where they meet; the ramps are
    then normalised per frame (module docstring). Frames at or past ``n_frames`` get weight 0.

    Args:
        starts: (W,) window starts.
        n_frames: frames of the song; the windows must cover them all.
        length: window length.
    """
    length = _int(length, "length", minimum=1)
    s = _starts(starts, length)
    n = _int(n_frames, "n_frames", minimum=1)
    if s[-1] + length < n or s[-1] >= n:
        raise ConfigError(
            f"windows starting at {s.tolist()} with length {length} must end at or after the last "
            f"frame of n_frames={n}, and every window must start inside it"
        )
    w = np.ones((len(s), length))
    for i in range(1, len(s)):  # a loop over windows
        o = int(s[i - 1] + length - s[i])
        if o > 0:
            w[i, :o] = np.minimum(w[i, :o], np.linspace(0.0, 1.0, o))
            w[i - 1, length - o :] = np.minimum(w[i - 1, length - o :], np.linspace(1.0, 0.0, o))
    g = s[:, None] + np.arange(length)[None, :]
    w[g >= n] = 0.0
    total = np.zeros(max(n, int(s[-1]) + length))
    np.add.at(total, g, w)
    covered = g < n
    w[covered] /= total[g[covered]]
    return w


def blend_windows(window_outputs: object, starts: object, n_frames: int) -> np.ndarray:
    """Reassemble a whole sequence from overlapping windows with the linear cross-fade.

    Args:
        window_outputs: (W, length, ...) per-window values (camera channels, blended linearly —
            Euler angles included, as the reference does).
        starts: (W,) window starts.
        n_frames: frames of the result.

    Returns:
        (n_frames, ...) float64: Σ_i weight_i · window_i at every frame.
    """
    x = np.asarray(window_outputs, dtype=np.float64)
    s = np.asarray(starts)
    if x.ndim < 2 or s.ndim != 1 or len(x) != len(s):
        raise ConfigError(
            f"window_outputs must have shape (W, length, ...) with W = len(starts) = {s.size}, got {x.shape}"
        )
    length = x.shape[1]
    w = crossfade_weights(s, n_frames, length=length)
    s = s.astype(np.int64)
    out = np.zeros((max(int(n_frames), int(s[-1]) + length), *x.shape[2:]))
    weighted = x * w.reshape(*w.shape, *([1] * (x.ndim - 2)))
    for i, start in enumerate(s.tolist()):  # a loop over windows
        out[start : start + length] += weighted[i]
    return out[: int(n_frames)]


def guidance_ramp(
    step_index: object, n_steps: int, gw_start: float, gw_end: float, *, ramp_fraction: float = RAMP_FRACTION
) -> np.ndarray | float:
    """Guidance weight at sampling step k of the long mode: a linear ramp over the first half of the steps.

    w(k) = gw_start + (gw_end − gw_start)·min(1, k / (ramp_fraction·(n_steps − 1))). With
    gw_start = 0 and ramp_fraction = ½ this is the reference's w(k) = min(2·gw·k/(n_steps − 1), gw):
    0 at the first (noisiest) step, full weight from k = 25 of 50 on (spec §5.5). Apply it to gw1
    and gw2 separately. A single step (n_steps = 1) gets ``gw_end``.

    Args:
        step_index: k, 0-based in sampling order (int or integer array), 0 ≤ k < n_steps.
        n_steps: number of sampling steps (≥ 1).
        gw_start: weight at k = 0.
        gw_end: weight once the ramp is over.
        ramp_fraction: share of the (n_steps − 1) step intervals the ramp takes, in (0, 1].

    Returns:
        float for a scalar ``step_index``, else a float64 array of its shape.
    """
    n = _int(n_steps, "n_steps", minimum=1)
    for value, name in ((gw_start, "gw_start"), (gw_end, "gw_end")):
        if isinstance(value, bool) or not isinstance(value, numbers.Real) or not np.isfinite(value):
            raise ConfigError(f"{name} must be a finite real number, got {value!r}")
    if isinstance(ramp_fraction, bool) or not isinstance(ramp_fraction, numbers.Real) or not 0 < ramp_fraction <= 1:
        raise ConfigError(f"ramp_fraction must be in (0, 1], got {ramp_fraction!r}")
    k = np.asarray(step_index)
    if not np.issubdtype(k.dtype, np.integer) or k.dtype == np.bool_ or np.any(k < 0) or np.any(k >= n):
        raise ConfigError(f"step_index must be integer(s) in [0, {n}), got {step_index!r}")
    if n == 1:
        t = np.ones(k.shape)
    else:
        t = np.minimum(1.0, k / (ramp_fraction * (n - 1)))
    w = gw_start + (gw_end - gw_start) * t
    return float(w) if w.ndim == 0 else w
