"""EnchantDance's latent denoiser: release parity, the paper's music encoder and genre, nulls, caching, errors."""

from __future__ import annotations

import pytest
import torch
import torch.nn.functional as F

from choreocam.core.errors import ConfigError, FormatError
from choreocam.diffusion import ClassifierFreeGuidance, DDIMSampler, NoiseSchedule, sample
from choreocam.models.dance_denoiser import (
    LatentDenoiser,
    LatentDenoiserAdapter,
    LatentDenoiserConfig,
    latent_denoiser_flops,
    latent_denoiser_preset,
    music_feature_stats,
    sinusoidal_positions,
    timestep_embedding_cos_sin,
)


def _count(config: LatentDenoiserConfig) -> int:
    with torch.device("meta"):
        return sum(p.numel() for p in LatentDenoiser(config).parameters())


def test_parameter_counts():
    assert _count(latent_denoiser_preset("release")) == 9_631_744  # spec §9.1
    # paper = release − Linear(4800→256) + Linear(4804→512) + 2 pre-norm layers + Linear(512→256) + 2 nulls
    assert _count(latent_denoiser_preset("paper")) == (9_631_744 - 1_229_056 + 4804 * 512 + 512 + 4_205_568
                                                       + 131_328 + 2 * 512)


def test_flops_of_the_release_match_the_spec():
    f200 = latent_denoiser_flops(latent_denoiser_preset("release"), 200)
    f240 = latent_denoiser_flops(latent_denoiser_preset("release"), 240)
    assert round(f200["forward"] / 1e9, 2) == 3.73 and round(f240["forward"] / 1e9, 2) == 4.56  # spec §9.2
    assert f200["encode"] == 2 * 200 * 4800 * 256  # the music projection


def test_timestep_embedding_is_diffusers_flipped():
    from diffusers.models.embeddings import get_timestep_embedding

    t = torch.tensor([0, 1, 17, 999])
    ours = timestep_embedding_cos_sin(t, 4800)
    ref = get_timestep_embedding(t, 4800, flip_sin_to_cos=True, downscale_freq_shift=0)
    torch.testing.assert_close(ours, ref)
    assert torch.equal(ours[0, :2400], torch.ones(2400))
    pos = sinusoidal_positions(3, 4)
    one, hundredth = torch.tensor(1.0), torch.tensor(0.01)  # position 1, frequencies 1 and 10000^(-2/4)
    torch.testing.assert_close(pos[1], torch.stack([one.sin(), one.cos(), hundredth.sin(), hundredth.cos()]))


def test_config_round_trip_and_errors():
    cfg = latent_denoiser_preset("paper", music_dim=35)
    assert LatentDenoiserConfig.from_dict(cfg.to_dict()) == cfg
    with pytest.raises(FormatError, match="unknown LatentDenoiserConfig fields"):
        LatentDenoiserConfig.from_dict({"width": 3})
    with pytest.raises(ConfigError, match="needs the music encoder"):
        LatentDenoiserConfig(music_encoder=False)  # 4 genres need the encoder path
    with pytest.raises(ConfigError, match="cfg_null=True"):
        LatentDenoiserConfig(cfg_null=False)
    with pytest.raises(ConfigError, match="does not divide"):
        LatentDenoiserConfig(music_encoder_heads=7)
    with pytest.raises(ConfigError, match="unknown latent denoiser preset"):
        latent_denoiser_preset("big")


@pytest.fixture
def model() -> LatentDenoiser:
    torch.manual_seed(3)
    return LatentDenoiser(latent_denoiser_preset("tiny")).eval()


def _inputs(b: int = 3, t: int = 12, seed: int = 0):
    g = torch.Generator().manual_seed(seed)
    return (torch.randn(b, 1, 32, generator=g), torch.randint(0, 1000, (b,), generator=g),
            torch.randn(b, t, 16, generator=g))


def test_the_music_encoder_is_in_the_path_and_chained(model):
    z, t, music = _inputs()
    genre = torch.tensor([0, 3, 1])
    cache = model.encode_conditions(music, genre)
    c = model.config
    w = model.music_in.weight
    h = F.linear(torch.cat([music, F.one_hot(genre, 4).float()[:, None].expand(-1, 12, -1)], -1), w,
                 model.music_in.bias)  # the paper: genre one-hot concatenated to every frame
    h = h + sinusoidal_positions(12, c.music_encoder_dim)
    for layer in model.music_layers:
        h = layer(h)
    expected = model.music_out(h) + sinusoidal_positions(14, 32)[2:]
    torch.testing.assert_close(cache.tokens, expected, atol=1e-5, rtol=1e-5)
    eps = model.denoise(z, t, cache)
    assert eps.shape == (3, 1, 32)
    music2 = music.clone()
    music2[1] += 1.0
    assert not torch.allclose(model(z, t, music2, genre)[1], eps[1])
    torch.testing.assert_close(model(z, t, music2, genre)[0], eps[0])


