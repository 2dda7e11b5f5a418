from __future__ import annotations

import numpy as np
import pytest

from choreocam.core.errors import ConfigError
from choreocam.data.windows import DCM_TEST, DCM_TRAIN, ENCHANTDANCE_AISTPP, n_windows, window_index, window_starts


def test_counts_follow_the_formula():
    assert n_windows(149, 150, 15) == 0
    assert n_windows(150, 150, 15) == 1
    assert n_windows(164, 150, 15) == 1 and n_windows(165, 150, 15) == 2
    assert n_windows(1051, *DCM_TRAIN) == (1051 - 150) // 15 + 1 == 61
    assert window_starts(300, *DCM_TEST).tolist() == [0, 75, 150]
    assert ENCHANTDANCE_AISTPP.length == 240 and ENCHANTDANCE_AISTPP.stride == 40 and ENCHANTDANCE_AISTPP.fps == 60


def test_every_window_fits_and_the_next_would_not(rng):
    for n in rng.integers(0, 2000, 50):
        s = window_starts(int(n), 150, 15)
        assert np.all(s + 150 <= n)
        assert (s[-1] + 15 + 150 > n) if s.size else n < 150


def test_window_index_over_sequences():
    seq, start = window_index([165, 10, 150], 150, 15)
    assert seq.tolist() == [0, 0, 2] and start.tolist() == [0, 15, 0]
    seq, start = window_index([], 150, 15)
    assert seq.size == 0 and start.size == 0


def test_bad_settings():
    with pytest.raises(ConfigError, match="window stride must be an integer >= 1"):
        n_windows(100, 10, 0)
    with pytest.raises(ConfigError, match="n_frames must be an integer >= 0"):
        n_windows(-1, 10, 1)


def test_windows_from_counts():
    from choreocam.data.windows import windows_from_counts

    seq, start = windows_from_counts([2, 0, 3], 15)
    assert seq.tolist() == [0, 0, 2, 2, 2] and start.tolist() == [0, 15, 0, 15, 30]
    with pytest.raises(ConfigError, match="window counts must be >= 0"):
        windows_from_counts([1, -1], 15)
