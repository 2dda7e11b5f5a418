"""Kinetic and geometric dance features: spec dance.md §7.8 vectors, known answers, loop cross-checks, bad input."""

from __future__ import annotations

import numpy as np
import pytest

from choreocam.core.errors import ConfigError
from choreocam.evaluation.motion_features import (
    GEOMETRIC_FEATURE_NAMES,
    KINETIC_FEATURE_NAMES,
    apply_zero_start,
    dance_geometric_features,
    dance_kinetic_features,
)
from choreocam.geometry.smpl import SMPL_PARENTS, SMPL_REST_OFFSETS, SMPL_REST_POSITIONS


def spec_rest_positions() -> np.ndarray:
    """§2.1's derived rest positions built as the spec does: J0, then parent + offset in joint order.

    The beat test vectors sit on near-flat speed plateaus, so even the rounding of this sum matters
    (``SMPL_REST_POSITIONS``, summed in another order, differs by 2e-16 m and moves two Bailando beats).
    """
    pos = np.zeros((24, 3))
    for j, parent in enumerate(SMPL_PARENTS):
        pos[j] = np.array([-0.002174, -0.240789, 0.028584]) if parent < 0 else pos[parent] + SMPL_REST_OFFSETS[j]
    return pos


def spec_motion(*, zero_start: bool = False) -> np.ndarray:
    """The synthetic motion of spec dance.md §7.8: T = 240 at 60 fps, y-up, rest pose + a(t) (+ b(t) on arms)."""
    t = np.arange(240.0)
    a = np.stack([0.005 * t, 0.05 * np.sin(2 * np.pi * t / 60), 0 * t], -1)
    b = np.stack([0 * t, 0.15 * np.sin(2 * np.pi * t / 20), 0.1 * np.cos(2 * np.pi * t / 20)], -1)
    x = spec_rest_positions()[None] + a[:, None]
    x[:, 18:24] += b[:, None]
    return x - x[:1, :1] if zero_start else x


def smooth_motion(rng: np.random.Generator, t: int = 40) -> np.ndarray:
    """Rest pose plus smooth random joint trajectories (cumulative sums of small steps)."""
    steps = rng.normal(scale=0.01, size=(t, 24, 3))
    return SMPL_REST_POSITIONS[None] + np.cumsum(np.cumsum(steps, axis=0) * 0.2, axis=0)


def _loop_kinetic(p: np.ndarray, dt: float, fixed: bool) -> np.ndarray:
    """Per-frame, per-joint loops written from the spec's formulas (§7.2): the slow reference shape."""
    t = len(p)
    out = []
    for j in range(24):
        h = v = e = 0.0
        for i in range(1, t):
            vel, n = np.zeros(3), 0
            for o in range(-2, 3):
                if 1 <= i + o <= t - 1:
                    vel += p[i + o, j] - p[i + o - 1, j]
                    n += 1
            vel /= n * dt
            h += vel[0] ** 2 + vel[2] ** 2
            v += vel[1] ** 2
            acc, n = np.zeros(3), 0
            for o in range(-2, 3):
                m = i + o
                if m - 1 >= 0 and m + 1 <= t - 1:
                    v2 = (p[m + 1, j] - p[m, j]) / dt
                    v1 = (p[m, j] - p[m - 1, j]) / dt if fixed else p[m, j] - p[m - 1, j] / dt
                    acc += (v2 - v1) / dt
                    n += 1
            e += np.linalg.norm(acc / n)
        out += [h / (t - 1), v / (t - 1), e / (t - 1)]
    return np.array(out)


def test_kinetic_matches_spec_test_vectors() -> None:
    k = dance_kinetic_features(spec_motion())
    assert k.shape == (72,) and k.dtype == np.float32
    assert k.astype(np.float64).sum() == pytest.approx(73948.963, rel=1e-5)
    np.testing.assert_allclose(k[0:3], [0.090000, 0.048003, 2131.4087], rtol=1e-5)
    np.testing.assert_allclose(k[12:15], [0.090000, 0.048003, 3077.2756], rtol=1e-5)
    np.testing.assert_allclose(k[60:63], [1.547196, 3.252750, 5018.3096], rtol=1e-5)


def test_kinetic_applies_zero_start_by_default() -> None:
    raw, zs = spec_motion(), spec_motion(zero_start=True)
    np.testing.assert_allclose(dance_kinetic_features(raw), dance_kinetic_features(zs), rtol=1e-6)
    shifted = dance_kinetic_features(raw + 5.0, zero_start=False)
    # the bugged energy term is a position feature: without zero start a shift changes it, h and v do not
    base = dance_kinetic_features(raw, zero_start=False)
    np.testing.assert_allclose(shifted.reshape(24, 3)[:, :2], base.reshape(24, 3)[:, :2], rtol=1e-5)
    assert np.all(shifted.reshape(24, 3)[:, 2] > base.reshape(24, 3)[:, 2] + 1000)
    np.testing.assert_allclose(apply_zero_start(raw)[0, 0], 0.0, atol=0)


def test_kinetic_equals_loop_form(rng: np.random.Generator) -> None:
    p = apply_zero_start(smooth_motion(rng, 25))
    for variant, fixed in (("bailando", False), ("fixed", True)):
        np.testing.assert_allclose(
            dance_kinetic_features(p, variant=variant), _loop_kinetic(p, 1 / 60, fixed), rtol=2e-6
        )