def test_null_rows_and_genre_unknown(model):
    z, t, music = _inputs()
    genre = torch.tensor([0, 3, -1])
    keep_m = torch.tensor([True, False, False])
    keep_g = torch.tensor([False, True, False])
    eps = model(z, t, music, genre, keep_m, keep_g)
    other_music = torch.randn(3, 12, 16)
    # dropped music: the music content does not matter; dropped or unknown genre: the genre does not matter
    eps2 = model(z, t, other_music, torch.tensor([2, 3, 1]), keep_m, keep_g)
    torch.testing.assert_close(eps[1:], eps2[1:])
    torch.testing.assert_close(model(z, t, music, torch.tensor([1, 3, 2]), keep_m, keep_g)[0], eps[0])
    torch.testing.assert_close(model(z, t, music, None, keep_m, keep_g)[0], eps[0])
    # unknown genre (−1) = dropped genre
    torch.testing.assert_close(model(z, t, music, genre)[2], model(z, t, music, genre, None,
                                                                    torch.tensor([True, True, False]))[2])


def test_cached_branches_equal_separate_forwards(model):
    z, t, music = _inputs(b=2)
    genre = torch.tensor([1, 2])
    ones, zeros = torch.ones(2, dtype=torch.bool), torch.zeros(2, dtype=torch.bool)
    cache = model.encode_conditions(music, genre, torch.cat([zeros, ones]), torch.cat([zeros, ones]))
    both = model.denoise(torch.cat([z, z]), torch.cat([t, t]), cache)
    torch.testing.assert_close(both[2:], model(z, t, music, genre), atol=1e-5, rtol=1e-5)
    torch.testing.assert_close(both[:2], model(z, t, music, genre, zeros, zeros), atol=1e-5, rtol=1e-5)
    assert cache.short is not None and cache.short.tolist() == [True, True, False, False]
    adapter = LatentDenoiserAdapter(model)
    sampler = DDIMSampler(NoiseSchedule.scaled_linear(), prediction="eps", clip_sample=None, spacing="leading",
                          steps_offset=1, set_alpha_to_one=False)
    sampler.set_timesteps(4)
    cfg = ClassifierFreeGuidance(("music", "genre"), scale=2.5)
    kw = dict(generator=None, conditions={"music": music, "genre": genre}, guidance=cfg, x_T=z)
    with torch.no_grad():
        a = sample(adapter, sampler, (2, 1, 32), **kw)
        b = sample(adapter, sampler, (2, 1, 32), condition_cache=False, batch_branches=False, **kw)
    torch.testing.assert_close(a, b, atol=1e-5, rtol=1e-5)


def test_unconditional_rows_have_no_music_tokens(model):
    z, t, music = _inputs()
    genre = torch.tensor([0, 3, -1])
    keep_m = torch.tensor([True, False, False])
    keep_g = torch.tensor([True, False, True])  # row 2: music dropped, genre unknown → unconditional
    eps = model(z, t, music, genre, keep_m, keep_g)
    # [z_t, time] only: the same whatever the music and its length
    with torch.no_grad():
        time = model.time_mlp(timestep_embedding_cos_sin(t, 32))[:, None, :]
        head = torch.cat([z, time], dim=1) + sinusoidal_positions(2, 32)
        expected = model._stack(head)
    torch.testing.assert_close(eps[1:], expected[1:], atol=1e-5, rtol=1e-5)
    longer = torch.randn(3, 30, 16)
    torch.testing.assert_close(model(z, t, longer, genre, keep_m, keep_g)[1:], eps[1:], atol=1e-5, rtol=1e-5)
    torch.testing.assert_close(eps[0], model(z[:1], t[:1], music[:1], genre[:1])[0], atol=1e-5, rtol=1e-5)
    # the older behaviour: T null music tokens, so the result depends on T
    torch.manual_seed(3)
    old = LatentDenoiser(latent_denoiser_preset("tiny", short_unconditional=False)).eval()
    assert not torch.allclose(old(z, t, longer, genre, keep_m, keep_g)[1], old(z, t, music, genre, keep_m,
                                                                             keep_g)[1])
    # training: both kinds of rows in one batch get gradients
    model.train()
    model.zero_grad()
    model(z, t, music, genre, keep_m, keep_g).square().sum().backward()
    assert model.time_mlp[0].weight.grad.abs().sum() > 0 and model.music_in.weight.grad.abs().sum() > 0
    model.zero_grad()
    model(z, t, music, genre, ~torch.ones(3, dtype=torch.bool), ~torch.ones(3, dtype=torch.bool)).sum().backward()
    assert model.music_in.weight.grad is None or model.music_in.weight.grad.abs().sum() == 0
    model.eval()


