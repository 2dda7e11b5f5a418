"""Tests of the DanceCamera3D camera denoiser (spec dancecamera3d.md §5.1)."""

from __future__ import annotations

import dataclasses
import math
import time

import pytest
import torch

from choreocam.core.errors import ConfigError, FormatError
from choreocam.models.camera_denoiser import (
    CAMERA_DENOISER_PRESETS,
    MUSIC_FEATURE_DIMS,
    CameraDenoiser,
    CameraDenoiserAdapter,
    CameraDenoiserConfig,
    ConditionCache,
    RotaryEmbedding,
    camera_denoiser_preset,
    flops_per_window,
    sinusoidal_time_embedding,
)

N = 150


def _count(config: CameraDenoiserConfig) -> int:
    with torch.device("meta"):
        model = CameraDenoiser(config)
    return sum(p.numel() for p in model.parameters())


def _inputs(cfg: CameraDenoiserConfig, b: int, seed: int = 0) -> tuple[torch.Tensor, ...]:
    g = torch.Generator().manual_seed(seed)
    n = cfg.seq_len
    return (torch.randn(b, n, cfg.camera_dim, generator=g), torch.randint(0, 1000, (b,), generator=g),
            torch.randn(b, n, cfg.pose_dim, generator=g), torch.randn(b, n, cfg.music_dim, generator=g))


@pytest.fixture(scope="module")
def tiny() -> CameraDenoiser:
    torch.manual_seed(0)
    return CameraDenoiser(camera_denoiser_preset("tiny")).eval()


# -- configuration and sizes ------------------------------------------------------------------------
def test_paper_parameter_counts_match_the_spec() -> None:
    assert _count(camera_denoiser_preset("paper", music_features="jukebox")) == 55_269_384
    assert _count(camera_denoiser_preset("paper", music_features="jukebox", camera_format="centric")) == 55_268_359
    assert _count(camera_denoiser_preset("paper", music_features="fact35")) == 52_829_704


def test_paper_block_sizes_match_the_spec_table() -> None:
    with torch.device("meta"):
        m = CameraDenoiser(camera_denoiser_preset("paper", music_features="jukebox"))

    def n(mod: torch.nn.Module) -> int:
        return sum(p.numel() for p in mod.parameters())

    assert n(m.decoder[0]) == 4_730_368
    assert n(m.decoder[0].self_attn) == n(m.decoder[0].cross_attn) == 1_050_624
    assert n(m.decoder[0].ffn) == 1_050_112
    assert n(m.pose_encoder[0]) == n(m.music_encoder[1]) == 2_102_784
    assert n(m.music_proj) == 2_458_112
    assert n(m.time_mlp) + n(m.time_cond) + n(m.time_tokens) == 4_197_888
    assert n(m.pose_pool) + n(m.music_pool) == 1_052_672
    # the rotary tables are buffers, not parameters, and not in the state dict
    assert not any("cos_table" in k for k in m.state_dict())


def test_music_widths_agree_with_audio_features() -> None:
    from choreocam.audio.features import FEATURE_DIMS

    assert dict(MUSIC_FEATURE_DIMS) == dict(FEATURE_DIMS)
    for kind, width in FEATURE_DIMS.items():
        assert camera_denoiser_preset("tiny", music_features=kind).music_dim == width


def test_presets_and_round_trip() -> None:
    paper = CAMERA_DENOISER_PRESETS["paper"]
    assert (paper.d_model, paper.n_heads, paper.ffn_dim, paper.n_decoder_layers) == (512, 8, 1024, 8)
    assert (paper.n_pose_encoder_layers, paper.n_music_encoder_layers) == (2, 2)
    assert (paper.dropout, paper.seq_len) == (0.1, 150)
    assert paper.pose_dim == 180 and paper.music_features == "fact35" and paper.camera_dim == 8
    assert camera_denoiser_preset("paper", camera_format="centric").camera_dim == 7
    cfg = camera_denoiser_preset("tiny", music_features="bailando438", camera_format="centric")
    import json

    assert CameraDenoiserConfig.from_dict(json.loads(json.dumps(cfg.to_dict()))) == cfg


