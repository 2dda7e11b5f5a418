"""Tests of the DanceCamera3D autoregressive baselines (LSTM, FACT-AR) with the diffusion model's encoders."""

from __future__ import annotations

import dataclasses
import json

import pytest
import torch

from choreocam.core.errors import ConfigError, FormatError
from choreocam.models.camera_baselines import (
    BASELINE_KINDS,
    BaselineConditionEncoder,
    CameraBaselineConfig,
    CameraFactAR,
    CameraLSTM,
    baseline_flops_per_window,
    build_camera_baseline,
    camera_baseline_preset,
)
from choreocam.models.camera_denoiser import CameraDenoiser, camera_denoiser_preset

pytestmark = pytest.mark.usefixtures("one_torch_thread")

N = 150
KINDS = list(BASELINE_KINDS)


def _model(kind: str, seed: int = 0, **kw) -> CameraLSTM | CameraFactAR:
    torch.manual_seed(seed)
    return build_camera_baseline(camera_baseline_preset(kind, size="tiny", **kw)).eval()


def _song(cfg: CameraBaselineConfig, frames: int, *, batch: int = 1, seed: int = 0) -> tuple[torch.Tensor, ...]:
    g = torch.Generator().manual_seed(seed)
    pose = torch.rand(batch, frames, cfg.pose_dim, generator=g) * 2 - 1
    music = torch.randn(batch, frames, cfg.music_dim, generator=g)
    camera = 0.5 * torch.sin(torch.linspace(0, 6, frames)[None, :, None] + torch.arange(cfg.camera_dim)
                             + torch.rand(batch, 1, 1, generator=g) * 6)
    return camera, pose, music


def _count(config: CameraBaselineConfig) -> int:
    with torch.device("meta"):
        return sum(p.numel() for p in build_camera_baseline(config).parameters())


# -- configuration ---------------------------------------------------------------------------------------------
def test_presets_and_round_trip() -> None:
    lstm, fact = camera_baseline_preset("lstm"), camera_baseline_preset("fact-ar", music_features="jukebox")
    assert (lstm.kind, lstm.d_model, lstm.n_heads, lstm.ffn_dim, lstm.n_decoder_layers) == ("lstm", 512, 8, 1024, 3)
    assert (lstm.n_pose_encoder_layers, lstm.n_music_encoder_layers, lstm.seq_len, lstm.seed_frames) == (2, 2, 150, 75)
    assert (fact.kind, fact.n_decoder_layers, fact.music_dim, fact.loss_start, lstm.loss_start) == ("fact-ar", 8,
                                                                                                     4800, 75, 0)
    tiny = camera_baseline_preset("fact-ar", size="tiny", camera_format="centric")
    assert (tiny.d_model, tiny.n_heads, tiny.n_decoder_layers, tiny.n_pose_encoder_layers, tiny.camera_dim) == (
        64, 2, 1, 1, 7)
    for cfg in (lstm, fact, tiny):
        assert CameraBaselineConfig.from_dict(json.loads(json.dumps(cfg.to_dict()))) == cfg
    # the encoders are the diffusion model's (same widths, layers, dropout, rotary base)
    enc, den = lstm.encoder_config(), camera_denoiser_preset("paper")
    for f in ("d_model", "n_heads", "ffn_dim", "n_pose_encoder_layers", "n_music_encoder_layers", "dropout",
              "seq_len", "pose_dim", "rotary_theta", "layer_norm_eps"):
        assert getattr(enc, f) == getattr(den, f), f