def test_unconditional_flops_and_old_configs():
    f = latent_denoiser_flops(latent_denoiser_preset("paper"), 200)
    assert f["denoise_unconditional"] < 0.02 * f["denoise"]
    g = latent_denoiser_flops(latent_denoiser_preset("paper", short_unconditional=False), 200)
    assert g["denoise_unconditional"] == g["denoise"]
    data = latent_denoiser_preset("tiny").to_dict()
    assert data.pop("short_unconditional") is True
    assert LatentDenoiserConfig.from_dict(data).short_unconditional is False  # written before the field
    pre = LatentDenoiser(latent_denoiser_preset("tiny", norm_first=True))
    assert all(layer.norm_first for layer in pre.layers)
    assert _count(pre.config) == _count(latent_denoiser_preset("tiny"))
    with pytest.raises(ConfigError, match="norm_first must be a bool"):
        LatentDenoiserConfig(norm_first="yes")
    with pytest.raises(ConfigError, match="short_unconditional needs"):
        LatentDenoiserConfig(n_genres=0, music_encoder=False, cfg_null=False)


def test_release_path_relu_and_no_nulls():
    torch.manual_seed(4)
    cfg = latent_denoiser_preset("release", music_dim=16, d_model=32, n_layers=1, n_heads=2, ffn_dim=64,
                                 time_embed_dim=16)
    m = LatentDenoiser(cfg).eval()
    z, t, music = _inputs(b=2)
    torch.testing.assert_close(m(z, t, music), m(z, t, music.clamp(min=0)))  # ReLU on the raw features
    with pytest.raises(ConfigError, match="no null embeddings"):
        m(z, t, music, None, torch.tensor([True, False]))
    with pytest.raises(ConfigError, match="no genre condition"):
        m(z, t, music, torch.tensor([0, 1]))


def test_bad_inputs(model):
    z, t, music = _inputs()
    with pytest.raises(ConfigError, match=r"music must have shape \(B, T, 16\)"):
        model(z, t, music[..., :8])
    with pytest.raises(ConfigError, match="genre indices must be < n_genres=4"):
        model(z, t, music, torch.tensor([0, 4, 1]))
    with pytest.raises(ConfigError, match="genre must be a"):
        model(z, t, music, torch.tensor([0.0, 1.0, 2.0]))
    with pytest.raises(ConfigError, match="z_t must have shape"):
        model(z[:, :, :8], t, music)
    with pytest.raises(ConfigError, match="keep_music must be"):
        model(z, t, music, None, torch.ones(4, dtype=torch.bool))
    adapter = LatentDenoiserAdapter(model)
    with pytest.raises(ConfigError, match="keep lacks masks"):
        adapter.encode({"music": music}, {})
    with pytest.raises(ConfigError, match="conditions must hold"):
        adapter.encode({"music": music, "dance": music}, {"music": torch.ones(3, dtype=torch.bool)})


def test_music_norm_standardises_with_the_set_statistics():
    torch.manual_seed(6)
    raw = LatentDenoiser(latent_denoiser_preset("tiny")).eval()
    normed = LatentDenoiser(latent_denoiser_preset("tiny", music_norm=True)).eval()
    normed.load_state_dict(raw.state_dict(), strict=False)
    assert _count(normed.config) == _count(raw.config)  # buffers only
    z, t, music = _inputs(b=2)
    with pytest.raises(ConfigError, match="no music statistics were set"):
        normed(z, t, music)
    mean, std = torch.linspace(-3, 3, 16), torch.linspace(0.5, 8, 16)
    scaled = music * std + mean
    m_stats, s_stats = music_feature_stats(scaled.numpy())
    assert m_stats.shape == s_stats.shape == (16,)
    normed.set_music_stats(m_stats, s_stats)
    ref_music = (scaled - m_stats) / s_stats
    torch.testing.assert_close(normed(z, t, scaled), raw(z, t, ref_music))  # the raw model on standardised music
    # the statistics travel in the state dict (persistent buffers)
    again = LatentDenoiser(normed.config).eval()
    again.load_state_dict(normed.state_dict())
    torch.testing.assert_close(again(z, t, scaled), normed(z, t, scaled))
    # known answer, and constant channels get std 1
    frames = [torch.tensor([[1.0, 5.0], [3.0, 5.0]]), torch.tensor([[5.0, 5.0]])]
    mu, sd = music_feature_stats(frames)
    torch.testing.assert_close(mu, torch.tensor([3.0, 5.0]))
    torch.testing.assert_close(sd, torch.tensor([(8 / 3) ** 0.5, 0.0]))
    many = [torch.randn(int(k), 3) * 4 + 2 for k in torch.randint(1, 40, (9,))]  # merged part by part
    whole = torch.cat(many).double()
    mu_m, sd_m = music_feature_stats(iter(many))
    torch.testing.assert_close(mu_m, whole.mean(0).float())
    torch.testing.assert_close(sd_m, whole.std(0, unbiased=False).float())
    two = LatentDenoiser(latent_denoiser_preset("tiny", music_dim=2, music_norm=True))
    two.set_music_stats(mu, sd)
    torch.testing.assert_close(two.music_std, torch.tensor([(8 / 3) ** 0.5, 1.0]))
    assert LatentDenoiserConfig.from_dict({k: v for k, v in raw.config.to_dict().items()
                                           if k != "music_norm"}).music_norm is False
    with pytest.raises(ConfigError, match="music_norm=False"):
        raw.set_music_stats(mean, std)
    with pytest.raises(ConfigError, match=r"mean must be a finite \(16,\) vector"):
        normed.set_music_stats(torch.zeros(3), std)
    with pytest.raises(ConfigError, match="std must be >= 0"):
        normed.set_music_stats(mean, -std)
    with pytest.raises(ConfigError, match="no music frames"):
        music_feature_stats([])
    with pytest.raises(ConfigError, match="disagree on their channel count"):
        music_feature_stats([torch.zeros(2, 3), torch.zeros(2, 4)])
    with pytest.raises(ConfigError, match="music_norm must be a bool"):
        LatentDenoiserConfig(music_norm=1)


