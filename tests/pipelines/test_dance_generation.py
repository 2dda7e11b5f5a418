"""Whole-song dance generation (EDGE and the latent model), editing masks, stitching and the exports.

Random tiny models where learning is not the point. The seam and editing tests isolate the pipeline's mechanism
from model quality: EDGE with a frame-local stand-in denoiser (x̂₀ = tanh(x_t)), the latent model with an exactly
invertible linear "VAE" (an orthogonal map of a 4-frame window onto its 6 × 146 latent)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from choreocam.convert.mannequin import build_mannequin
from choreocam.convert.mmd_playback import bake_motion
from choreocam.convert.smpl_export import read_amass_npz
from choreocam.core.errors import ConfigError, UsageError
from choreocam.data.normalize import MinMaxNormalizer
from choreocam.data.representations import EDGE_151, ENCHANTDANCE_219, encode_edge151
from choreocam.formats.bvh import read_bvh
from choreocam.formats.vmd import read_vmd
from choreocam.geometry.rotations import axis_angle_to_matrix
from choreocam.models.dance_denoiser import LatentDenoiser, latent_denoiser_preset
from choreocam.models.dance_vae import DanceVAE, DanceVAEConfig, dance_vae_preset
from choreocam.models.edge_denoiser import EdgeDenoiser, edge_denoiser_preset
from choreocam.pipelines.dance import (
    LOWER_BODY,
    UPPER_BODY,
    DanceGenerationOptions,
    edit_dance,
    edit_mask,
    generate_dance,
    stitch,
    write_dance,
)
from choreocam.training.dance_tasks import DanceLatentModel

FAST = dict(steps=4)


def _edge(seq_len: int = 30) -> EdgeDenoiser:
    torch.manual_seed(0)
    return EdgeDenoiser(edge_denoiser_preset("edge-tiny", music_features="fact35", seq_len=seq_len))


def _local_edge() -> EdgeDenoiser:
    """An EDGE model whose x̂₀ depends on each frame's own x_t only (what a trained model does at low noise)."""
    m = _edge()
    m.denoise = lambda x_t, t, cache: torch.tanh(1.5 * x_t)  # type: ignore[method-assign]
    return m


def _latent(seed: int = 0) -> DanceLatentModel:
    torch.manual_seed(seed)
    vae = DanceVAE(dance_vae_preset("tiny"))
    return DanceLatentModel(vae, LatentDenoiser(latent_denoiser_preset("tiny", music_dim=35)))


def _perfect_latent() -> DanceLatentModel:
    """A latent model whose VAE is an exact linear autoencoder of 4-frame windows (219 · 4 = 6 · 146)."""
    torch.manual_seed(1)
    vae = DanceVAE(DanceVAEConfig(d_model=146, n_layers=1, n_heads=2, ffn_dim=16, n_latent_tokens=6))
    q, _ = torch.linalg.qr(torch.randn(876, 876, generator=torch.Generator().manual_seed(2)))
    vae.encode = lambda x, **kw: ((x.flatten(1) @ q).unflatten(1, (6, 146)), torch.zeros(x.shape[0], 6, 146))
    vae.decode = lambda z, n, **kw: (z.flatten(1) @ q.T).unflatten(1, (n, 219))
    den = LatentDenoiser(latent_denoiser_preset("tiny", music_dim=35, d_model=146, n_latent_tokens=6))
    return DanceLatentModel(vae, den)


def _music(n: int, seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).normal(size=(n, 35)).astype(np.float32)


def _reference(n: int) -> tuple[np.ndarray, np.ndarray]:
    t = np.arange(n)[:, None, None] / 30.0
    poses = 0.4 * np.sin(2.0 * t + np.random.default_rng(3).uniform(0, 6, (1, 24, 3)))
    trans = np.concatenate([0.3 * np.sin(t[:, 0]), 0.9 + 0.05 * np.cos(3 * t[:, 0]), 0.2 * np.cos(t[:, 0])], axis=1)
    return np.asarray(axis_angle_to_matrix(poses)), trans


def _is_rotation(r: np.ndarray) -> bool:
    eye = np.einsum("...ij,...kj->...ik", r, r)
    return bool(np.allclose(eye, np.eye(3), atol=1e-5) and np.allclose(np.linalg.det(r), 1.0, atol=1e-5))


