"""Guided consistency distillation of the dance models (latent denoiser and EDGE): the student, the task, few-step
sampling of whole songs with in-painting, and the command line end to end (teacher run → student run → dance
generate)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch

from choreocam.core.errors import ConfigError
from choreocam.diffusion import NoiseSchedule
from choreocam.diffusion.distill import lcm_scheduler
from choreocam.models.dance_denoiser import LatentDenoiser, latent_denoiser_preset
from choreocam.models.dance_vae import DanceVAE, dance_vae_preset
from choreocam.models.edge_denoiser import EdgeDenoiser, edge_denoiser_preset
from choreocam.pipelines.dance import DanceGenerationOptions, generate_dance
from choreocam.training.dance_distill import DanceDistillConfig, DanceDistillTask, dance_student_of
from choreocam.training.dance_tasks import DanceLatentModel, EdgeTaskConfig, LatentTaskConfig


def _edge(seq_len: int = 30) -> EdgeDenoiser:
    torch.manual_seed(0)
    return EdgeDenoiser(edge_denoiser_preset("edge-tiny", music_features="fact35", seq_len=seq_len)).eval()


def _latent(prediction: str = "x0", **over) -> DanceLatentModel:  # noqa: ANN003
    torch.manual_seed(0)
    vae = DanceVAE(dance_vae_preset("tiny"))
    den = LatentDenoiser(latent_denoiser_preset("tiny", music_dim=35, prediction=prediction, **over))
    return DanceLatentModel(vae, den).eval()


def test_a_new_dance_student_is_its_teacher_s_conditional_branch():
    edge = _edge()
    student = dance_student_of(edge).eval()
    music, x = torch.randn(2, 30, 35), torch.randn(2, 30, 151)
    with torch.no_grad():
        want = edge.denoise(x, torch.tensor([500, 20]), edge.encode_conditions(music))
        got = student.denoise(x, torch.tensor([500, 20]), student.encode_conditions(music), guidance=2.0)
    torch.testing.assert_close(got, want)
    with pytest.raises(ConfigError, match="needs its guidance weight"):
        student.denoise(x, 5, student.encode_conditions(music))
    with pytest.raises(ConfigError, match="takes no guidance weight"):
        edge.denoise(x, 5, edge.encode_conditions(music), guidance=1.0)
    with pytest.raises(ConfigError, match=r"guidance must be 1 weight\(s\) per row"):
        student.denoise(x, 5, student.encode_conditions(music), guidance=torch.ones(3))
    with pytest.raises(ConfigError, match="already a distilled student"):
        dance_student_of(student)

    latent = _latent(n_genres=4)
    ls = dance_student_of(latent).eval()
    assert ls.vae is latent.vae and ls.denoiser.config.guidance_embedding
    music, genre, z = torch.randn(3, 240, 35), torch.tensor([0, 3, -1]), torch.randn(3, 1, 32)
    with torch.no_grad():
        want = latent.denoiser.denoise(z, 700, latent.denoiser.encode_conditions(music, genre))
        got = ls.denoiser.denoise(z, 700, ls.denoiser.encode_conditions(music, genre), guidance=torch.full((3,), 2.5))
    torch.testing.assert_close(got, want)
    with pytest.raises(ConfigError, match="needs its guidance weight"):
        ls.denoiser.denoise(z, 700, ls.denoiser.encode_conditions(music, genre))
    torch.nn.init.normal_(ls.denoiser.guidance_mlp[-1].weight)  # a trained embedding: w reaches the output
    with torch.no_grad():
        cache = ls.denoiser.encode_conditions(music, genre)
        assert not torch.allclose(ls.denoiser.denoise(z, 700, cache, guidance=1.0),
                                  ls.denoiser.denoise(z, 700, cache, guidance=3.0))
    release = DanceLatentModel(DanceVAE(dance_vae_preset("tiny")),
                               LatentDenoiser(latent_denoiser_preset("release", music_dim=35, d_model=32,
                                                                     n_layers=1, ffn_dim=32, time_embed_dim=32)))
    with pytest.raises(ConfigError, match="no null embeddings"):
        dance_student_of(release)
    with pytest.raises(ConfigError, match="guidance_embedding needs the null embeddings"):
        latent_denoiser_preset("release", guidance_embedding=True)


def _edge_batch(n: int = 8, frames: int = 30) -> dict[str, torch.Tensor]:
    t = torch.linspace(0, 1, frames)
    motion = torch.stack([torch.sin(5 * t + k)[:, None].expand(frames, 151) * 0.4 for k in range(n)])
    return {"motion": motion, "music": torch.randn(n, frames, 35)}


@pytest.mark.parametrize("family", ["edge", "latent"])
def test_the_dance_distillation_loss_goes_down(family):
    """The smallest check that fails when distillation breaks: 40 Adam steps on one batch of windows. EDGE learns
    the guidance weights' range; the tiny latent model (whose weight reaches its output through attention only)
    one weight, without dropout, in that budget."""
    if family == "edge":
        teacher: object = _edge()
        tc: object = EdgeTaskConfig(model=teacher.config)
        batch = _edge_batch()
        cfg = DanceDistillConfig(solver_steps=20, sample_steps=2, velocity_weight=1.0)
    else:
        teacher = _latent(prediction="x0", dropout=0.0)
        tc = LatentTaskConfig(denoiser=teacher.denoiser.config)
        t = torch.linspace(0, 1, 40)
        batch = {"motion": torch.stack([torch.sin(4 * t + k)[:, None].expand(40, 219) * 0.3 for k in range(8)]),
                 "music": torch.randn(8, 40, 35)}
        cfg = DanceDistillConfig(solver_steps=20, sample_steps=2, guidance=(2.0, 2.0))
    task = DanceDistillTask(teacher, tc, None, cfg)
    opt = torch.optim.Adam([p for p in task.parameters() if p.requires_grad], lr=2e-3)
    task.train()
    losses = []
    for step in range(40):
        torch.manual_seed(step)
        out = task(batch)
        opt.zero_grad()
        out.total.backward()
        opt.step()
        losses.append(float(out.terms["guided"].detach()))
    assert np.mean(losses[-8:]) < 0.5 * np.mean(losses[:8])
    assert ("velocity" in out.terms) == (family == "edge")
    assert all(not p.requires_grad for p in task.teacher.parameters())
    spec = task.checkpoint_spec()
    assert spec.kind == ("dance_edge" if family == "edge" else "dance_latent")
    cfg = spec.config if family == "edge" else spec.config["denoiser"]
    assert cfg["guidance_embedding"] is True
    assert spec.metadata["sampling"] == {"scheduler": "lcm", "steps": 2, "solver_steps": 20}
    want = "teacher needs its EdgeTaskConfig" if family == "edge" else "teacher needs its LatentTaskConfig"
    with pytest.raises(ConfigError, match=want):
        DanceDistillTask(teacher, LatentTaskConfig() if family == "edge" else EdgeTaskConfig(), None)
    with pytest.raises(ConfigError, match="sample_steps must be in 1..solver_steps"):
        DanceDistillConfig(solver_steps=4, sample_steps=8)


def test_the_lcm_scheduler_follows_the_student_s_parameterization():
    sch = NoiseSchedule.scaled_linear(1000, beta_start=0.00085, beta_end=0.012)
    x0, eps = torch.randn(2, 1, 8), torch.randn(2, 1, 8)
    for pred, out in (("x0", x0), ("eps", eps)):
        lcm = lcm_scheduler(sch, solver_steps=50, clip=None, prediction=pred)
        lcm.set_timesteps(1)
        t = int(lcm.timesteps[0])
        x_t = sch.add_noise(x0, eps, torch.tensor([t, t]))
        step = lcm.step(out, t, x_t)
        torch.testing.assert_close(step.denoised, x0, atol=2e-3, rtol=0)  # c_skip(999) ≈ 0: f ≈ x̂₀
    with pytest.raises(ConfigError, match="prediction must be one of"):
        lcm_scheduler(sch, solver_steps=50, prediction="score")


def _count(model: object, net: object) -> list[int]:
    calls: list[int] = []
    orig = net.denoise

    def counting(*a, **k):  # noqa: ANN002, ANN003, ANN202
        assert "guidance" in k
        calls.append(a[0].shape[0])
        return orig(*a, **k)

    net.denoise = counting
    return calls


def test_a_dance_student_samples_a_song_in_few_steps_with_in_painting():
    music = np.random.default_rng(0).normal(size=(75, 35)).astype(np.float32)  # 4 windows of 30, hop 15
    edge = dance_student_of(_edge()).eval()
    calls = _count(edge, edge)
    dance = generate_dance(edge, None, music, fps=30.0, options=DanceGenerationOptions(steps=4))
    assert len(calls) == 4 and calls[0] == 4  # one forward of the 4 windows per step: no guidance branches
    assert dance.rotations.shape[0] == 75
    local = dance_student_of(_edge()).eval()  # x̂₀ from each frame's own x_t: the seams are the in-painting's alone
    local.denoise = lambda x_t, t, cache, guidance: torch.tanh(1.5 * x_t)  # type: ignore[method-assign]
    with_ = generate_dance(local, None, music, fps=30.0, options=DanceGenerationOptions(steps=4))
    without = generate_dance(local, None, music, fps=30.0, options=DanceGenerationOptions(steps=4, inpaint=False))
    assert without.overlap_error > 0.05 and with_.overlap_error < 0.01 * without.overlap_error
    with pytest.raises(ConfigError, match="at most its 50 solver steps"):
        generate_dance(edge, None, music, fps=30.0, options=DanceGenerationOptions(steps=60))

    latent = dance_student_of(_latent()).eval()
    calls = _count(latent, latent.denoiser)
    song = np.random.default_rng(1).normal(size=(600, 35)).astype(np.float32)
    vae_calls = []
    orig = latent.vae.encode
    latent.vae.encode = lambda *a, **k: vae_calls.append(1) or orig(*a, **k)  # type: ignore[method-assign]
    out = generate_dance(latent, None, song, fps=60.0, options=DanceGenerationOptions(steps=4, solver_steps=20))
    assert len(calls) == 4 and calls[0] == len(out.starts) == 3
    assert len(vae_calls) == 1  # the overlap projection of the last step (the last 10 % of the steps)
    assert np.isfinite(out.rotations).all()


def test_dance_generation_options_check_the_solver_grid():
    with pytest.raises(ConfigError, match="solver_steps must be"):
        DanceGenerationOptions(solver_steps=1)
    assert dataclasses.replace(DanceGenerationOptions(), solver_steps=20).solver_steps == 20


@pytest.mark.slow
def test_distill_a_dance_run_then_generate_with_the_student(tmp_path, capsys):
    from choreocam.cli.main import main
    from choreocam.data.choreospectrum import write_choreospectrum_sequence, write_choreospectrum_split
    from choreocam.data.representations import encode_enchantdance219
    from choreocam.synth.music import generate_song, write_song
    from choreocam.training.dance_run import load_dance_model
    from choreocam.training.engine import read_checkpoint

    data = tmp_path / "cs3d"
    g = np.random.default_rng(1)
    names = []
    for i, genre in enumerate(["HO", "BR", "HO"]):
        t = np.arange(200)[:, None, None] / 20.0
        poses = 0.3 * np.sin(2 * t + g.uniform(0, 6, (1, 24, 3)))
        trans = np.concatenate([0.2 * np.sin(t[:, 0]), 0.9 + 0 * t[:, 0], 0.1 * np.cos(t[:, 0])], axis=1)
        name = f"g{genre}_song{i:03d}_clip00"
        write_choreospectrum_sequence(data, name, motion_219=encode_enchantdance219(poses, trans).astype(np.float32),
                                      features=g.normal(size=(200, 35)).astype(np.float32))
        names.append(name)
    write_choreospectrum_split(data, "train", names)
    teacher, student = tmp_path / "teacher", tmp_path / "student"
    assert main(["train", "dance", "--data", str(data), "--layout", "synthetic", "--preset", "tiny",
                 "--max-steps", "2", "--batch-size", "2", "-o", str(teacher)]) == 0
    capsys.readouterr()
    assert main(["train", "dance-distill", "--teacher", str(teacher), "--steps", "2", "--solver-steps", "10",
                 "--max-steps", "3", "--batch-size", "2", "-o", str(student)]) == 0
    assert "latent diffusion student (2 steps" in capsys.readouterr().out
    ck = read_checkpoint(student / "diffusion")
    assert ck.model_config["denoiser"]["guidance_embedding"] is True
    assert ck.metadata["distilled_from"]["run"] == str(teacher / "diffusion")
    assert ck.metadata["sampling"] == {"scheduler": "lcm", "steps": 2, "solver_steps": 10}
    loaded = load_dance_model(student)
    assert loaded.distilled and loaded.default_steps == 2 and loaded.solver_steps == 10 and loaded.window == 200
    song = tmp_path / "song.wav"
    write_song(generate_song(style="pop", bpm=120, duration_s=4.0, seed=2), song)
    assert main(["dance", "generate", "--music", str(song), "--checkpoint", str(student), "--genre", "none",
                 "-o", str(tmp_path / "dance.npz")]) == 0
    assert "2 LCM steps of a distilled student" in capsys.readouterr().out
    assert main(["train", "dance-distill", "--teacher", str(student), "--max-steps", "1",
                 "-o", str(tmp_path / "again")]) == 2
    assert "already a distilled student" in capsys.readouterr().err
    assert main(["train", "dance-distill", "--teacher", str(teacher), "-o", str(tmp_path / "x")]) == 2
    assert "--max-steps or --max-minutes" in capsys.readouterr().err
    assert main(["train", "dance-distill", "--teacher", str(teacher), "--max-steps", "1", "--velocity-weight", "1",
                 "-o", str(tmp_path / "x")]) == 2
    assert "--velocity-weight applies to EDGE students" in capsys.readouterr().err


def test_a_dance_student_keeps_edited_frames():
    """Editing (EDGE's KnownSamples in-painting, re-imposed after each LCM step and exact at the end) works with a
    student as with the teacher: the kept frames come out as the reference's without copying them afterwards."""
    from choreocam.data.normalize import MinMaxNormalizer
    from choreocam.data.representations import encode_edge151
    from choreocam.geometry.rotations import axis_angle_to_matrix
    from choreocam.pipelines.dance import edit_dance

    n = 70
    t = np.arange(n)[:, None, None] / 30.0
    rot = np.asarray(axis_angle_to_matrix(0.4 * np.sin(2.0 * t + np.random.default_rng(3).uniform(0, 6, (1, 24, 3)))))
    trans = np.concatenate([0.3 * np.sin(t[:, 0]), 0.9 + 0 * t[:, 0], 0.2 * np.cos(t[:, 0])], axis=1)
    raw = np.asarray(encode_edge151(rot, trans, rotation_format="matrix"))
    norm = MinMaxNormalizer.fit(np.concatenate([raw - 0.5, raw + 0.5]))
    keys = np.zeros(n, bool)
    keys[:8] = keys[40:48] = True
    student = dance_student_of(_edge()).eval()
    e = edit_dance(student, norm, np.random.default_rng(0).normal(size=(n, 35)).astype(np.float32), (rot, trans),
                   fps=30, frames=keys, copy_kept=False, options=DanceGenerationOptions(steps=4))
    np.testing.assert_allclose(e.trans[keys], trans[keys], atol=1e-4)
    np.testing.assert_allclose(e.rotations[keys], rot[keys], atol=1e-3)
    assert not np.allclose(e.trans[~keys], trans[~keys], atol=1e-2)


def test_the_target_network_update_and_the_genre_map_known_answers():
    from choreocam.training.dance_tasks import model_genres
    from choreocam.training.ema import ema_update_

    target, source = torch.nn.Linear(2, 1), torch.nn.Linear(2, 1)
    for p, v in ((target.weight, 1.0), (target.bias, 0.0), (source.weight, 3.0), (source.bias, 2.0)):
        torch.nn.init.constant_(p, v)
    ema_update_(target, source, 0.75)
    torch.testing.assert_close(target.weight, torch.full((1, 2), 1.5))
    torch.testing.assert_close(target.bias, torch.tensor([0.5]))
    with pytest.raises(ConfigError, match="different parameters"):
        ema_update_(target, torch.nn.Sequential(source, torch.nn.Linear(1, 1)), 0.5)
    with pytest.raises(ConfigError, match="decay must be a number in"):
        ema_update_(target, source, 1.5)
    table = torch.tensor([2, -1, 0])
    cpu = torch.device("cpu")
    assert model_genres(torch.tensor([0, 1, 2, -1]), 4, cpu, table, where="t").tolist() == [2, -1, 0, -1]
    assert model_genres(None, 2, torch.device("cpu"), table, where="t").tolist() == [-1, -1]
    with pytest.raises(ConfigError, match="t: genre indices \\[3\\] exceed the genre_map's 3 entries"):
        model_genres(torch.tensor([3]), 1, torch.device("cpu"), table, where="t")
    with pytest.raises(ConfigError, match="genre must be a \\(2,\\) integer tensor"):
        model_genres(torch.tensor([0.5, 1.0]), 2, torch.device("cpu"), None, where="t")
