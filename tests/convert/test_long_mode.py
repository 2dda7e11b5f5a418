"""Known answers for the long-mode window schedule: coverage, in-painting sources, cross-fade, guidance ramp."""

from __future__ import annotations

import numpy as np
import pytest

from choreocam.convert.long_mode import (
    blend_windows,
    crossfade_weights,
    guidance_ramp,
    inpaint_sources,
    long_windows,
    overlap_mask,
)
from choreocam.core.errors import ConfigError

LENGTHS = [1, 10, 149, 150, 151, 200, 224, 225, 226, 299, 300, 301, 320, 374, 375, 376, 900, 1000, 5400, 5401]


def coverage(starts, n, length=150):
    count = np.zeros(max(n, int(starts[-1]) + length), int)
    for s in starts:
        count[s : s + length] += 1
    return count[:n]


def test_windows_reference_layout():
    # 900 frames: exactly the reference's 11 windows, nothing added
    np.testing.assert_array_equal(long_windows(900), np.arange(11) * 75)
    np.testing.assert_array_equal(long_windows(300), [0, 75, 150])
    # the reference stops at 825 for 1000 frames (ends at 975): one window more, aligned to the end
    np.testing.assert_array_equal(long_windows(1000), [*range(0, 826, 75), 850])
    assert long_windows(150).tolist() == [0]
    assert long_windows(151).tolist() == [0, 1]
    assert long_windows(40).tolist() == [0]  # shorter than a window: one (padded) window
    assert long_windows(100, length=20, hop=20).tolist() == [0, 20, 40, 60, 80]


@pytest.mark.parametrize("n", LENGTHS)
def test_windows_cover_every_frame(n):
    s = long_windows(n)
    assert s[0] == 0 and np.all(np.diff(s) > 0) and np.all(np.diff(s) <= 75)
    assert s[-1] + 150 >= n and (n <= 150 or s[-1] + 150 == n)  # the last window ends with the song
    c = coverage(s, n)
    assert c.min() >= 1 and c.max() <= 3
    regular = np.arange(0, max(n - 150, 0) + 1, 75)
    np.testing.assert_array_equal(s[: len(regular)], regular)  # the reference's windows come first


@pytest.mark.parametrize("n", LENGTHS)
def test_crossfade_weights_sum_to_one(n):
    s = long_windows(n)
    w = crossfade_weights(s, n)
    assert w.shape == (len(s), 150) and np.all(w >= 0) and np.all(w <= 1)
    total = np.zeros(max(n, int(s[-1]) + 150))
    for i, start in enumerate(s):
        total[start : start + 150] += w[i]
    np.testing.assert_allclose(total[:n], 1.0, atol=1e-12)
    assert np.all(total[n:] == 0)


def test_crossfade_is_the_reference_in_the_regular_layout():
    s = long_windows(900)
    w = crossfade_weights(s, 900)
    fade_out = np.concatenate([np.ones(75), np.linspace(1, 0, 75)])
    fade_in = np.concatenate([np.linspace(0, 1, 75), np.ones(75)])
    np.testing.assert_allclose(w[0], fade_out, atol=1e-15)
    np.testing.assert_allclose(w[-1], fade_in, atol=1e-15)
    np.testing.assert_allclose(w[1:-1], np.broadcast_to(fade_in * fade_out, (9, 150)), atol=1e-15)


def test_crossfade_end_window_is_continuous():
    """With the end-aligned window every window enters and leaves with weight 0 (except at the song's ends)."""
    n = 1000
    s = long_windows(n)
    w = crossfade_weights(s, n)
    assert np.all(w[1:, 0] == 0) and np.all(w[:-1, -1] == 0)
    assert w[0, 0] == 1 and w[-1, -1] == 1
    np.testing.assert_allclose(w[-1, :125], np.minimum(1, w[-1, :125]))  # ramps over its 125 shared frames
    assert np.all(np.diff(w[-1, :125]) >= 0)


@pytest.mark.parametrize("n", [1, 100, 150, 300, 320, 1000, 5400])
def test_blend_of_identical_windows_returns_the_signal(rng, n):
    signal = rng.normal(size=(max(n, 150), 8))
    s = long_windows(n)
    windows = np.stack([signal[a : a + 150] for a in s])
    out = blend_windows(windows, s, n)
    assert out.shape == (n, 8)
    np.testing.assert_allclose(out, signal[:n], atol=1e-12)