@pytest.mark.parametrize("n", [7, 30, 71, 100])
def test_edge_covers_every_frame_of_any_length(n):
    d = generate_dance(_edge(), None, _music(n), fps=30, options=DanceGenerationOptions(**FAST))
    assert d.rotations.shape == (n, 24, 3, 3) and d.trans.shape == (n, 3) and d.contacts.shape == (n, 4)
    assert _is_rotation(d.rotations) and np.isfinite(d.trans).all() and d.up == "y" and d.fps == 30
    assert d.starts[0] == 0 and d.starts[-1] + d.window == max(n, 30)  # the last window is end-aligned
    assert d.genre is None


@pytest.mark.parametrize("n", [13, 40, 57])
def test_latent_covers_every_frame_and_takes_a_genre(n):
    d = generate_dance(_latent(), None, _music(n), fps=20, genre="house",
                       options=DanceGenerationOptions(window=16, **FAST))
    assert d.rotations.shape == (n, 24, 3, 3) and _is_rotation(d.rotations) and d.contacts is None
    assert d.genre == "house" and d.starts[-1] + 16 == max(n, 16)


def test_seed_determinism_and_chunking():
    m, music = _edge(), _music(100)
    a = generate_dance(m, None, music, fps=30, options=DanceGenerationOptions(seed=3, **FAST))
    b = generate_dance(m, None, music, fps=30, options=DanceGenerationOptions(seed=3, **FAST))
    c = generate_dance(m, None, music, fps=30, options=DanceGenerationOptions(seed=4, **FAST))
    assert np.array_equal(a.rotations, b.rotations) and np.array_equal(a.trans, b.trans)
    assert not np.allclose(a.trans, c.trans)
    steps = []
    chunked = generate_dance(m, None, music, fps=30, progress=lambda k, n: steps.append((k, n)),
                             options=DanceGenerationOptions(seed=3, max_batch=5, **FAST))
    assert steps == [(k, 4) for k in range(1, 5)]
    np.testing.assert_allclose(chunked.rotations, a.rotations, atol=1e-4)  # 12 rows in chunks of 5: same
    lat = _latent()
    kw = dict(fps=20, genre=1)
    one = generate_dance(lat, None, _music(70), options=DanceGenerationOptions(window=16, **FAST), **kw)
    two = generate_dance(lat, None, _music(70), options=DanceGenerationOptions(window=16, max_batch=3, **FAST), **kw)
    np.testing.assert_allclose(one.trans, two.trans, atol=1e-4)


def test_edge_overlap_inpainting_removes_the_seams():
    m, music = _local_edge(), _music(120)
    with_ = generate_dance(m, None, music, fps=30, options=DanceGenerationOptions(**FAST))
    without = generate_dance(m, None, music, fps=30, options=DanceGenerationOptions(inpaint=False, **FAST))
    assert without.overlap_error > 0.05
    assert with_.overlap_error < 0.01 * without.overlap_error
    # the stitched joints do not jump at the window boundaries
    j = with_.joints()
    jump = np.linalg.norm(np.diff(j, axis=0), axis=-1).max(axis=1)
    assert jump.max() < 3 * np.median(jump) + 0.05


def test_latent_overlap_projection_removes_the_seams():
    m, music = _perfect_latent(), _music(30)
    opts = dict(window=4, overlap=2, steps=6)
    without = generate_dance(m, None, music, fps=20, options=DanceGenerationOptions(inpaint=False, **opts))
    default = generate_dance(m, None, music, fps=20, options=DanceGenerationOptions(**opts))
    every = generate_dance(m, None, music, fps=20,
                           options=DanceGenerationOptions(inpaint_every=1, inpaint_from=0, inpaint_until=1.0, **opts))
    early = generate_dance(m, None, music, fps=20,
                           options=DanceGenerationOptions(inpaint_every=2, inpaint_from=0, inpaint_until=0.5, **opts))
    assert every.overlap_error < 0.2 * without.overlap_error
    assert default.overlap_error < without.overlap_error  # the last step only (⌊0.9 · 6⌋ = 5)
    assert early.overlap_error != default.overlap_error
    with pytest.raises(ConfigError, match="inpaint_from must be in"):
        DanceGenerationOptions(inpaint_from=1.5)