def test_kinetic_known_answers_constant_velocity_and_acceleration() -> None:
    t = np.arange(50.0)[:, None, None] / 30.0
    vel = np.array([1.0, 2.0, 3.0])
    k = dance_kinetic_features(np.broadcast_to(t * vel, (50, 24, 3)), fps=30, variant="fixed").reshape(24, 3)
    np.testing.assert_allclose(k[:, 0], 10.0, rtol=1e-6)  # x² + z²
    np.testing.assert_allclose(k[:, 1], 4.0, rtol=1e-6)
    np.testing.assert_allclose(k[:, 2], 0.0, atol=1e-3)  # no acceleration
    acc = np.array([0.0, -9.81, 0.0])
    k = dance_kinetic_features(np.broadcast_to(0.5 * t**2 * acc, (50, 24, 3)), fps=30, variant="fixed")
    np.testing.assert_allclose(k.reshape(24, 3)[:, 2], 9.81, rtol=1e-5)


def test_kinetic_batch_matches_single(rng: np.random.Generator) -> None:
    batch = np.stack([smooth_motion(rng, 30) for _ in range(3)])
    out = dance_kinetic_features(batch)
    assert out.shape == (3, 72)
    for i in range(3):
        np.testing.assert_array_equal(out[i], dance_kinetic_features(batch[i]))
    assert len(KINETIC_FEATURE_NAMES) == 72 and KINETIC_FEATURE_NAMES[2] == "root_e"


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"joints": np.zeros((10, 23, 3))}, "joints: expected shape"),
        ({"joints": np.zeros((2, 24, 3))}, "at least 3 frames"),
        ({"joints": np.full((10, 24, 3), np.nan)}, "NaN"),
        ({"joints": np.zeros((10, 24, 3)), "variant": "edge"}, "variant"),
        ({"joints": np.zeros((10, 24, 3)), "fps": 0}, "fps"),
    ],
)
def test_kinetic_rejects_bad_input(kwargs: dict, message: str) -> None:
    joints = kwargs.pop("joints")
    with pytest.raises(ConfigError, match=message):
        dance_kinetic_features(joints, **kwargs)


def test_geometric_matches_spec_test_vectors() -> None:
    g = dance_geometric_features(spec_motion(zero_start=True))
    assert g.shape == (32,) and g.dtype == np.float32
    expected = np.zeros(32)
    expected[0:4] = [0.451883, 0.447699, 0.401674, 0.050209]
    expected[[8, 12, 13, 15, 23, 24, 31]] = 1.0
    expected[[21, 22]] = 0.732218
    np.testing.assert_allclose(g, expected, rtol=1e-5, atol=1e-7)


def test_geometric_is_translation_invariant_and_batched(rng: np.random.Generator) -> None:
    p = smooth_motion(rng, 30)
    np.testing.assert_array_equal(dance_geometric_features(p), dance_geometric_features(p + [3.0, 0.0, -2.0]))
    batch = dance_geometric_features(np.stack([p, spec_motion()[:30]]))
    np.testing.assert_array_equal(batch[0], dance_geometric_features(p))
    assert len(GEOMETRIC_FEATURE_NAMES) == 32 and GEOMETRIC_FEATURE_NAMES[31] == "fast(root)"


def _loop_geometric_some(p: np.ndarray) -> np.ndarray:
    """Frame-by-frame forms of a few tests written from the spec table (§7.3): 0, 6, 14, 16, 31."""
    hl = 0.2568381
    out = np.zeros((len(p) - 1, 5))
    for n in range(1, len(p)):
        c, q = p[n], p[n - 1]
        u = (c[21] - c[12]) - (q[21] - q[12])
        nrm = np.cross(c[1] - c[12], c[2] - c[12])
        out[n - 1, 0] = u @ nrm / np.linalg.norm(nrm) * 120 > 1.8 * hl
        j, k = c[17] - c[19], c[21] - c[19]
        ang = np.degrees(np.arccos(j @ k / np.linalg.norm(j) / np.linalg.norm(k)))
        out[n - 1, 1] = 0 < ang < 110
        nrm = np.cross(c[10] - c[0], c[1] - c[0])
        out[n - 1, 2] = (c[8] - c[0]) @ nrm / np.linalg.norm(nrm) > 0.38 * hl
        out[n - 1, 3] = c[8, 1] - c[:, 1].min() > 1.2 * hl
        out[n - 1, 4] = np.linalg.norm(c[0] - q[0]) * 120 > 2.3 * hl
    return out.mean(axis=0)


def test_geometric_equals_per_frame_form(rng: np.random.Generator) -> None:
    p = smooth_motion(rng, 60) * 1.0
    p[:, 21] += rng.normal(scale=0.02, size=(60, 3))
    p[:, 0] += rng.normal(scale=0.005, size=(60, 3))
    g = dance_geometric_features(p)
    np.testing.assert_allclose(g[[0, 6, 14, 16, 31]], _loop_geometric_some(p), rtol=1e-6)


def test_geometric_frame_time_option() -> None:
    t = np.arange(20.0)[:, None, None] / 60.0
    p = SMPL_REST_POSITIONS[None] + t * np.array([0.5, 0.0, 0.0])  # 0.5 m/s < 2.3 hl = 0.59 m/s
    assert dance_geometric_features(p)[31] == 1.0  # the reference's 1/120 s doubles the speed: 1.0 m/s
    assert dance_geometric_features(p, frame_time=1 / 60)[31] == 0.0


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"joints": np.zeros((1, 24, 3))}, "at least 2 frames"),
        ({"joints": np.zeros((5, 24, 2))}, "joints: expected shape"),
        ({"joints": np.zeros((5, 24, 3)), "frame_time": -1.0}, "frame_time"),
        ({"joints": np.zeros((5, 24, 3)), "fps": float("inf")}, "fps"),
        ({"joints": "abc"}, "joints"),
    ],
)
def test_geometric_rejects_bad_input(kwargs: dict, message: str) -> None:
    joints = kwargs.pop("joints")
    with pytest.raises(ConfigError, match=message):
        dance_geometric_features(joints, **kwargs)
