"""Beat Align Score and motion beats: spec dance.md §7.8 vectors, known answers, options, bad input."""

from __future__ import annotations

import numpy as np
import pytest

from choreocam.core.errors import ConfigError
from choreocam.evaluation.beat_align import beat_align_score, motion_beats, motion_speed_envelope
from tests.evaluation.test_motion_features import spec_motion

SPEC_MUSIC_BEATS = [10, 40, 70, 100, 130, 160, 190, 220]


def bouncing(t: int = 600, period: int = 40) -> np.ndarray:
    """All joints swing along x as (1 − cos): the speed has one clear minimum every half period."""
    frames = np.arange(t, dtype=np.float64)
    x = 0.2 * (1 - np.cos(2 * np.pi * (frames + 0.37) / period))
    joints = np.zeros((t, 24, 3))
    joints[..., 0] = x[:, None]
    joints[..., 1] = np.linspace(0.0, 1.0, 24)[None]
    return joints


def test_spec_test_vectors_bailando() -> None:
    x = spec_motion()
    np.testing.assert_array_equal(motion_beats(x), [15, 75, 105, 135, 165, 194, 225])
    assert beat_align_score(x, SPEC_MUSIC_BEATS) == pytest.approx(0.238403, rel=1e-5)


def test_spec_test_vectors_fact() -> None:
    x = spec_motion()
    np.testing.assert_array_equal(motion_beats(x, detector="fact"), [15, 46, 75, 106, 165, 196, 225])
    assert beat_align_score(x, SPEC_MUSIC_BEATS, direction="dance_to_music") == pytest.approx(0.200488, rel=1e-5)


def test_bas_is_one_when_beats_coincide() -> None:
    x = bouncing()
    for direction, detector in (("music_to_dance", "bailando"), ("dance_to_music", "fact")):
        beats = motion_beats(x, detector=detector)
        assert len(beats) >= 20
        assert beat_align_score(x, beats, direction=direction) == pytest.approx(1.0)


def test_bas_gaussian_of_the_offset() -> None:
    x = bouncing()
    beats = motion_beats(x)
    assert np.all(np.diff(beats) >= 19)  # isolated minima, 20 frames apart
    for k in (1, 2, 4):
        shifted = beats[1:-1] + k
        assert beat_align_score(x, shifted) == pytest.approx(np.exp(-(k**2) / 18.0), rel=1e-12)
        assert beat_align_score(x, shifted, sigma=2.0) == pytest.approx(np.exp(-(k**2) / 8.0), rel=1e-12)


def test_fps_rescales_the_frame_windows() -> None:
    x = bouncing()
    beats = motion_beats(x)
    # the same offset in frames counts half as much time at 120 fps: σ = 6 frames there
    assert beat_align_score(x, beats[1:-1] + 3, fps=120) == pytest.approx(np.exp(-9 / 72.0), rel=1e-12)


def test_music_beats_after_the_motion_are_dropped_in_bailando() -> None:
    x = bouncing(200)
    beats = motion_beats(x)
    with_late = np.concatenate([beats, [199, 500]])
    assert beat_align_score(x, with_late) == pytest.approx(beat_align_score(x, beats))
    fact = motion_beats(x, detector="fact")
    assert beat_align_score(x, np.concatenate([fact, [500]]), direction="dance_to_music") == pytest.approx(1.0)


def test_fact_scores_zero_without_motion_beats_and_bailando_refuses() -> None:
    t = np.arange(100.0)
    x = np.zeros((100, 24, 3))
    x[..., 2] = (0.001 * t**2)[:, None]  # accelerating: the speed only grows
    assert len(motion_beats(x, detector="fact")) == 0
    assert beat_align_score(x, [10, 20], direction="dance_to_music") == 0.0
    with pytest.raises(ConfigError, match="no kinematic beat"):
        beat_align_score(x, [10, 20])


def test_flat_bailando_layout_and_skip_frames() -> None:
    x = bouncing()
    beats = motion_beats(x)
    assert beat_align_score(x.reshape(len(x), 72), beats + 2) == pytest.approx(beat_align_score(x, beats + 2))
    late = beats[beats >= 120]
    noisy = np.concatenate([np.maximum(beats[beats < 120] - 9, 0), late])
    assert beat_align_score(x, noisy, skip_frames=120) == pytest.approx(1.0)
    assert beat_align_score(x, noisy) < 1.0
    env = motion_speed_envelope(x)
    assert env.shape == (599,) and motion_speed_envelope(x, detector="fact").shape == (600,)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"music_beats": np.array([True, False])}, "boolean mask"),
        ({"music_beats": [-1, 4]}, "non-negative integer"),
        ({"music_beats": [1.5]}, "non-negative integer"),
        ({"music_beats": [1000]}, "no music beat inside"),
        ({"direction": "both"}, "direction"),
        ({"sigma": 0}, "sigma"),
        ({"fps": -30}, "fps"),
        ({"skip_frames": -1}, "skip_frames"),
        ({"joints": np.zeros((2, 24, 3))}, "at least 3 frames"),
        ({"joints": np.zeros((10, 25))}, "joints: expected shape"),
    ],
)
def test_bad_input_is_rejected(kwargs: dict, message: str) -> None:
    args = {"joints": bouncing(), "music_beats": [10, 30]} | kwargs
    with pytest.raises(ConfigError, match=message):
        beat_align_score(args.pop("joints"), args.pop("music_beats"), **args)


def test_motion_beats_rejects_unknown_detector() -> None:
    with pytest.raises(ConfigError, match="detector"):
        motion_beats(bouncing(), detector="librosa")  # type: ignore[arg-type]