def test_stitch_slerps_and_crossfades():
    rot = np.stack([np.broadcast_to(np.eye(3), (4, 24, 3, 3)),
                    np.broadcast_to(axis_angle_to_matrix(np.array([0.0, 0.0, 1.0])), (4, 24, 3, 3))])
    trans = np.stack([np.zeros((4, 3)), np.ones((4, 3))])
    r, t = stitch(rot, trans, np.array([0, 2]), 6)
    w = np.array([0, 0, 0, 1, 1, 1.0])  # crossfade over frames 2-3: weights 0 and 1 of the incoming window
    np.testing.assert_allclose(t[:, 0], w, atol=1e-12)
    angle = np.arctan2(r[:, 0, 1, 0], r[:, 0, 0, 0])
    np.testing.assert_allclose(angle, w, atol=1e-9)


def test_edit_masks_use_each_layout():
    m = edit_mask("edge151", 5, joints="lower")
    cols = np.flatnonzero(m[0])
    assert set(cols) == {*range(0, 7), *(c for j in LOWER_BODY for c in range(7 + 6 * j, 13 + 6 * j))}
    assert m.all(axis=0).sum() == len(cols)
    m = edit_mask(ENCHANTDANCE_219, 5, joints=[1, "neck"], frames=[0, 4])
    assert set(np.flatnonzero(m[0])) == {*range(3 + 9, 3 + 18), *range(3 + 9 * 12, 3 + 9 * 13)}
    assert not m[1:4].any() and m[4].sum() == 18
    m = edit_mask("enchantdance219", 3, joints="upper")
    assert m[0, 0:3].all() and all(m[0, 3 + 9 * j] for j in UPPER_BODY) and not m[0, 3 + 9 * 1]
    assert edit_mask(EDGE_151, 4, frames=np.array([True, False, False, True])).sum() == 2 * 151
    with pytest.raises(ConfigError, match="give frames, joints or both"):
        edit_mask("edge151", 4)
    with pytest.raises(ConfigError, match="not an SMPL joint"):
        edit_mask("edge151", 4, joints=[30])
    with pytest.raises(ConfigError, match="layout must be"):
        edit_mask("smplx", 4, joints="lower")


def test_edge_editing_keeps_the_constrained_channels_exactly():
    n = 70
    rot, trans = _reference(n)
    raw = np.asarray(encode_edge151(rot, trans, rotation_format="matrix"))
    norm = MinMaxNormalizer.fit(np.concatenate([raw - 0.5, raw + 0.5]))
    m, music = _edge(), _music(n)
    keys = np.zeros(n, bool)
    keys[:8] = keys[40:48] = True
    e = edit_dance(m, norm, music, (rot, trans), fps=30, frames=keys, options=DanceGenerationOptions(**FAST))
    np.testing.assert_allclose(e.rotations[keys], rot[keys], atol=1e-5)
    np.testing.assert_allclose(e.trans[keys], trans[keys], atol=1e-5)
    assert not np.allclose(e.rotations[~keys], rot[~keys], atol=1e-2)
    lower = edit_dance(m, norm, music, (rot, trans), fps=30, joints="lower", options=DanceGenerationOptions(**FAST))
    others = [j for j in range(24) if j not in LOWER_BODY]
    np.testing.assert_allclose(lower.rotations[:, list(LOWER_BODY)], rot[:, list(LOWER_BODY)], atol=1e-5)
    np.testing.assert_allclose(lower.trans, trans, atol=1e-5)
    assert not np.allclose(lower.rotations[:, others], rot[:, others], atol=1e-2)
    with pytest.raises(ConfigError, match="the reference motion has 69 frames"):
        edit_dance(m, norm, music, (rot[:-1], trans[:-1]), fps=30, joints="lower")


