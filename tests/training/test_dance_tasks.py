"""The dance training tasks (VAE, latent diffusion with a frozen VAE, EDGE) and their sampling helpers.

Tiny presets on a synthetic ChoreoSpectrum3D folder (the real dataset code) and in-memory EDGE windows."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from choreocam.audio.aistpp import AISTPP_GENRES
from choreocam.core.errors import ConfigError, FormatError
from choreocam.data.aistpp import DanceWindow
from choreocam.data.choreospectrum import (
    ChoreoSpectrumDataset,
    write_choreospectrum_sequence,
    write_choreospectrum_split,
)
from choreocam.data.normalize import MinMaxNormalizer, ZScoreNormalizer
from choreocam.data.representations import EDGE_151, encode_enchantdance219
from choreocam.data.windows import WindowSpec
from choreocam.diffusion import KnownSamples
from choreocam.models.dance_denoiser import LatentDenoiser, latent_denoiser_preset
from choreocam.models.dance_vae import DanceVAE, dance_vae_preset
from choreocam.models.edge_denoiser import EdgeDenoiser, edge_denoiser_preset
from choreocam.training.config import TrainConfig
from choreocam.training.dance_tasks import (
    DanceLatentModel,
    DanceVAETask,
    DanceVAETaskConfig,
    DanceWindowBatches,
    EdgeTask,
    EdgeTaskConfig,
    LatentDiffusionTask,
    LatentTaskConfig,
    LatentWindowBatches,
    aistpp_genre_map,
    dance_vae_report,
    edge_model_report,
    fit_motion_normalizer,
    latent_dance_sampler,
    latent_diffusion_report,
    load_dance_vae,
    load_edge_dance,
    load_latent_dance,
    sample_edge_dance,
    sample_latent_dance,
)
from choreocam.training.engine import fit

GENRES = {"pop": 0, "ballet": 1, "latin": 2, "house": 3}


@pytest.fixture(scope="module")
def cs3d(tmp_path_factory) -> ChoreoSpectrumDataset:
    """Six synthetic 200-frame ChoreoSpectrum3D items (smooth motion, 16-d music), genre from the name, cut into
    40-frame windows (short, for speed)."""
    root = tmp_path_factory.mktemp("cs3d")
    g = np.random.default_rng(7)
    names = []
    for i, genre in enumerate(["pop", "ballet", "latin", "house", "pop", "house"]):
        tt = np.linspace(0, 1, 200)[:, None, None]
        poses = 0.3 * np.sin(6 * tt + g.uniform(0, 6, (1, 24, 3)))
        trans = np.concatenate([np.sin(3 * tt[:, 0]), 0.9 + 0.05 * tt[:, 0], np.cos(2 * tt[:, 0])], axis=1)
        name = f"{genre}_{i:03d}"
        write_choreospectrum_sequence(root, name, motion_219=encode_enchantdance219(poses, trans).astype(np.float32),
                                      features=g.normal(size=(200, 16)).astype(np.float32))
        names.append(name)
    write_choreospectrum_split(root, "train", names)
    return ChoreoSpectrumDataset(root, split="train", window=WindowSpec(40, 40, fps=20.0),
                                 genre_of=lambda n: GENRES[n.split("_")[0]])


def _train_cfg(**kw) -> TrainConfig:
    base = dict(batch_size=2, max_steps=2, accelerator="cpu", devices=1, log_every=1, checkpoint_every=2,
                val_every=None, seed=3, optimizer="adamw", loggers=("csv",))
    base.update(kw)
    return TrainConfig(**base)


def test_genre_map_and_configs():
    m = aistpp_genre_map()
    assert len(m) == len(AISTPP_GENRES) == 10
    assert m[AISTPP_GENRES.index("HO")] == 3 and sum(m) == 3  # house → house, everything else → pop
    cfgs = [DanceVAETaskConfig(model=dance_vae_preset("tiny"), reconstruction="l2", fk_weight=0.5),
            LatentTaskConfig(denoiser=latent_denoiser_preset("tiny"), genre_map=m),
            EdgeTaskConfig(model=edge_denoiser_preset("edge-tiny", music_features="fact35"), fk_space="raw")]
    for cfg in cfgs:
        assert type(cfg).from_dict(cfg.to_dict()) == cfg
    with pytest.raises(FormatError, match="unknown LatentTaskConfig fields"):
        LatentTaskConfig.from_dict({"lr": 1})
    with pytest.raises(ConfigError, match="reconstruction"):
        DanceVAETaskConfig(reconstruction="l1")  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match="FK loss needs 219-d"):
        DanceVAETaskConfig(model=dance_vae_preset("tiny", input_dim=100), fk_weight=1.0)
    with pytest.raises(ConfigError, match="null embeddings"):
        LatentTaskConfig(denoiser=latent_denoiser_preset("release"))
    with pytest.raises(ConfigError, match="genre_map"):
        LatentTaskConfig(genre_map=(0, 4))
    with pytest.raises(ConfigError, match="music_drop"):
        EdgeTaskConfig(music_drop=1.5)
    with pytest.raises(ConfigError, match="151-d"):
        EdgeTaskConfig(model=edge_denoiser_preset("edge-tiny", motion_dim=150))
    with pytest.raises(ConfigError, match="fk_space='raw' needs the normalizer"):
        EdgeTask(EdgeTaskConfig(model=edge_denoiser_preset("edge-tiny"), fk_space="raw"))


def test_reports():
    """(The paper presets' counts and FLOPs are checked in tests/models; here the reports' bookkeeping.)"""
    vae_cfg = dance_vae_preset("tiny")
    vae = dance_vae_report(vae_cfg, n_frames=60)
    with torch.device("meta"):
        n_vae = sum(p.numel() for p in DanceVAE(vae_cfg).parameters())
    assert vae["parameters"] == vae["trainable_parameters"] == n_vae and vae["n_frames"] == 60
    assert vae["forward_flops"] == vae["encode_flops"] + vae["decode_flops"] and vae["train_flops"] == 3 * vae[
        "forward_flops"]
    lat = latent_diffusion_report(latent_denoiser_preset("tiny"), vae_config=vae_cfg, n_frames=60)
    assert lat["parameters"] == lat["trainable_parameters"] + n_vae and lat["vae_parameters"] == n_vae
    assert lat["forward_flops"] == lat["encode_flops"] + lat["denoise_flops"] > 0
    assert lat["decode_flops"] == vae["decode_flops"]
    edge = edge_model_report(edge_denoiser_preset("edge-tiny", seq_len=30))
    assert edge["seq_len"] == 30 and edge["forward_flops"] == edge["encode_flops"] + edge["denoise_flops"]


def test_vae_task_masks_padded_frames_and_uses_every_parameter(cs3d):
    torch.manual_seed(0)
    task = DanceVAETask(DanceVAETaskConfig(model=dance_vae_preset("tiny"), velocity_weight=1.0, fk_weight=1.0))
    batch = DanceWindowBatches(cs3d).get_batch([0, 1])
    out = task(batch)
    assert set(out.terms) == {"reconstruction", "kl", "velocity", "fk"} and torch.isfinite(out.total)
    out.total.backward()
    assert [k for k, p in task.model.named_parameters() if p.grad is None] == []
    task.eval()  # deterministic: no dropout; z is still drawn, so fix the seed
    mask = torch.ones(2, 40, dtype=torch.bool)
    mask[1, 25:] = False
    junk = dict(batch, mask=mask)
    junk["motion"] = batch["motion"].clone()
    junk["motion"][1, 25:] = 100.0
    torch.manual_seed(1)
    a = task(dict(batch, mask=mask))
    torch.manual_seed(1)
    b = task(junk)
    for k in a.terms:
        torch.testing.assert_close(a.terms[k], b.terms[k])


def test_edge_losses_known_answers():
    task = EdgeTask(EdgeTaskConfig(model=edge_denoiser_preset("edge-tiny", music_features="fact35")))
    x = torch.zeros(1, 150, 151)
    x[..., EDGE_151.rotations] = torch.tensor([1.0, 0, 0, 0, 1, 0]).repeat(24)  # identity rotations
    x[..., EDGE_151.contacts] = -1.0
    terms = task.losses(x, x)
    assert all(float(v) == 0.0 for v in terms.values())
    moving = x.clone()
    moving[..., 4] = 0.1 * torch.arange(150.0)  # root x moves 0.1 per frame
    moving[..., EDGE_151.contacts] = 1.0  # and every foot claims contact
    terms = task.losses(moving, moving)
    assert float(terms["simple"]) == 0.0 and float(terms["fk"]) == 0.0
    torch.testing.assert_close(terms["foot"], torch.tensor(0.01 * 149 / 150 / 3))
    shifted = moving.clone()
    shifted[..., 6] += 0.5  # a constant root offset: joints move, velocities do not
    terms = task.losses(shifted, moving)
    torch.testing.assert_close(terms["fk"], torch.tensor(0.25 / 3))
    assert float(terms["velocity"]) == 0.0


def _edge_windows(n: int, seed: int = 0) -> list[DanceWindow]:
    g = torch.Generator().manual_seed(seed)
    out = []
    for i in range(n):
        motion = torch.rand(30, 151, generator=g) * 0.2
        motion[:, EDGE_151.contacts] = (torch.rand(30, 4, generator=g) < 0.5).float()
        out.append(DanceWindow(motion=motion, music=torch.randn(30, 35, generator=g), genre=-1, sequence=i, start=0))
    return out


def test_edge_fit_checkpoint_and_sampling(tmp_path: Path):
    windows = _edge_windows(4)
    norm = fit_motion_normalizer(windows)
    assert isinstance(norm, MinMaxNormalizer) and norm.n_channels == 151
    torch.manual_seed(2)
    task = EdgeTask(EdgeTaskConfig(model=edge_denoiser_preset("edge-tiny", music_features="fact35", seq_len=30)),
                    normalizer=norm)
    res = fit(task, DanceWindowBatches(windows), None, _train_cfg(), tmp_path / "edge")
    assert res.step == 2 and np.isfinite([r["train/loss"] for r in res.history if "train/loss" in r]).all()
    model, norm2, meta = load_edge_dance(tmp_path / "edge", ema=False)
    assert isinstance(model, EdgeDenoiser) and norm2 == norm and meta["step"] == 2
    assert EdgeTaskConfig.from_dict(meta["task"]) == task.config
    music = torch.stack([w.music for w in windows[:2]])
    kw = dict(steps=2, normalizer=norm)
    a = sample_edge_dance(res.task.model, music, generator=torch.Generator().manual_seed(4), **kw)
    b = sample_edge_dance(model, music, generator=torch.Generator().manual_seed(4), **kw)
    torch.testing.assert_close(a, b)
    assert a.shape == (2, 30, 151)
    lo, hi = torch.as_tensor(norm.data_min), torch.as_tensor(norm.data_max)
    assert bool(((a >= lo - 1e-5) & (a <= hi + 1e-5)).all())  # de-normalised from the clamped x̂₀
    known = torch.zeros(2, 30, 151)
    mask = torch.zeros(2, 30, 151, dtype=torch.bool)
    mask[:, :10] = True  # the first 10 frames are given (in-betweening)
    c = sample_edge_dance(model, music, steps=2, inpaint=KnownSamples(known, mask), generator=torch.Generator())
    assert torch.equal(c[:, :10], known[:, :10])
    with pytest.raises(FormatError, match="not a dance_vae"):
        load_dance_vae(tmp_path / "edge")


def test_vae_then_latent_diffusion_with_a_frozen_vae(tmp_path: Path, cs3d):
    data = DanceWindowBatches(cs3d)
    torch.manual_seed(3)
    vae_task = DanceVAETask(DanceVAETaskConfig(model=dance_vae_preset("tiny")))
    res = fit(vae_task, data, None, _train_cfg(), tmp_path / "vae")
    vae, norm, meta = load_dance_vae(tmp_path / "vae", ema=False)
    assert norm is None and meta["step"] == 2 and isinstance(vae, DanceVAE)
    x = data.get_batch([0, 1])["motion"]
    torch.testing.assert_close(vae.encode(x)[0], res.task.model.eval().encode(x)[0])

    cfg = LatentTaskConfig(denoiser=latent_denoiser_preset("tiny"), music_drop=0.5, genre_drop=0.5)
    task = LatentDiffusionTask(cfg, vae)
    before = {k: v.clone() for k, v in vae.state_dict().items()}
    trainable = {k for k, p in task.named_parameters() if p.requires_grad}
    assert trainable and all(k.startswith("model.denoiser.") for k in trainable)
    task.train()
    assert task.model.denoiser.training and not task.model.vae.training
    res = fit(task, data, None, _train_cfg(), tmp_path / "latent")
    for k, v in res.task.model.vae.state_dict().items():
        assert torch.equal(v, before[k]), k  # the frozen VAE is untouched
    model, _, meta = load_latent_dance(tmp_path / "latent", ema=False)  # self-contained: the VAE is inside
    assert isinstance(model, DanceLatentModel) and meta["n_genres"] == 4
    for k, v in before.items():
        assert torch.equal(model.vae.state_dict()[k], v)
    music = data.get_batch([2, 3])["music"]
    genre = torch.tensor([1, -1])
    g = dict(generator=torch.Generator().manual_seed(6))
    a = sample_latent_dance(res.task.model, music, genre, steps=3, **g)
    b = sample_latent_dance(model, music, genre, steps=3, generator=torch.Generator().manual_seed(6))
    c = sample_latent_dance(model, music, genre, steps=3, generator=torch.Generator().manual_seed(6),
                            backend="native")
    torch.testing.assert_close(a.motion, b.motion)
    torch.testing.assert_close(b.latents, c.latents, atol=1e-4, rtol=1e-4)  # diffusers ≡ our DDIM
    assert a.motion.shape == (2, 40, 219) and a.latents.shape == (2, 1, 32)
    plain = sample_latent_dance(model, music, None, steps=3, guidance=1.0, generator=torch.Generator().manual_seed(6))
    assert not torch.allclose(plain.latents, b.latents)
    known = torch.zeros(2, 1, 32)
    mask = torch.zeros(2, 1, 32, dtype=torch.bool)
    mask[0] = True
    d = sample_latent_dance(model, music, genre, steps=3, inpaint=KnownSamples(known, mask),
                            generator=torch.Generator().manual_seed(6), n_frames=50)
    assert torch.equal(d.latents[0], known[0]) and d.motion.shape == (2, 50, 219)


def test_latent_task_inputs_and_sampler_grid():
    torch.manual_seed(4)
    vae = DanceVAE(dance_vae_preset("tiny"))
    with pytest.raises(ConfigError, match="latent is"):
        LatentDiffusionTask(LatentTaskConfig(denoiser=latent_denoiser_preset("tiny", n_latent_tokens=2)), vae)
    cfg = LatentTaskConfig(denoiser=latent_denoiser_preset("tiny"), genre_map=aistpp_genre_map())
    task = LatentDiffusionTask(cfg, vae)
    assert task._genres(torch.tensor([5, 0, -1]), 3, torch.device("cpu")).tolist() == [3, 0, -1]
    with pytest.raises(ConfigError, match="exceed the genre_map"):
        task._genres(torch.tensor([10]), 1, torch.device("cpu"))
    with pytest.raises(ConfigError, match="lacks 'music'"):
        task({"motion": torch.zeros(1, 20, 219)})
    assert latent_dance_sampler(50).timesteps[:2] == (981, 961) and latent_dance_sampler(50).timesteps[-1] == 1
    assert latent_dance_sampler(50, backend="native").timesteps == latent_dance_sampler(50).timesteps
    with pytest.raises(ConfigError, match="backend"):
        latent_dance_sampler(5, backend="jax")  # type: ignore[arg-type]
    model = DanceLatentModel(vae, task.model.denoiser)
    with pytest.raises(ConfigError, match="guidance must be"):
        sample_latent_dance(model, torch.zeros(1, 10, 16), guidance=float("nan"))


def test_cached_latents_give_the_same_loss_and_validate(cs3d):
    torch.manual_seed(5)
    vae = DanceVAE(dance_vae_preset("tiny"))
    norm = fit_motion_normalizer(cs3d, kind="zscore")
    assert isinstance(norm, ZScoreNormalizer)
    vae.train()
    cached = LatentWindowBatches(cs3d, vae, normalizer=norm, chunk=2)
    assert vae.training  # restored
    assert len(cached) == len(cs3d) and cached.mean.shape == (len(cs3d), 1, 32)
    plain = DanceWindowBatches(cs3d)
    idx = [3, 0, 4]
    b = cached.get_batch(idx)
    assert set(b) == {"latent_mean", "latent_logvar", "motion", "music", "genre"}
    ref = plain.get_batch(idx)
    torch.testing.assert_close(b["music"], ref["music"])
    torch.testing.assert_close(b["motion"], ref["motion"])
    with torch.no_grad():
        mu, logvar = vae.eval().encode(norm.transform(ref["motion"]))
    torch.testing.assert_close(b["latent_mean"], mu, atol=1e-5, rtol=1e-5)
    torch.testing.assert_close(b["latent_logvar"], logvar, atol=1e-5, rtol=1e-5)
    task = LatentDiffusionTask(LatentTaskConfig(denoiser=latent_denoiser_preset("tiny")), vae, normalizer=norm)
    torch.manual_seed(9)
    loss_cached = task(b).total
    torch.manual_seed(9)
    loss_plain = task(ref).total  # the same RNG draws: the same targets, timesteps, noise and drops
    torch.testing.assert_close(loss_cached, loss_plain, atol=1e-5, rtol=1e-5)
    assert cached[1]["latent_mean"].shape == (1, 32)
    with pytest.raises(ConfigError, match=r"'latent_mean' must be \(B, 1, 32\)"):
        task({**b, "latent_mean": torch.zeros(3, 2, 32)})
    with pytest.raises(ConfigError, match="lacks 'music'"):
        task({k: v for k, v in b.items() if k != "music"})
    with pytest.raises(ConfigError, match="needs a DanceVAE"):
        LatentWindowBatches(cs3d, task.model.denoiser)  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match="chunk must be"):
        LatentWindowBatches(cs3d, vae, chunk=0)
    with pytest.raises(ConfigError, match="is empty"):
        LatentWindowBatches([], vae)


def _oracle(task: LatentDiffusionTask, z0: torch.Tensor, prediction: str):  # noqa: ANN202
    """A denoiser forward that outputs the exact ε, v = √ᾱ·ε − √(1−ᾱ)·z₀ or z₀ of its noised input of ``z0``."""
    alphas = task.schedule.alphas_cumprod

    def forward(z_t, t, *args):  # noqa: ANN001, ANN202
        a = alphas[t].to(z_t.dtype).view(-1, 1, 1)
        eps = (z_t - a.sqrt() * z0) / (1 - a).sqrt()
        return {"eps": eps, "v": a.sqrt() * eps - (1 - a).sqrt() * z0, "x0": z0}[prediction]

    return forward


@pytest.mark.parametrize("prediction", ["eps", "v", "x0"])
def test_latent_loss_is_zero_for_the_true_target_of_each_prediction(prediction, monkeypatch):
    """A denoiser that outputs the exact ε, v = √ᾱ·ε − √(1−ᾱ)·z₀ or z₀ of its input gets loss 0; zeros do not."""
    torch.manual_seed(6)
    vae = DanceVAE(dance_vae_preset("tiny"))
    cfg = LatentTaskConfig(denoiser=latent_denoiser_preset("tiny", prediction=prediction), latent_target="mean")
    task = LatentDiffusionTask(cfg, vae)
    mu = torch.randn(4, 1, 32)
    batch = {"latent_mean": mu, "latent_logvar": torch.full_like(mu, -30.0), "music": torch.randn(4, 10, 16),
             "genre": torch.tensor([0, 1, 2, 3])}
    monkeypatch.setattr(task.model.denoiser, "forward", _oracle(task, mu, prediction))
    out = task(batch)
    assert set(out.terms) == {f"{prediction}_mse"} and float(out.total) < 1e-8
    monkeypatch.setattr(task.model.denoiser, "forward", lambda z_t, *a: torch.zeros_like(z_t))
    assert float(task(batch).total) > 0.1


@pytest.mark.parametrize("prediction", ["eps", "v", "x0"])
def test_latent_decoded_losses_known_answer(prediction, monkeypatch):
    """With the exact target of each prediction, ẑ₀ = μ, so the decoded terms are the frozen VAE's own
    reconstruction and velocity errors of the window; gradients reach the denoiser only."""
    torch.manual_seed(8)
    vae = DanceVAE(dance_vae_preset("tiny")).eval()
    cfg = LatentTaskConfig(denoiser=latent_denoiser_preset("tiny", prediction=prediction), latent_target="mean",
                           decoded_weight=0.5, decoded_velocity_weight=2.0)
    task = LatentDiffusionTask(cfg, vae)
    x = torch.randn(3, 12, 219)
    with torch.no_grad():
        mu, logvar = vae.encode(x)
        x_hat = vae.decode(mu, 12)
    rec = float(((x_hat - x) ** 2).mean())
    vel = float((((x_hat[:, 1:] - x_hat[:, :-1]) - (x[:, 1:] - x[:, :-1])) ** 2).mean())
    batch = {"latent_mean": mu, "latent_logvar": logvar, "motion": x, "music": torch.randn(3, 12, 16),
             "genre": torch.tensor([0, 1, 2])}
    monkeypatch.setattr(task.model.denoiser, "forward", _oracle(task, mu, prediction))
    out = task(batch)
    assert set(out.terms) == {f"{prediction}_mse", "decoded", "decoded_velocity"}
    assert float(out.terms[f"{prediction}_mse"]) < 1e-8
    assert float(out.terms["decoded"]) == pytest.approx(rec, rel=1e-3)
    assert float(out.terms["decoded_velocity"]) == pytest.approx(vel, rel=1e-3)
    assert float(out.total) == pytest.approx(0.5 * rec + 2.0 * vel, rel=1e-3)
    monkeypatch.undo()
    out = task(batch)  # the real denoiser: the decoded terms backpropagate into it, never into the frozen VAE
    out.total.backward()
    assert all(p.grad is None for p in task.model.vae.parameters())
    assert any(p.grad is not None and float(p.grad.abs().sum()) > 0 for p in task.model.denoiser.parameters())
    with torch.no_grad():  # the plain motion batch (encoded in the task) decodes the same way
        assert set(task({"motion": x, "music": batch["music"], "genre": batch["genre"]}).terms) == set(out.terms)


def test_latent_decoded_losses_validate():
    for name in ("decoded_weight", "decoded_velocity_weight"):
        with pytest.raises(ConfigError, match=f"LatentTaskConfig.{name}"):
            LatentTaskConfig(**{name: -1.0})
    assert not LatentTaskConfig().decodes and LatentTaskConfig(decoded_velocity_weight=1.0).decodes
    vae = DanceVAE(dance_vae_preset("tiny"))
    task = LatentDiffusionTask(LatentTaskConfig(denoiser=latent_denoiser_preset("tiny"), decoded_weight=1.0), vae)
    mu = torch.zeros(2, 1, 32)
    cached = {"latent_mean": mu, "latent_logvar": mu, "music": torch.zeros(2, 8, 16)}
    with pytest.raises(ConfigError, match=r"decoded losses\): the batch needs 'motion'"):
        task(cached)
    with pytest.raises(ConfigError, match="motion has 100 channels, the VAE 219"):
        task({**cached, "motion": torch.zeros(2, 8, 100)})
    assert LatentTaskConfig.from_dict(LatentTaskConfig(decoded_weight=0.25).to_dict()).decoded_weight == 0.25


def test_latent_sampler_follows_the_prediction():
    torch.manual_seed(7)
    native = latent_dance_sampler(10, backend="native", prediction="v")
    assert native.prediction == "v"
    assert latent_dance_sampler(10, prediction="v").scheduler.config.prediction_type == "v_prediction"
    with pytest.raises(ConfigError, match="prediction must be one of"):
        latent_dance_sampler(10, prediction="score")
    with pytest.raises(ConfigError, match="prediction must be 'eps', 'v' or 'x0'"):
        latent_denoiser_preset("tiny", prediction="epsilon")
    # a v-model samples with v on both backends alike
    vae = DanceVAE(dance_vae_preset("tiny")).eval()
    model = DanceLatentModel(vae, LatentDenoiser(latent_denoiser_preset("tiny", prediction="v")).eval())
    music = torch.randn(2, 10, 16)
    a = sample_latent_dance(model, music, steps=4, generator=torch.Generator().manual_seed(1))
    b = sample_latent_dance(model, music, steps=4, generator=torch.Generator().manual_seed(1), backend="native")
    torch.testing.assert_close(a.latents, b.latents, atol=1e-4, rtol=1e-4)