def test_latent_frames_align_the_latent_tokens_with_their_music():
    """latent_frames=T: latent token k takes the music position of its segment's centre, L + 1 + ⌊(k + ½)·T/L⌋."""
    torch.manual_seed(5)
    cfg = latent_denoiser_preset("tiny", n_latent_tokens=4, latent_frames=10)
    aligned = LatentDenoiser(cfg).eval()
    plain = LatentDenoiser(latent_denoiser_preset("tiny", n_latent_tokens=4)).eval()
    plain.load_state_dict(aligned.state_dict())  # same parameters
    table = sinusoidal_positions(20, cfg.d_model)
    torch.testing.assert_close(aligned._head_positions(), table[[5 + 1, 5 + 3, 5 + 6, 5 + 8, 4]])
    torch.testing.assert_close(plain._head_positions(), table[:5])
    music = torch.randn(2, 10, cfg.music_dim)
    z = torch.randn(2, 4, cfg.d_model)
    assert not torch.allclose(aligned(z, 10, music), plain(z, 10, music))
    assert LatentDenoiserConfig.from_dict(plain.config.to_dict() | {"latent_frames": 10}) == cfg
    assert LatentDenoiserConfig.from_dict({"d_model": 32}).latent_frames == 0  # older checkpoints
    with pytest.raises(ConfigError, match="latent_frames must be 0 or an integer >= n_latent_tokens"):
        latent_denoiser_preset("tiny", n_latent_tokens=4, latent_frames=3)


def test_latent_music_adds_each_segments_mean_music_token():
    """latent_music: denoising z equals the plain aligned model denoising z + the segment means of the music tokens;
    rows without music tokens (every condition dropped) get nothing added."""
    torch.manual_seed(6)
    cfg = latent_denoiser_preset("tiny", n_latent_tokens=4, latent_frames=12, latent_music=True, n_genres=2)
    with_music = LatentDenoiser(cfg).eval()
    plain = LatentDenoiser(latent_denoiser_preset("tiny", n_latent_tokens=4, latent_frames=12, n_genres=2)).eval()
    plain.load_state_dict(with_music.state_dict())
    music, z = torch.randn(3, 12, cfg.music_dim), torch.randn(3, 4, cfg.d_model)
    keep = torch.tensor([True, True, False])
    cache = with_music.encode_conditions(music, torch.tensor([0, 1, 1]), keep, keep)
    pooled = cache.tokens.reshape(3, 4, 3, cfg.d_model).mean(dim=2)  # 4 segments of 3 frames
    pooled[2] = 0.0  # the short row has no music tokens
    with torch.no_grad():
        torch.testing.assert_close(with_music.denoise(z, 7, cache), plain.denoise(z + pooled, 7, cache))
    flops = latent_denoiser_flops(cfg, 12)  # the meta device (no data-dependent steps)
    assert flops["denoise"] > flops["denoise_unconditional"] > 0
    with pytest.raises(ConfigError, match="latent_music needs a time-local latent"):
        latent_denoiser_preset("tiny", latent_music=True)
    with pytest.raises(ConfigError, match="latent_music needs at least 4 music frames, got 3"):
        with_music(z, 7, torch.randn(3, 3, cfg.music_dim))