@pytest.mark.parametrize(("changes", "match"), [
    ({"kind": "gru"}, "kind must be one of lstm, fact-ar"),
    ({"music_features": "mfcc"}, "music_features must be one of"),
    ({"camera_format": "euler"}, "camera_format must be 'polar' or 'centric'"),
    ({"d_model": 63}, "d_model must be even"),
    ({"n_heads": 3}, "n_heads=3 does not divide d_model=512"),
    ({"n_decoder_layers": 0}, "n_decoder_layers must be a positive integer"),
    ({"seed_frames": 148}, "seed_frames must be below seq_len - 2 = 148"),
    ({"dropout": 1.0}, r"dropout must be in \[0, 1\)"),
    ({"rotary_theta": 1.0}, "rotary_theta must be > 1"),
    ({"layer_norm_eps": float("nan")}, "layer_norm_eps must be a positive finite number"),
])
def test_bad_configs_raise(changes: dict, match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        dataclasses.replace(CameraBaselineConfig(), **changes)


def test_bad_presets_dicts_and_builders() -> None:
    with pytest.raises(ConfigError, match="unknown camera baseline 'gru'"):
        camera_baseline_preset("gru")
    with pytest.raises(ConfigError, match="unknown camera baseline size 'huge'"):
        camera_baseline_preset("lstm", size="huge")
    with pytest.raises(FormatError, match=r"unknown CameraBaselineConfig fields \['heads'\]"):
        CameraBaselineConfig.from_dict({"heads": 4})
    with pytest.raises(FormatError, match="must be a JSON object"):
        CameraBaselineConfig.from_dict([1, 2])
    with pytest.raises(ConfigError, match="needs a CameraBaselineConfig"):
        build_camera_baseline(camera_denoiser_preset("tiny"))
    with pytest.raises(ConfigError, match="CameraLSTM needs a config of kind 'lstm', got 'fact-ar'"):
        CameraLSTM(camera_baseline_preset("fact-ar", size="tiny"))


def test_paper_parameter_counts() -> None:
    assert _count(camera_baseline_preset("lstm")) == 16_408_584
    assert _count(camera_baseline_preset("lstm", music_features="jukebox")) == 18_848_264
    assert _count(camera_baseline_preset("fact-ar")) == 34_293_768
    assert _count(camera_baseline_preset("fact-ar", music_features="jukebox")) == 36_733_448
    # the LSTM: 3 layers of 4·512·(in + 512) weights + 2·4·512 biases, in = 1024 then 512
    with torch.device("meta"):
        lstm = build_camera_baseline(camera_baseline_preset("lstm")).lstm
    assert sum(p.numel() for p in lstm.parameters()) == 4 * 512 * (1536 + 1024 + 1024) + 3 * 2 * 4 * 512


def test_encoder_is_the_diffusion_models_encoder() -> None:
    """With the denoiser's weights, the baseline encoder gives Linear(2d → d)(concat(encode_pose, encode_music))."""
    torch.manual_seed(0)
    den = CameraDenoiser(camera_denoiser_preset("tiny")).eval()
    cfg = dataclasses.replace(camera_baseline_preset("lstm", size="tiny"), n_heads=4)
    model = build_camera_baseline(cfg).eval()
    names = {"pose_proj": "pose_proj", "pose_encoder": "pose_encoder", "music_proj": "music_proj",
             "music_encoder": "music_encoder", "fuse": "fuse_tokens"}
    state = {k: v for k, v in den.state_dict().items()}
    enc_state = {}
    for key in model.encoder.state_dict():
        head, rest = key.split(".", 1)
        enc_state[key] = state[f"{names[head]}.{rest}"]
    model.encoder.load_state_dict(enc_state, strict=True)
    assert isinstance(model.encoder, BaselineConditionEncoder)
    _, pose, music = _song(cfg, N, batch=2)
    want = den.fuse_tokens(torch.cat([den.encode_pose(pose), den.encode_music(music)], dim=-1))
    torch.testing.assert_close(model.encode(pose, music), want)


# -- teacher forcing ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("camera_format", ["polar", "centric"])
def test_shapes(kind: str, camera_format: str) -> None:
    model = _model(kind, camera_format=camera_format)
    cam, pose, music = _song(model.config, N, batch=3)
    out = model(cam[..., : model.config.camera_dim], pose, music)
    assert out.shape == (3, N, model.config.camera_dim) and torch.isfinite(out).all()


@pytest.mark.parametrize("kind", KINDS)
def test_teacher_forcing_is_causal(kind: str) -> None:
    """Prediction f depends only on camera frames < f: changing frame k changes nothing at f ≤ k."""
    model = _model(kind)
    cam, pose, music = _song(model.config, N)
    base = model(cam, pose, music)
    for k in (0, 40, 75, 148):
        changed = cam.clone()
        changed[:, k] += 0.7
        out = model(changed, pose, music)
        torch.testing.assert_close(out[:, : k + 1], base[:, : k + 1], rtol=0, atol=1e-6)
        assert (out[:, k + 1] - base[:, k + 1]).abs().max() > 1e-5  # the next frame does see it
    changed = cam.clone()
    changed[:, -1] += 0.7  # the last frame is never read
    torch.testing.assert_close(model(changed, pose, music), base, rtol=0, atol=0)


@pytest.mark.parametrize("kind", KINDS)
def test_gradients_reach_every_parameter(kind: str) -> None:
    model = _model(kind).train()
    cam, pose, music = _song(model.config, N, batch=2)
    model(cam, pose, music)[:, model.config.loss_start:].square().mean().backward()
    assert [k for k, p in model.named_parameters() if p.grad is None or not p.grad.abs().sum() > 0] == []


@pytest.mark.parametrize("kind", KINDS)
def test_bad_inputs_raise(kind: str) -> None:
    model = _model(kind)
    cam, pose, music = _song(model.config, N)
    with pytest.raises(ConfigError, match=r"camera_in must have shape \(B, 150, 8\), got \(1, 149, 8\)"):
        model(cam[:, 1:], pose, music)
    with pytest.raises(ConfigError, match=r"music must have shape \(1, 150, 35\), got \(1, 150, 34\)"):
        model(cam, pose, music[..., 1:])
    with pytest.raises(ConfigError, match="pose must be a tensor, got ndarray"):
        model(cam, pose.numpy(), music)
    with pytest.raises(ConfigError, match=r"music must have shape \(1, 149, 35\)"):
        model.generate(pose[:, 1:], music)
    with pytest.raises(ConfigError, match=r"seed_camera must have shape \(1, F, 8\)"):
        model.generate(pose, music, seed_camera=cam[..., :7])
    with pytest.raises(ConfigError, match="clip must be a positive finite number or None"):
        model.generate(pose, music, clip=0)
    with pytest.raises(ConfigError, match="pose must be floating point"):
        model.generate(pose.long(), music)
    if kind == "fact-ar":
        with pytest.raises(ConfigError, match="CameraFactAR: seed_camera needs at least 75 frames, got 74"):
            model.generate(pose, music, seed_camera=cam[:, :74])


# -- autoregressive generation -------------------------------------------------------------------------------------
def test_lstm_generation_equals_teacher_forcing_on_its_own_output() -> None:
    model = _model("lstm")
    cam, pose, music = _song(model.config, N)
    y = model.generate(pose, music)
    torch.testing.assert_close(model(y, pose, music).clamp(-1, 1), y, rtol=0, atol=2e-5)
    seeded = model.generate(pose, music, seed_camera=cam[:, :40])
    assert torch.equal(seeded[:, :40], cam[:, :40])
    torch.testing.assert_close(model(seeded, pose, music)[:, 40:].clamp(-1, 1), seeded[:, 40:], rtol=0, atol=2e-5)
    assert (seeded[:, 40:] - y[:, 40:]).abs().max() > 1e-4  # the seed steers what follows


def test_fact_generation_equals_teacher_forcing_in_every_context() -> None:
    """Whole-song FACT-AR (700 frames): contexts at 0, 75, …, 525 and one aligned to the end (550); in each,
    the teacher-forced prediction on the generated camera reproduces the frames that context generated."""
    model = _model("fact-ar")
    cam, pose, music = _song(model.config, 700)
    y = model.generate(pose, music, seed_camera=cam[:, :75])
    assert torch.equal(y[:, :75], cam[:, :75])
    contexts = [(s, s + 75) for s in range(0, 526, 75)] + [(550, 675)]  # (start, first generated frame)
    for s, g in contexts:
        pred = model(y[:, s:s + N], pose[:, s:s + N], music[:, s:s + N]).clamp(-1, 1)
        torch.testing.assert_close(pred[:, g - s:], y[:, g:s + N], rtol=0, atol=2e-5, msg=f"context {s}")
    last = model(y[:, 550:], pose[:, 550:], music[:, 550:]).clamp(-1, 1)
    assert (last[:, 75:125] - y[:, 625:675]).abs().max() > 1e-5  # those frames came from the previous context


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("frames", [100, 150, 151, 700])
def test_whole_song_lengths(kind: str, frames: int) -> None:
    model = _model(kind)
    cam, pose, music = _song(model.config, frames, batch=2)
    seed = cam[:, :75]
    y = model.generate(pose, music, seed_camera=seed)
    assert y.shape == (2, frames, 8) and torch.isfinite(y).all() and y.abs().max() <= 1
    assert torch.equal(y[:, :75], seed)
    # causal in time: a song's first window is generated as if the song ended there
    if frames >= N:
        short = model.generate(pose[:, :N], music[:, :N], seed_camera=seed)
        torch.testing.assert_close(y[:, :N], short, rtol=0, atol=1e-5)
    # batching songs is exact: each song alone gives the same camera
    alone = model.generate(pose[1:], music[1:], seed_camera=seed[1:])
    torch.testing.assert_close(alone, y[1:], rtol=0, atol=1e-5)


def test_unseeded_defaults_and_tiny_songs() -> None:
    fact, lstm = _model("fact-ar"), _model("lstm")
    _, pose, music = _song(fact.config, 200)
    y = fact.generate(pose, music)
    assert torch.equal(y[:, :75], torch.zeros(1, 75, 8))  # the documented default seed: mid-range
    assert y[:, 75:].abs().max() > 0
    assert torch.equal(fact.generate(pose[:, :50], music[:, :50]), torch.zeros(1, 50, 8))
    one = lstm.generate(pose[:, :1], music[:, :1])
    assert one.shape == (1, 1, 8)
    held = lstm.generate(pose[:, :1].expand(-1, N, -1), music[:, :1].expand(-1, N, -1))  # short songs hold
    torch.testing.assert_close(one, held[:, :1])  # their last frame to fill the condition window
    unclipped = lstm.generate(pose, music, clip=None)
    assert unclipped.shape == (1, 200, 8)


@pytest.mark.parametrize("kind", KINDS)
def test_generation_restores_training_mode(kind: str) -> None:
    model = _model(kind).train()
    _, pose, music = _song(model.config, 160)
    a = model.generate(pose, music)
    assert model.training
    torch.testing.assert_close(a, model.eval().generate(pose, music))  # dropout off while generating


# -- cost --------------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("kind", KINDS)
def test_flops_per_window(kind: str) -> None:
    cfg = camera_baseline_preset(kind, size="tiny")
    flops = baseline_flops_per_window(cfg)
    assert flops.encode > 0 and flops.forward > flops.encode and flops.train == 3 * flops.forward
    assert flops.generated_frames == (150 if kind == "lstm" else 75)
    assert 0.8 * flops.forward < flops.generate < 1.2 * flops.forward  # caching: no more work than teacher forcing


def test_fact_attention_cost_per_frame_is_bounded(monkeypatch: pytest.MonkeyPatch) -> None:
    """Every attention call of whole-song FACT-AR generation sees at most N keys and, after each context's
    prefill, one query: the self-attention cache makes a frame's cost independent of the song's length."""
    model = _model("fact-ar")
    _, pose, music = _song(model.config, 700)
    calls = []
    sdpa = torch.nn.functional.scaled_dot_product_attention

    def spy(q, k, v, **kw):
        calls.append((q.shape[-2], k.shape[-2]))
        return sdpa(q, k, v, **kw)

    monkeypatch.setattr(torch.nn.functional, "scaled_dot_product_attention", spy)
    model.generate(pose, music)
    decoder = [c for c in calls if c[1] <= N and c[0] != N]  # encoder self-attention runs on whole windows
    assert max(k for _, k in calls) == N
    assert sum(q for q, _ in decoder if q > 1) == 2 * (8 * 76 + 125 + 1)  # 9 prefills (self- and cross-attn)
    assert sum(1 for q, _ in decoder if q == 1) == 2 * (700 - 75 - 9)  # then one query per generated frame


def test_state_dict_rebuilds_the_same_model() -> None:
    for kind in KINDS:
        a = _model(kind, seed=1)
        b = _model(kind, seed=2)
        b.load_state_dict(a.state_dict(), strict=True)
        _, pose, music = _song(a.config, 160)
        assert torch.equal(a.generate(pose, music), b.generate(pose, music))