def test_blend_cross_fades_linearly():
    s = long_windows(300)
    windows = np.stack([np.full(150, float(i)) for i in range(3)])
    out = blend_windows(windows, s, 300)
    np.testing.assert_allclose(out[:75], 0.0)
    np.testing.assert_allclose(out[75:150], np.linspace(0, 1, 75))
    np.testing.assert_allclose(out[150:225], np.linspace(1, 2, 75))
    np.testing.assert_allclose(out[225:], 2.0)


def test_inpaint_sources_regular_layout():
    s = long_windows(900)
    win, frame = inpaint_sources(s)
    mask = overlap_mask(s)
    assert not mask[0].any()
    np.testing.assert_array_equal(mask[1:], np.broadcast_to(np.arange(150) < 75, (10, 150)))
    # the reference: x[1:, :75] = x[:-1, 75:]
    x = np.random.default_rng(0).normal(size=(11, 150, 8))
    ref = x.copy()
    ref[1:, :75] = x[:-1, 75:]
    np.testing.assert_array_equal(x[win, frame], ref)
    assert np.all(frame[~mask] == np.broadcast_to(np.arange(150), (11, 150))[~mask])


@pytest.mark.parametrize("n", [151, 226, 320, 1000, 5401])
def test_inpaint_makes_every_frame_agree(rng, n):
    """After in-painting, all windows hold the same value at every shared frame (the earliest window's)."""
    s = long_windows(n)
    win, frame = inpaint_sources(s)
    x = rng.normal(size=(len(s), 150, 3))[win, frame]
    seen: dict[int, np.ndarray] = {}
    for i, start in enumerate(s):
        for j in range(150):
            g = int(start) + j
            if g in seen:
                np.testing.assert_array_equal(x[i, j], seen[g])
            else:
                seen[g] = x[i, j]
                assert win[i, j] == i  # a frame is owned by the first window that has it
    assert np.all(win <= np.arange(len(s))[:, None])
    # the end window keeps exactly the frames after the previous window's end free
    free = int((~overlap_mask(s)[-1]).sum())
    assert free == n - (s[-2] + 150)


def test_guidance_ramp_reference():
    k = np.arange(50)
    for gw in (1.75, 1.0):
        ref = np.minimum(2 * gw * k / 49, gw)
        np.testing.assert_allclose(guidance_ramp(k, 50, 0.0, gw), ref, rtol=1e-14)
    assert guidance_ramp(0, 50, 0.0, 1.75) == 0.0
    assert guidance_ramp(24, 50, 0.0, 1.75) < 1.75
    assert guidance_ramp(25, 50, 0.0, 1.75) == 1.75
    assert isinstance(guidance_ramp(3, 50, 0.0, 1.0), float)
    assert guidance_ramp(0, 1, 0.0, 2.0) == 2.0
    np.testing.assert_allclose(guidance_ramp(np.arange(5), 5, 1.0, 3.0), [1.0, 2.0, 3.0, 3.0, 3.0])
    np.testing.assert_allclose(guidance_ramp(np.arange(5), 5, 0.0, 1.0, ramp_fraction=1.0), [0, 0.25, 0.5, 0.75, 1])


def test_bad_inputs():
    with pytest.raises(ConfigError, match="n_frames must be an integer >= 1"):
        long_windows(0)
    with pytest.raises(ConfigError, match="hop must be <= length=150"):
        long_windows(500, hop=151)
    with pytest.raises(ConfigError, match="hop must be an integer >= 1"):
        long_windows(500, hop=0)
    with pytest.raises(ConfigError, match="starts must begin at frame 0"):
        crossfade_weights([5, 80], 230)
    with pytest.raises(ConfigError, match="no gaps between windows"):
        crossfade_weights([0, 151], 301)
    with pytest.raises(ConfigError, match="must end at or after the last frame"):
        crossfade_weights([0, 75], 300)
    with pytest.raises(ConfigError, match="non-empty 1-D integer array"):
        inpaint_sources([0.0, 75.0])
    with pytest.raises(
        ConfigError, match=r"window_outputs must have shape .* = len\(starts\) = 2"
    ):
        blend_windows(np.zeros((3, 150)), [0, 75], 225)
    with pytest.raises(ConfigError, match=r"step_index must be integer\(s\) in \[0, 50\)"):
        guidance_ramp(50, 50, 0.0, 1.0)
    with pytest.raises(ConfigError, match="step_index"):
        guidance_ramp(1.5, 50, 0.0, 1.0)
    with pytest.raises(ConfigError, match="gw_end must be a finite real number"):
        guidance_ramp(1, 50, 0.0, float("nan"))
    with pytest.raises(ConfigError, match=r"ramp_fraction must be in \(0, 1\]"):
        guidance_ramp(1, 50, 0.0, 1.0, ramp_fraction=0.0)
