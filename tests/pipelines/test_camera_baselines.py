"""Whole-song inference of the camera baselines through :func:`generate_camera_baseline`."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from choreocam.core.errors import ConfigError
from choreocam.geometry.camera import mmd_camera_pose
from choreocam.models.camera_baselines import build_camera_baseline, camera_baseline_preset
from choreocam.models.camera_denoiser import CameraDenoiser, camera_denoiser_preset
from choreocam.pipelines.camera import GeneratedCamera, camera_to_vmd
from choreocam.pipelines.camera_baselines import generate_camera_baseline
from tests.training.test_camera_task import _normalizers

pytestmark = pytest.mark.usefixtures("one_torch_thread")

KINDS = ["lstm", "fact-ar"]


@pytest.fixture(scope="module")
def models():
    torch.manual_seed(0)
    return {k: build_camera_baseline(camera_baseline_preset(k, size="tiny")).eval() for k in KINDS}


def _dance(frames: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    t = np.arange(frames) / 30
    joints = np.zeros((frames, 60, 3))
    joints[..., 1] = 10 + rng.normal(0, 3, 60)
    joints[..., 0] = np.sin(t)[:, None] * 3 + rng.normal(0, 1, 60)
    return joints, rng.normal(size=(frames, 35))


def _seed_camera(frames: int = 90) -> np.ndarray:
    """A raw polar camera inside the normalisers' range (distance −60…−20, px, py ±5, pz 8…14, fov 20…40°)."""
    t = np.linspace(0, 1, frames)[:, None]
    lo = np.array([-50.0, -3, -3, 9, -0.3, -0.3, -0.3, 25])
    return lo + t * np.array([20.0, 5, 5, 4, 0.5, 0.5, 0.5, 10])


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("frames", [100, 151, 700])
def test_whole_song_result(models, kind: str, frames: int) -> None:
    norm = _normalizers()
    joints, music = _dance(frames)
    cam = generate_camera_baseline(models[kind], norm, joints, music, seed_camera=_seed_camera())
    assert isinstance(cam, GeneratedCamera) and cam.n_frames == frames
    assert cam.polar.shape == (frames, 8) and cam.pose.eye.shape == (frames, 3) and cam.fov.shape == (frames,)
    assert np.isfinite(cam.polar).all() and np.isfinite(cam.pose.eye).all()
    lo, hi = norm.distance.inverse(np.array([[-1.0]])), norm.distance.inverse(np.array([[1.0]]))
    assert np.all(cam.polar[:, 0] >= lo - 1e-6) and np.all(cam.polar[:, 0] <= hi + 1e-6)
    np.testing.assert_allclose(cam.polar[:75], _seed_camera()[:75], atol=1e-4)  # the seed frames are kept
    again = generate_camera_baseline(models[kind], norm, joints, music, seed_camera=_seed_camera(), seed=5)
    np.testing.assert_array_equal(cam.polar, again.polar)  # deterministic


@pytest.mark.parametrize("kind", KINDS)
def test_equals_the_model_output_unnormalised(models, kind: str) -> None:
    """Known answer: polar = inverse-normalised model.generate of the normalised dance; pose = its DCM pose."""
    norm, model = _normalizers(), models[kind]
    joints, music = _dance(260)
    cam = generate_camera_baseline(model, norm, joints, music, postprocess=False)
    pose = torch.as_tensor(norm.pose.transform(joints.reshape(260, 180)), dtype=torch.float32)[None]
    y = model.generate(pose, torch.as_tensor(music, dtype=torch.float32)[None])[0].double().numpy()
    full = np.concatenate([y, np.zeros((260, 3))], axis=1)
    want = norm.camera(full, inverse=True)[:, :8]
    np.testing.assert_allclose(cam.polar, want, atol=1e-5)
    ref = mmd_camera_pose(want[:, 0], want[:, 1:4], want[:, 4:7], convention="dcm")
    np.testing.assert_allclose(cam.pose.eye, ref.eye, atol=1e-4)
    np.testing.assert_allclose(cam.fov, want[:, 7])
    assert cam.cuts.shape == (0,)
    if kind == "fact-ar":  # unseeded FACT-AR starts from the normalisers' mid-range
        mid = norm.camera(np.zeros((1, 11)), inverse=True)[0, :8]
        np.testing.assert_allclose(cam.polar[:75], np.repeat(mid[None], 75, 0), atol=1e-5)


def test_postprocessed_result_exports_to_vmd(models) -> None:
    joints, music = _dance(300)
    cam = generate_camera_baseline(models["lstm"], _normalizers(), joints, music, seed_camera=_seed_camera())
    assert cam.cuts.ndim == 1
    motion = camera_to_vmd(cam)
    assert len(motion.cameras) >= 2


def test_bad_inputs(models) -> None:
    norm = _normalizers()
    joints, music = _dance(120)
    lstm = models["lstm"]
    with pytest.raises(ConfigError, match="needs a CameraLSTM or CameraFactAR, got CameraDenoiser"):
        generate_camera_baseline(CameraDenoiser(camera_denoiser_preset("tiny")), norm, joints, music)
    centric = build_camera_baseline(camera_baseline_preset("lstm", size="tiny", camera_format="centric"))
    with pytest.raises(ConfigError, match="needs a polar model, got 'centric'"):
        generate_camera_baseline(centric, norm, joints, music)
    with pytest.raises(ConfigError, match=r"music must have shape \(120, 35\)"):
        generate_camera_baseline(lstm, norm, joints, music[:, :10])
    with pytest.raises(ConfigError, match=r"joints must have shape \(frames, 60, 3\)"):
        generate_camera_baseline(lstm, norm, joints[:, :59], music)
    with pytest.raises(ConfigError, match=r"seed_camera must have shape \(frames >= 75, 8\)"):
        generate_camera_baseline(lstm, norm, joints, music, seed_camera=_seed_camera(74))
    with pytest.raises(ConfigError, match="seed_camera must be finite"):
        generate_camera_baseline(lstm, norm, joints, music, seed_camera=np.full((80, 8), np.nan))
    with pytest.raises(ConfigError, match="joints and music must be finite"):
        generate_camera_baseline(lstm, norm, joints, np.full_like(music, np.inf))
    with pytest.raises(ConfigError, match="seed must be a non-negative integer"):
        generate_camera_baseline(lstm, norm, joints, music, seed=-1)