def test_latent_editing_stays_close_to_the_constraints():
    n = 30
    rot, trans = _reference(n)
    m, music = _perfect_latent(), _music(n)
    opts = DanceGenerationOptions(window=4, overlap=2, steps=6)
    keys = np.zeros(n, bool)
    keys[:6] = keys[20:24] = True
    free = generate_dance(m, None, music, fps=20, options=opts)
    e = edit_dance(m, None, music, (rot, trans), fps=20, frames=keys, options=opts)
    err, free_err = np.abs(e.rotations[keys] - rot[keys]).max(), np.abs(free.rotations[keys] - rot[keys]).max()
    assert err < 0.1 and err < 0.2 * free_err
    upper = edit_dance(m, None, music, (rot, trans), fps=20, joints="upper", options=opts)
    assert np.abs(upper.rotations[:, list(UPPER_BODY)] - rot[:, list(UPPER_BODY)]).max() < 0.1


def test_exports_round_trip(tmp_path):
    d = generate_dance(_edge(), None, _music(45), fps=30, options=DanceGenerationOptions(**FAST))
    bvh = read_bvh(write_dance(d, tmp_path / "dance.bvh"))
    assert bvh.motion.shape[0] == 45 and abs(bvh.frame_time - 1 / 30) < 1e-6
    back = read_amass_npz(write_dance(d, tmp_path / "dance.npz"))
    np.testing.assert_allclose(back.rotations, d.rotations, atol=1e-5)
    np.testing.assert_allclose(back.translation, d.trans, atol=1e-6)
    vmd = read_vmd(write_dance(d, tmp_path / "dance.vmd"))
    baked = bake_motion(build_mannequin(), vmd, fps=30, n_frames=45)
    assert baked.positions.shape[0] == 45 and np.isfinite(baked.positions).all()
    assert np.ptp(baked.positions[:, :, 1], axis=0).max() > 0  # it moves
    with pytest.raises(UsageError, match="a dance is written as"):
        write_dance(d, tmp_path / "dance.fbx")
    with pytest.raises(UsageError, match="does not exist"):
        write_dance(d, tmp_path / "missing" / "dance.bvh")


def test_bad_inputs_raise_typed_errors():
    m = _edge()
    with pytest.raises(ConfigError, match="the model expects 35"):
        generate_dance(m, None, np.zeros((40, 12)), fps=30)
    with pytest.raises(ConfigError, match="music must be"):
        generate_dance(m, None, np.zeros(40), fps=30)
    with pytest.raises(ConfigError, match="NaN"):
        generate_dance(m, None, np.full((40, 35), np.nan), fps=30)
    with pytest.raises(ConfigError, match="needs a DanceLatentModel or an EdgeDenoiser"):
        generate_dance(object(), None, _music(40), fps=30)
    with pytest.raises(ConfigError, match="unknown genre 'tango'"):
        generate_dance(_latent(), None, _music(40), fps=20, genre="tango", options=DanceGenerationOptions(window=16))
    with pytest.raises(ConfigError, match="seq_len|30 frames"):
        generate_dance(m, None, _music(40), fps=30, options=DanceGenerationOptions(window=16))
    with pytest.raises(ConfigError, match="expected a positive finite frame rate"):
        generate_dance(m, None, _music(40), fps=0)
    with pytest.raises(ConfigError, match="overlap=8 must be shorter"):
        DanceGenerationOptions(window=8, overlap=8)
    with pytest.raises(ConfigError, match="steps must be an integer"):
        DanceGenerationOptions(steps=0)
    with pytest.raises(ConfigError, match="the normalizer has 10 channels"):
        generate_dance(m, MinMaxNormalizer(np.zeros(10), np.ones(10)), _music(40), fps=30)
    with pytest.warns(UserWarning, match="no genre condition"):
        generate_dance(m, None, _music(20), fps=30, genre="pop", options=DanceGenerationOptions(steps=1))


def test_latent_generation_follows_the_denoisers_prediction():
    """The same weights read as ε or as v give different dances: the sampler follows ``config.prediction``."""
    eps = _latent()
    v = DanceLatentModel(eps.vae, LatentDenoiser(latent_denoiser_preset("tiny", music_dim=35, prediction="v")))
    v.denoiser.load_state_dict(eps.denoiser.state_dict())
    opts = DanceGenerationOptions(window=16, seed=3, **FAST)
    a = generate_dance(eps, None, _music(16), fps=20, options=opts)
    b = generate_dance(v, None, _music(16), fps=20, options=opts)
    assert np.isfinite(b.trans).all() and not np.allclose(a.trans, b.trans)