@pytest.mark.parametrize(
    ("changes", "match"),
    [
        ({"n_heads": 5}, "does not divide"),
        ({"d_model": 63, "n_heads": 1}, "even"),
        ({"music_features": "mfcc"}, "music_features"),
        ({"camera_format": "euler"}, "camera_format"),
        ({"dropout": 1.0}, "dropout"),
        ({"n_decoder_layers": 0}, "n_decoder_layers"),
        ({"seq_len": 2.5}, "seq_len"),
        ({"rotary_theta": -1.0}, "rotary_theta"),
    ],
)
def test_bad_configs_raise(changes: dict, match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        dataclasses.replace(CAMERA_DENOISER_PRESETS["tiny"], **changes)


def test_bad_preset_and_dict() -> None:
    with pytest.raises(ConfigError, match="unknown camera denoiser preset"):
        camera_denoiser_preset("huge")
    with pytest.raises(FormatError, match="unknown CameraDenoiserConfig fields"):
        CameraDenoiserConfig.from_dict({"d_model": 64, "flux": 1})
    with pytest.raises(FormatError, match="JSON object"):
        CameraDenoiserConfig.from_dict([1, 2])


# -- building blocks --------------------------------------------------------------------------------
def test_rotary_known_answer_and_identity_at_zero() -> None:
    rot = RotaryEmbedding(4, max_positions=8)
    u = torch.tensor([[1.0, 0.0, 0.0, 1.0], [1.0, 0.0, 0.0, 1.0]])  # positions 0 and 1
    out = rot(u)
    assert torch.equal(out[0], u[0])  # position 0: identity
    f1 = 10000.0 ** (-2 / 4)  # pair 1 turns by 0.01 rad per position
    want = torch.tensor([math.cos(1.0), math.sin(1.0), -math.sin(f1), math.cos(f1)])
    torch.testing.assert_close(out[1], want)
    # offsets: position 5 alone equals row 5 of a long sequence; beyond the table it is computed
    long = torch.ones(12, 4)
    torch.testing.assert_close(rot(torch.ones(1, 4), offset=5)[0], rot(long)[5])
    torch.testing.assert_close(rot(torch.ones(1, 4), offset=11)[0], rot(long)[11])


def test_rotary_depends_only_on_relative_position() -> None:
    g = torch.Generator().manual_seed(1)
    rot = RotaryEmbedding(16, max_positions=64)
    q, k = torch.randn(16, generator=g), torch.randn(16, generator=g)

    def score(m: int, n: int) -> torch.Tensor:
        return rot(q[None], offset=m)[0] @ rot(k[None], offset=n)[0]

    torch.testing.assert_close(score(3, 7), score(20, 24))
    torch.testing.assert_close(score(0, 0), q @ k)
    assert not torch.allclose(score(3, 7), score(3, 9))
    # rotations keep norms
    torch.testing.assert_close(rot(q[None], offset=9).norm(), q.norm())


def test_sinusoidal_time_embedding_known_answer() -> None:
    e = sinusoidal_time_embedding(torch.tensor([0, 1]), 8)
    assert torch.equal(e[0], torch.tensor([0.0] * 4 + [1.0] * 4))
    omega = torch.exp(torch.arange(4) * (-math.log(10000.0) / 3))
    torch.testing.assert_close(e[1], torch.cat([omega.sin(), omega.cos()]))
    with pytest.raises(ConfigError, match="even"):
        sinusoidal_time_embedding(torch.tensor([0]), 7)


# -- forward ----------------------------------------------------------------------------------------
@pytest.mark.parametrize("camera_format", ["polar", "centric"])
def test_shapes(camera_format: str) -> None:
    cfg = camera_denoiser_preset("tiny", music_features="bailando438", camera_format=camera_format)
    model = CameraDenoiser(cfg).eval()
    x, t, pose, music = _inputs(cfg, 3)
    with torch.no_grad():
        y = model(x, t, pose, music)
    assert y.shape == (3, N, cfg.camera_dim)
    assert torch.isfinite(y).all()


def test_encode_plus_denoise_equals_forward(tiny: CameraDenoiser) -> None:
    x, t, pose, music = _inputs(tiny.config, 3)
    kp, km = torch.tensor([True, False, True]), torch.tensor([True, True, False])
    with torch.no_grad():
        full = tiny(x, t, pose, music, kp, km)
        cache = tiny.encode_conditions(pose, music, kp, km)
        split = tiny.denoise(x, t, cache)
    assert torch.equal(full, split)
    # one cache serves every timestep; an int t is the same as a (B,) tensor of it
    with torch.no_grad():
        assert torch.equal(tiny.denoise(x, 7, cache), tiny.denoise(x, torch.full((3,), 7), cache))
        assert not torch.allclose(tiny.denoise(x, 7, cache), tiny.denoise(x, 900, cache))


def test_encode_plus_denoise_equals_forward_in_training_mode() -> None:
    cfg = camera_denoiser_preset("tiny")
    model = CameraDenoiser(cfg).train()
    x, t, pose, music = _inputs(cfg, 2)
    kp = torch.tensor([True, False])
    with torch.random.fork_rng():
        torch.manual_seed(5)
        full = model(x, t, pose, music, kp, None)
    with torch.random.fork_rng():
        torch.manual_seed(5)
        split = model.denoise(x, t, model.encode_conditions(pose, music, kp, None))
    assert torch.equal(full, split)


def test_cache_does_not_depend_on_time_or_sample(tiny: CameraDenoiser) -> None:
    x, t, pose, music = _inputs(tiny.config, 2)
    with torch.no_grad():
        a = tiny.encode_conditions(pose, music)
        b = tiny.encode_conditions(pose.clone(), music.clone())
    assert torch.equal(a.memory, b.memory) and torch.equal(a.hidden, b.hidden)
    assert len(a.keys) == len(a.values) == tiny.config.n_decoder_layers
    assert a.keys[0].shape == (2, tiny.config.n_heads, N, tiny.config.head_dim)


@pytest.mark.parametrize("mode", ["eval", "train"])
def test_null_embeddings_used_exactly_when_dropped(mode: str) -> None:
    cfg = dataclasses.replace(camera_denoiser_preset("tiny"), dropout=0.0)  # train mode without randomness
    model = CameraDenoiser(cfg).train(mode == "train")
    x, t, pose, music = _inputs(cfg, 2)
    other_pose, other_music = pose + 1.0, music * 3.0
    kp, km = torch.tensor([True, False]), torch.tensor([False, True])
    with torch.no_grad():
        base = model(x, t, pose, music, kp, km)
        moved = model(x, t, other_pose, music, kp, km)
        assert not torch.allclose(base[0], moved[0])  # row 0 keeps the dance: it matters
        torch.testing.assert_close(base[1], moved[1], rtol=0, atol=1e-6)  # row 1 dropped it: ignored
        moved = model(x, t, pose, other_music, kp, km)
        torch.testing.assert_close(base[0], moved[0], rtol=0, atol=1e-6)  # row 0 dropped the music
        assert not torch.allclose(base[1], moved[1])
        # the dropped row's pooled vector is built from the null hidden vectors
        cache = model.encode_conditions(pose, music, kp, km)
        p_tokens = model.null_pose_tokens.expand(1, -1, -1)
        m_tokens = model.music_encoder[0](model.music_proj(music[1:2]))
        hm = model.music_pool(m_tokens.mean(1))
        want = model.fuse_hidden(torch.cat([model.null_pose_hidden, hm], -1))
        torch.testing.assert_close(cache.hidden[1:2], want, rtol=1e-5, atol=1e-6)
        mem = model.memory_norm(model.fuse_tokens(torch.cat([p_tokens, m_tokens], -1)))
        torch.testing.assert_close(cache.memory[1:2], mem, rtol=1e-5, atol=1e-5)
        # changing the null tensors changes only the rows that use them
        model.null_pose_tokens.add_(1.0)
        model.null_pose_hidden.add_(1.0)
        after = model(x, t, pose, music, kp, km)
        torch.testing.assert_close(after[0], base[0], rtol=0, atol=1e-6)
        assert not torch.allclose(after[1], base[1])


def test_gradients_reach_every_parameter() -> None:
    cfg = camera_denoiser_preset("tiny")
    model = CameraDenoiser(cfg).train()
    x, t, pose, music = _inputs(cfg, 4)
    kp, km = torch.tensor([True, False, True, False]), torch.tensor([True, True, False, False])
    model(x, t, pose, music, kp, km).square().mean().backward()
    missing = [n for n, p in model.named_parameters() if p.grad is None or not torch.isfinite(p.grad).all()]
    assert not missing
    assert all(p.grad.abs().sum() > 0 for n, p in model.named_parameters())


def test_bad_inputs_raise(tiny: CameraDenoiser) -> None:
    x, t, pose, music = _inputs(tiny.config, 2)
    with pytest.raises(ConfigError, match=r"pose must have shape \(B, 150, 180\)"):
        tiny(x, t, pose[:, :100], music)
    with pytest.raises(ConfigError, match="music has batch 1"):
        tiny(x, t, pose, music[:1])
    with pytest.raises(ConfigError, match=r"x_t must have shape \(B, 150, 8\)"):
        tiny(x[..., :7], t, pose, music)
    with pytest.raises(ConfigError, match="keep_pose must be a"):
        tiny(x, t, pose, music, torch.tensor([True]))
    with pytest.raises(ConfigError, match="t must be a scalar"):
        tiny(x, torch.tensor([1, 2, 3]), pose, music)
    with pytest.raises(ConfigError, match="CameraDenoiserConfig"):
        CameraDenoiser({"d_model": 64})  # type: ignore[arg-type]


def test_tiny_forward_is_fast(tiny: CameraDenoiser) -> None:
    x, t, pose, music = _inputs(tiny.config, 1)
    times = []
    with torch.no_grad():
        tiny(x, t, pose, music)  # warm-up
        for _ in range(3):  # best of three: a shared CI machine is noisy
            start = time.perf_counter()
            tiny(x, t, pose, music)
            times.append(time.perf_counter() - start)
    assert min(times) < 1.0  # ≈ 0.02 s on an idle 2-core CPU


# -- guidance branches and the loop protocol --------------------------------------------------------
def test_branches_match_tiled_encoding(tiny: CameraDenoiser) -> None:
    x, t, pose, music = _inputs(tiny.config, 2)
    kp = torch.tensor([False, False, True, True, True, True])
    km = torch.tensor([False, False, False, False, True, True])
    with torch.no_grad():
        fast = tiny.encode_guided(pose, music)
        slow = tiny.encode_conditions(pose.repeat(3, 1, 1), music.repeat(3, 1, 1), kp, km)
        assert torch.equal(fast.keep_pose, kp) and torch.equal(fast.keep_music, km)
        for a, b in zip([fast.memory, fast.hidden, *fast.keys, *fast.values],
                        [slow.memory, slow.hidden, *slow.keys, *slow.values], strict=True):
            torch.testing.assert_close(a, b, rtol=1e-5, atol=1e-5)
        assert torch.equal(fast.memory[0], fast.memory[1])  # the unconditional rows are one and the same
        out = tiny.denoise(x.repeat(3, 1, 1), t.repeat(3), fast)
        torch.testing.assert_close(out, tiny(x.repeat(3, 1, 1), t.repeat(3), pose.repeat(3, 1, 1),
                                             music.repeat(3, 1, 1), kp, km), rtol=1e-5, atol=1e-5)
    with pytest.raises(ConfigError, match="must have the same shape"):
        tiny.encode_branches(pose, music, kp, km[:4])
    with pytest.raises(ConfigError, match=r"keep_pose must be a \(K·2,\)"):
        tiny.encode_branches(pose, music, kp[:5], km[:5])


def test_condition_cache_select_and_cat(tiny: CameraDenoiser) -> None:
    _, _, pose, music = _inputs(tiny.config, 3)
    with torch.no_grad():
        cache = tiny.encode_conditions(pose, music)
    part = cache.index_select(torch.tensor([2, 0]))
    assert part.batch_size == 2 and torch.equal(part.keys[1][0], cache.keys[1][2])
    joined = ConditionCache.cat([part, cache])
    assert joined.batch_size == 5 and torch.equal(joined.values[0][3], cache.values[0][1])
    with pytest.raises(ConfigError, match="at least one"):
        ConditionCache.cat([])


def test_adapter_runs_the_diffusion_loop_in_one_batch(tiny: CameraDenoiser) -> None:
    loop = pytest.importorskip("choreocam.diffusion.loop")
    from choreocam.diffusion.guidance import SeparatedGuidance
    from choreocam.diffusion.samplers import DDIMSampler
    from choreocam.diffusion.schedules import NoiseSchedule

    adapter = CameraDenoiserAdapter(tiny)
    assert isinstance(adapter, loop.Denoiser)
    _, _, pose, music = _inputs(tiny.config, 2)
    calls: list[int] = []
    real_denoise = tiny.denoise

    def counting(x_t, t, cache):  # noqa: ANN001, ANN202
        calls.append(x_t.shape[0])
        return real_denoise(x_t, t, cache)

    sampler = DDIMSampler(NoiseSchedule.cosine(1000), eta=1.0)
    sampler.set_timesteps(3)
    guidance = SeparatedGuidance(gw1=1.75, gw2=1.0)
    runs = []
    for cache_on, batched in ((True, True), (False, False)):
        tiny.denoise = counting  # type: ignore[method-assign]
        try:
            with torch.no_grad():
                runs.append(loop.sample(adapter, sampler, (2, N, 8), generator=torch.Generator().manual_seed(3),
                                        conditions={"dance": pose, "music": music}, guidance=guidance,
                                        condition_cache=cache_on, batch_branches=batched))
        finally:
            del tiny.denoise
    assert calls[:3] == [6, 6, 6]  # three branches × two windows per step, one call each
    torch.testing.assert_close(runs[0], runs[1], rtol=1e-4, atol=1e-5)  # the naive loop gives the same camera
    with pytest.raises(ConfigError, match="conditions must be exactly"):
        adapter.encode({"dance": pose}, {"dance": torch.ones(2, dtype=torch.bool)})


# -- FLOPs ------------------------------------------------------------------------------------------
def test_flops_per_window() -> None:
    paper = flops_per_window(camera_denoiser_preset("paper", music_features="jukebox"))
    assert paper.forward == paper.encode + paper.denoise
    assert abs(paper.forward - 11.97e9) < 0.01e9  # spec §11: 11.97 GFLOP per 150-frame forward
    assert paper.denoise < 0.6 * paper.forward  # the cached part is over 40 % of a forward
    fact = flops_per_window(camera_denoiser_preset("paper"))
    assert fact.denoise == paper.denoise and fact.encode < paper.encode
    tiny = flops_per_window(camera_denoiser_preset("tiny"))
    assert 0 < tiny.forward < fact.forward / 50


def test_state_dict_and_deepcopy_rebuild_the_same_model(tiny: CameraDenoiser) -> None:
    import copy

    x, t, pose, music = _inputs(tiny.config, 2)
    clone = CameraDenoiser(CameraDenoiserConfig.from_dict(tiny.config.to_dict())).eval()
    clone.load_state_dict(tiny.state_dict())
    twin = copy.deepcopy(tiny)
    assert twin.decoder[0]._rotary[0] is twin.rotary  # the shared rotary table stays shared
    with torch.no_grad():
        want = tiny(x, t, pose, music)
        assert torch.equal(clone(x, t, pose, music), want)
        assert torch.equal(twin(x, t, pose, music), want)
