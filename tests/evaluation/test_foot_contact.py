"""PFC and foot skating: spec dance.md §7.8 vector, still and sliding bodies, options, bad input."""

from __future__ import annotations

import numpy as np
import pytest

from choreocam.core.errors import ConfigError
from choreocam.evaluation.foot_contact import foot_skating_ratio, pfc_dataset_score, physical_foot_contact
from choreocam.geometry.smpl import SMPL_REST_POSITIONS, Y_UP_TO_Z_UP
from tests.evaluation.test_motion_features import spec_motion


def to_z_up(x: np.ndarray) -> np.ndarray:
    """(x, y, z) y-up → (x, −z, y) z-up (spec §7.8)."""
    return np.stack([x[..., 0], -x[..., 2], x[..., 1]], axis=-1)


def test_spec_test_vector() -> None:
    z = to_z_up(spec_motion())[::2]
    assert z.shape == (120, 24, 3)
    assert 1e4 * physical_foot_contact(z) == pytest.approx(0.322526, rel=1e-5)
    assert pfc_dataset_score([z]) == pytest.approx(0.322526, rel=1e-5)
    np.testing.assert_allclose(to_z_up(SMPL_REST_POSITIONS), SMPL_REST_POSITIONS @ Y_UP_TO_Z_UP.T, atol=1e-15)


def test_still_body_scores_zero() -> None:
    still = np.broadcast_to(to_z_up(SMPL_REST_POSITIONS), (90, 24, 3))
    assert physical_foot_contact(still) == 0.0
    assert pfc_dataset_score([still, still]) == 0.0
    t = np.arange(90.0)[:, None, None]
    assert physical_foot_contact(still + t * [0.01, 0.02, 0.0]) == 0.0  # constant velocity: no acceleration


def test_known_answer_accelerating_root_with_sliding_feet() -> None:
    k = np.arange(60.0)
    x = np.broadcast_to(to_z_up(SMPL_REST_POSITIONS), (60, 24, 3)).copy()
    x[:, 0, 0] += 0.001 * k**2  # constant root acceleration → normalised ā = 1 every frame
    x[:, [7, 8, 10, 11], 1] += 0.03 * k[:, None]  # every foot joint slides 3 cm per frame
    assert physical_foot_contact(x) == pytest.approx(0.03**2, rel=1e-9)
    x[:, 10, 1] = x[0, 10, 1]  # the left toe is planted: the left foot's slower joint stands still
    assert physical_foot_contact(x) == pytest.approx(0.0, abs=1e-15)


def test_downward_root_acceleration_is_clamped() -> None:
    k = np.arange(40.0)
    x = np.broadcast_to(to_z_up(SMPL_REST_POSITIONS), (40, 24, 3)).copy()
    x[:, 0, 2] -= 0.001 * k**2  # falling: up-acceleration negative → clamped to 0
    x[:, [7, 8, 10, 11], 0] += 0.02 * k[:, None]
    assert physical_foot_contact(x) == 0.0
    x[:, 0, 2] = 0.001 * k**2  # rising instead: counts
    assert physical_foot_contact(x) == pytest.approx(0.02**2)


def test_up_axis_option_matches_rotated_data() -> None:
    y_up = spec_motion()[::2]
    assert physical_foot_contact(y_up, up="y") == pytest.approx(physical_foot_contact(to_z_up(y_up)), rel=1e-12)


def test_dataset_score_accepts_terms_and_sequences() -> None:
    z = to_z_up(spec_motion())[::2]
    term = physical_foot_contact(z)
    assert pfc_dataset_score([term, 0.0, z]) == pytest.approx(1e4 * 2 * term / 3)
    with pytest.raises(ConfigError, match="at least one"):
        pfc_dataset_score([])
    with pytest.raises(ConfigError, match="single"):
        pfc_dataset_score(z)
    with pytest.raises(ConfigError, match=r"sequences\[1\]"):
        pfc_dataset_score([term, -1.0])
    with pytest.raises(ConfigError, match=r"sequences\[0\]: joints"):
        pfc_dataset_score([np.zeros((2, 24, 3))])


def _walk(t: int = 61, *, speed: float = 1.0, lift: float = 0.0) -> np.ndarray:
    """Rest pose on the floor (feet at y ≈ 0) gliding along x at ``speed`` m/s (60 fps), feet raised by ``lift``."""
    body = SMPL_REST_POSITIONS - [0.0, SMPL_REST_POSITIONS[:, 1].min(), 0.0]
    x = np.broadcast_to(body, (t, 24, 3)).copy()
    x[..., 0] += (np.arange(t) / 60.0 * speed)[:, None]
    x[:, [7, 8, 10, 11], 1] += lift
    return x


def test_foot_skating_ratio() -> None:
    assert foot_skating_ratio(_walk(speed=0.0)) == 0.0  # planted
    assert foot_skating_ratio(_walk(speed=1.0)) == 1.0  # gliding on the floor
    assert foot_skating_ratio(_walk(speed=0.3)) == 0.0  # below 0.5 m/s
    assert foot_skating_ratio(_walk(speed=0.3), speed_threshold=0.2) == 1.0
    half = _walk(speed=1.0)
    half[30:] = half[30]  # glides for 30 steps, then stands
    assert foot_skating_ratio(half) == pytest.approx(0.5)
    lifted = _walk(speed=1.0)
    lifted[:, [7, 8, 10, 11], 1] += 0.2
    assert foot_skating_ratio(lifted, floor=0.0) == 0.0  # in the air: moving feet do not skate
    z_up = to_z_up(_walk(speed=1.0))
    assert foot_skating_ratio(z_up, up="z") == 1.0


@pytest.mark.parametrize(
    ("call", "message"),
    [
        (lambda: physical_foot_contact(np.zeros((2, 24, 3))), "at least 3 frames"),
        (lambda: physical_foot_contact(np.zeros((5, 24))), "joints: expected shape"),
        (lambda: physical_foot_contact(np.zeros((5, 24, 3)), up="w"), "up"),
        (lambda: physical_foot_contact(np.zeros((5, 24, 3)), fps=0), "fps"),
        (lambda: physical_foot_contact(np.full((5, 24, 3), np.inf)), "NaN or infinite"),
        (lambda: foot_skating_ratio(_walk(), foot_joints=[30]), "foot_joints"),
        (lambda: foot_skating_ratio(_walk(), foot_joints=[]), "foot_joints"),
        (lambda: foot_skating_ratio(_walk(), height_threshold=-1.0), "height_threshold"),
        (lambda: foot_skating_ratio(_walk(), floor=float("nan")), "floor"),
    ],
)
def test_bad_input_is_rejected(call, message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        call()
