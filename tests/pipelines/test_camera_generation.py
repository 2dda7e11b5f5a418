from __future__ import annotations

import numpy as np
import pytest
import torch

from choreocam.core.errors import ConfigError
from choreocam.data.dcm import DcmNormalizers
from choreocam.data.normalize import MinMaxNormalizer
from choreocam.formats.vmd import camera_cuts, read_vmd, write_vmd
from choreocam.models.camera_denoiser import CameraDenoiser, camera_denoiser_preset
from choreocam.pipelines.camera import CameraGenerationOptions, camera_to_vmd, generate_camera, replay

N = 260  # two regular windows and one aligned to the end


@pytest.fixture(scope="module")
def setup():
    torch.manual_seed(0)
    model = CameraDenoiser(camera_denoiser_preset("tiny", music_features="fact35"))
    rng = np.random.default_rng(0)
    t = np.arange(N) / 30
    joints = np.zeros((N, 60, 3))
    joints[..., 1] = 10 + rng.normal(0, 3, 60)
    joints[..., 0] = np.sin(t)[:, None] * 3 + rng.normal(0, 1, 60)
    music = rng.normal(size=(N, 35))
    lo = np.array([-60.0, -5, 0, -5, -0.5, -3.2, -0.3, 20])
    hi = np.array([-20.0, 5, 15, 5, 0.5, 3.2, 0.3, 45])
    cam = rng.uniform(lo, hi, size=(200, 8))
    norm = DcmNormalizers(pose=MinMaxNormalizer.fit(joints.reshape(N, 180)),
                          distance=MinMaxNormalizer.fit(cam[:, :1]), position=MinMaxNormalizer.fit(cam[:, 1:4]),
                          rotation=MinMaxNormalizer.fit(cam[:, 4:7]), fov=MinMaxNormalizer.fit(cam[:, 7:8]),
                          eye=MinMaxNormalizer.fit(rng.normal(size=(200, 3))))
    return model, norm, joints, music


def test_covers_the_whole_song_and_is_seeded(setup):
    model, norm, joints, music = setup
    opts = CameraGenerationOptions(steps=4, seed=3)
    a = generate_camera(model, norm, joints, music, options=opts)
    b = generate_camera(model, norm, joints, music, options=opts)
    c = generate_camera(model, norm, joints, music, options=CameraGenerationOptions(steps=4, seed=4))
    assert a.polar.shape == (N, 8) and a.pose.eye.shape == (N, 3) and np.all(np.isfinite(a.polar))
    np.testing.assert_array_equal(a.polar, b.polar)
    assert not np.allclose(a.polar, c.polar)
    # values stay inside the normalisers' range (the model's output is clipped to [-1, 1])
    assert np.all(a.polar[:, 0] >= -60 - 1e-6) and np.all(a.polar[:, 0] <= -20 + 1e-6)


def test_cached_batched_sampling_equals_the_naive_loop(setup):
    model, norm, joints, music = setup
    fast = generate_camera(model, norm, joints, music, options=CameraGenerationOptions(steps=3, postprocess=False))
    slow = generate_camera(model, norm, joints, music,
                           options=CameraGenerationOptions(steps=3, postprocess=False, naive=True))
    np.testing.assert_allclose(fast.polar, slow.polar, atol=1e-4)


def test_vmd_export_replays_the_generated_camera(setup, tmp_path):
    model, norm, joints, music = setup
    cam = generate_camera(model, norm, joints, music, options=CameraGenerationOptions(steps=4))
    motion = camera_to_vmd(cam, tolerance=0.004)
    write_vmd(motion, tmp_path / "c.vmd")
    back = replay(read_vmd(tmp_path / "c.vmd"))
    m = min(N, back.eye.shape[0])
    err = np.linalg.norm(back.eye[:m] - cam.pose.eye[:m], axis=1)
    dist = np.abs(cam.polar[:m, 0])
    assert np.median(err / dist) < 0.02
    assert np.all(np.round(motion.cameras["fov"]) == motion.cameras["fov"])
    cuts = camera_cuts(motion.cameras) + 1
    assert set(cuts.tolist()) == {int(c) for c in cam.cuts if 0 < c < N}


def test_bad_inputs(setup):
    model, norm, joints, music = setup
    with pytest.raises(ConfigError, match=r"music must have shape \(260, 35\)"):
        generate_camera(model, norm, joints, music[:, :10])
    with pytest.raises(ConfigError, match="steps must be an integer"):
        CameraGenerationOptions(steps=0)


def test_kept_spans_are_in_painted_and_their_keys_kept(setup):
    """The learned camera with a kept span: the sampled camera equals the kept one there (exact at the end of the
    loop), leads into it, and the VMD carries the kept keys byte for byte with cuts at the seams."""
    from choreocam.director.control import keep_camera
    from choreocam.formats.vmd import CAMERA_KEY_DTYPE, VmdMotion
    from choreocam.pipelines.camera import known_camera, splice_kept

    model, norm, joints, music = setup
    keys = np.zeros(3, CAMERA_KEY_DTYPE)
    keys["frame"] = [0, 120, N - 1]
    keys["distance"] = [-40.0, -30.0, -50.0]
    keys["target"] = [[0.0, 8.0, 0.0], [1.0, 9.0, 0.5], [0.0, 10.0, 0.0]]
    keys["rotation"] = [[0.1, 0.5, 0.0], [0.0, 1.0, 0.05], [0.2, 1.5, 0.0]]
    keys["fov"] = [30, 35, 40]
    keys["interpolation"] = 20
    user = VmdMotion.new_camera()
    user.cameras = keys
    kept = keep_camera(user, [(60, 140)], n_frames=N)
    known = known_camera(kept, norm, n_frames=N)
    assert known.mask.sum() == 81
    cam = generate_camera(model, norm, joints, music, options=CameraGenerationOptions(steps=3, postprocess=False),
                          known=known)
    want = np.asarray(norm.camera(np.concatenate([known.values, np.zeros((N, 3))], axis=1), inverse=True))[:, :8]
    np.testing.assert_allclose(cam.polar[60:141], want[60:141], atol=1e-3)
    free = generate_camera(model, norm, joints, music, options=CameraGenerationOptions(steps=3, postprocess=False))
    assert not np.allclose(free.polar[60:141], want[60:141], atol=1e-2)
    motion = splice_kept(cam, kept)
    span = motion.cameras[(motion.cameras["frame"] >= 60) & (motion.cameras["frame"] <= 140)]
    assert span.tobytes() == kept.keys.tobytes()
    frames = set(motion.cameras["frame"].tolist())
    assert {59, 60, 140, 141} <= frames
    with pytest.raises(ConfigError, match="known camera must cover"):
        generate_camera(model, norm, joints[:200], music[:200], options=CameraGenerationOptions(steps=1),
                        known=known)
