"""Guided consistency distillation of the camera denoiser: the maths against diffusers, the student, the task, the
command line end to end (teacher run → student run → camera generate)."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from choreocam.cli.main import main
from choreocam.core.errors import ConfigError
from choreocam.diffusion import NoiseSchedule
from choreocam.diffusion.distill import (
    GuidanceRange,
    boundary_scalings,
    ddim_jump,
    lcm_scheduler,
    solver_grid,
    solver_pairs,
)
from choreocam.formats.vmd import read_vmd
from choreocam.models.camera_denoiser import CameraDenoiser, camera_denoiser_preset
from choreocam.training.camera_distill import CameraDistillConfig, CameraDistillTask, student_of
from tests.fixtures.render_builders import dance_vmd
from tests.pipelines.test_camera_generation import setup  # noqa: F401 - the tiny model and normalisers fixture


def test_the_boundary_condition_and_the_grid_are_diffusers_lcm():
    sched = lcm_scheduler(NoiseSchedule.cosine(), solver_steps=50)
    t = torch.tensor([0, 1, 19, 259, 999])
    c_skip, c_out = boundary_scalings(t)
    for k, tk in enumerate(t.tolist()):
        ref = sched.get_scalings_for_boundary_condition_discrete(tk)
        assert float(c_skip[k]) == pytest.approx(float(ref[0]), rel=1e-9)
        assert float(c_out[k]) == pytest.approx(float(ref[1]), rel=1e-9)
    assert float(c_skip[0]) == 1.0 and float(c_out[0]) == 0.0  # f(x, 0) = x
    sched.set_timesteps(50)
    assert sorted(int(x) for x in sched.timesteps) == solver_grid(1000, 50).tolist()
    hi, lo = solver_pairs(solver_grid(1000, 50), 500)
    assert torch.all((hi - lo == 20) | (lo == 0)) and set(hi.tolist()) <= set(solver_grid(1000, 50).tolist())
    with pytest.raises(ConfigError, match="solver_steps must be an integer"):
        solver_grid(1000, 1)


def test_ddim_jump_with_the_true_x0_lands_on_the_same_noise_path():
    sch = NoiseSchedule.cosine()
    x0, eps = torch.randn(3, 10, 8), torch.randn(3, 10, 8)
    t, t_prev = torch.tensor([999, 500, 40]), torch.tensor([979, 480, 0])
    x_t = sch.add_noise(x0, eps, t)
    torch.testing.assert_close(ddim_jump(x_t, x0, t, t_prev, sch), sch.add_noise(x0, eps, t_prev), atol=1e-5,
                               rtol=1e-5)


def test_a_new_student_is_its_teacher_s_conditional_branch():
    torch.manual_seed(0)
    teacher = CameraDenoiser(camera_denoiser_preset("tiny")).eval()
    student = student_of(teacher).eval()
    pose, music, x = torch.randn(2, 150, 180), torch.randn(2, 150, 35), torch.randn(2, 150, 8)
    with torch.no_grad():
        want = teacher.denoise(x, torch.tensor([500, 20]), teacher.encode_conditions(pose, music))
        got = student.denoise(x, torch.tensor([500, 20]), student.encode_conditions(pose, music),
                              guidance=torch.tensor([1.75, 1.0]))
    torch.testing.assert_close(got, want)
    with pytest.raises(ConfigError, match="needs its guidance weights"):
        student.denoise(x, 5, student.encode_conditions(pose, music))
    with pytest.raises(ConfigError, match="takes no guidance weights"):
        teacher.denoise(x, 5, teacher.encode_conditions(pose, music), guidance=torch.tensor([1.0, 1.0]))
    with pytest.raises(ConfigError, match="already a distilled student"):
        student_of(student)


def test_the_distillation_loss_goes_down():
    """The smallest check that fails when distillation breaks: 40 Adam steps on one batch of windows."""
    from choreocam.data.dcm import DcmNormalizers
    from choreocam.data.normalize import MinMaxNormalizer

    torch.manual_seed(0)
    teacher = CameraDenoiser(camera_denoiser_preset("tiny")).eval()
    rng = np.random.default_rng(0)
    fit = {k: MinMaxNormalizer.fit(rng.normal(size=(50, d))) for k, d in
           (("pose", 180), ("distance", 1), ("position", 3), ("rotation", 3), ("fov", 1), ("eye", 3))}
    task = CameraDistillTask(teacher, DcmNormalizers(**fit), CameraDistillConfig(solver_steps=20, sample_steps=2,
                                                                                 guidance=GuidanceRange()))
    t = torch.linspace(0, 1, 150)
    batch = {"camera_polar": torch.stack([torch.sin(6 * t + k)[:, None].expand(150, 8) * 0.5 for k in range(8)]),
             "pose": torch.randn(8, 150, 180), "music": torch.randn(8, 150, 35),
             "music_available": torch.tensor([True] * 6 + [False] * 2)}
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
    assert all(not p.requires_grad for p in task.teacher.parameters())
    spec = task.checkpoint_spec()
    assert spec.kind == "camera_denoiser" and spec.config["guidance_embedding"] is True
    assert spec.metadata["sampling"] == {"scheduler": "lcm", "steps": 2, "solver_steps": 20}


def test_a_student_samples_in_few_steps_with_in_painting(setup):  # noqa: F811
    from choreocam.diffusion.guidance import KnownSamples  # noqa: F401 - the mechanism under test
    from choreocam.pipelines.camera import CameraGenerationOptions, KnownCamera, generate_camera

    model, norm, joints, music = setup
    student = student_of(model).eval()
    n = joints.shape[0]
    values = np.zeros((n, 8))
    values[:, 0] = 0.3
    mask = np.zeros(n, bool)
    mask[100:160] = True
    calls = []
    orig = student.denoise

    def counting(*a, **k):  # noqa: ANN002, ANN003, ANN202
        calls.append(a[0].shape[0])
        return orig(*a, **k)

    student.denoise = counting
    cam = generate_camera(student, norm, joints, music, known=KnownCamera(values=values, mask=mask),
                          options=CameraGenerationOptions(steps=4, postprocess=False))
    assert len(calls) == 4 and calls[0] == 3  # 4 steps, one forward of the 3 windows each (no guidance branches)
    want = np.asarray(norm.camera(np.concatenate([values, np.zeros((n, 3))], axis=1), inverse=True))[:, :8]
    np.testing.assert_allclose(cam.polar[100:160, 0], want[100:160, 0], atol=1e-4)
    with pytest.raises(ConfigError, match="at most its 50 solver steps"):
        generate_camera(student, norm, joints, music, options=CameraGenerationOptions(steps=60))


@pytest.mark.slow
def test_distill_a_run_then_generate_with_the_student(tmp_path, capsys):
    from choreocam.pipelines.synth_dcm import synth_dcm
    from choreocam.synth.music import generate_song, write_song
    from choreocam.training.engine import read_checkpoint

    report = synth_dcm(tmp_path / "dcm", preset="tiny", seed=0)
    teacher, student = tmp_path / "teacher", tmp_path / "student"
    assert main(["train", "camera", "--data", str(report.release_dir), "--preset", "tiny", "--max-steps", "2",
                 "--batch-size", "4", "--no-preview", "-o", str(teacher)]) == 0
    assert main(["train", "camera-distill", "--teacher", str(teacher), "--data", str(report.release_dir),
                 "--steps", "2", "--solver-steps", "10", "--max-steps", "3", "--batch-size", "4",
                 "-o", str(student)]) == 0
    assert "distilled 3 steps" in capsys.readouterr().out
    ck = read_checkpoint(student)
    assert ck.model_config["guidance_embedding"] is True
    assert ck.metadata["distilled_from"]["run"] == str(teacher) and ck.metadata["sampling"]["steps"] == 2
    assert json.loads(json.dumps(ck.metadata["distillation"]))["solver_steps"] == 10
    song = tmp_path / "song.wav"
    write_song(generate_song(duration_s=6.0, seed=1, sr=22050), song)
    dance = dance_vmd(tmp_path / "d.vmd", frames=170)
    out = tmp_path / "cam.vmd"
    assert main(["camera", "generate", "--music", str(song), "--motion", str(dance), "--checkpoint", str(student),
                 "-o", str(out)]) == 0
    assert "its default steps" in capsys.readouterr().out
    assert read_vmd(out).is_camera_file()
    assert main(["train", "camera-distill", "--teacher", str(student), "--data", str(report.release_dir),
                 "--max-steps", "1", "-o", str(tmp_path / "again")]) == 2
    assert "already a distilled student" in capsys.readouterr().err
