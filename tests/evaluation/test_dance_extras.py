"""Freezing score, jitter and mean joint speed: known answers and bad input."""

from __future__ import annotations

import numpy as np
import pytest

from choreocam.core.errors import ConfigError
from choreocam.evaluation.dance_extras import freezing_score, mean_joint_speed, motion_jitter
from choreocam.geometry.smpl import SMPL_REST_POSITIONS


def _glide(t: int, speed: float, fps: float = 60.0) -> np.ndarray:
    x = np.broadcast_to(SMPL_REST_POSITIONS, (t, 24, 3)).copy()
    x[..., 2] += (np.arange(t) / fps * speed)[:, None]
    return x


def test_mean_joint_speed_of_a_glide() -> None:
    np.testing.assert_allclose(mean_joint_speed(_glide(31, 0.8, 30.0), fps=30), 0.8, rtol=1e-12)


def test_freezing_score_still_moving_and_half() -> None:
    assert freezing_score(_glide(600, 0.0)) == 1.0
    assert freezing_score(_glide(600, 1.0)) == 0.0
    assert freezing_score(_glide(600, 0.05)) == 1.0  # below 0.1 m/s
    assert freezing_score(_glide(600, 0.05), speed_threshold=0.01) == 0.0
    x = _glide(601, 1.0)
    x[300:] = x[300]  # moves for 5 s, then stands for 5 s
    # 600 steps, 60-step windows every 30 steps: starts 0…540 (19 windows); frozen when the window mean < 0.1
    # m/s, i.e. the window starts at step >= 300 - 6 → starts 300…540 = 9 windows
    assert freezing_score(x) == pytest.approx(9 / 19)
    assert freezing_score(_glide(10, 0.0)) == 1.0  # shorter than one window: one window


def test_jitter_known_answers(rng: np.random.Generator) -> None:
    assert motion_jitter(_glide(50, 1.0)) == pytest.approx(0.0, abs=1e-6)  # constant velocity
    t = np.arange(40.0) / 30.0
    x = np.zeros((40, 24, 3))
    x[..., 0] = (t**3)[:, None]  # jerk = 6 m/s³ everywhere
    assert motion_jitter(x, fps=30) == pytest.approx(6.0, rel=1e-6)
    noisy = _glide(200, 1.0) + rng.normal(scale=0.001, size=(200, 24, 3))
    assert motion_jitter(noisy) > 100 * motion_jitter(_glide(200, 1.0) + 1e-9)


@pytest.mark.parametrize(
    ("call", "message"),
    [
        (lambda: motion_jitter(np.zeros((3, 24, 3))), "at least 4 frames"),
        (lambda: motion_jitter(np.zeros((10, 24, 3)), fps=0), "fps"),
        (lambda: freezing_score(np.zeros((1, 24, 3))), "at least 2 frames"),
        (lambda: freezing_score(np.zeros((10, 24, 3)), window_s=0), "window_s"),
        (lambda: freezing_score(np.zeros((10, 24, 3)), hop_s=-1), "hop_s"),
        (lambda: freezing_score(np.zeros((10, 24, 3)), speed_threshold=float("nan")), "speed_threshold"),
        (lambda: mean_joint_speed(np.zeros((10, 24))), "joints: expected shape"),
        (lambda: mean_joint_speed(np.full((10, 24, 3), np.nan)), "NaN"),
    ],
)
def test_bad_input_is_rejected(call, message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        call()
