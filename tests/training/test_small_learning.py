"""Small learning checks (CI): the smallest trainings that still fail when learning breaks.

The full-size learning runs (tests/training/test_dance_learning.py, test_camera_learning.py) take 25+ minutes on
2 cores and are the ``-m learning`` suite. These train the same models with the same library functions
(:func:`~choreocam.training.engine.fit`, the dance and camera tasks, the synthetic datasets) for a few hundred steps
and score them on held-out data against the same network untrained and against a predictor that knows only the
training data's average, so that each fails if the optimiser step, the loss or the data pipeline stops working
(``lr=1e-12`` makes every one of them fail). Everything is seeded; one intra-op thread.

Dance (EnchantDance): a synthetic AIST++ folder (``small`` preset, two genres, 6 minutes, every song in one
style), 2-s windows at 20 fps, held out = the val and test dances (songs never seen in training).

1. Dance VAE, 200 steps: the held-out reconstruction error (normalised frames) < 0.3 × the untrained VAE's and
   < 0.5 × the error of the training mean pose. Measured (seeds 0, 1): 0.190, 0.125 against 0.937, 0.831 untrained
   and 0.604, 0.508 for the mean pose.
2. Latent denoiser on that VAE, 300 steps: the clean-latent error of held-out windows noised to random steps
   < 0.5 × the untrained denoiser's and < 0.75 × the error of the training latents' mean. Measured: 0.444, 0.459
   against 1.57, 1.59 untrained and 0.774, 0.722 for the mean latent.
3. (slow) The same denoiser after 600 steps uses the music: with each window's own song its held-out error is
   below 0.8 × its error with another held-out song's music. Measured: ratio 0.54, 0.60 (1000 steps: 0.48); it
   fails with 4 minutes of data (8 train dances, ratio 1.07: too few songs to generalise) and when the music is
   always dropped in training (1.16).

Camera (DanceCamera3D, slow): the tiny denoiser, 50 steps on the ``tiny`` synthetic DCM set: the camera loss on
the held-out (validation and test) windows < 0.3 × the untrained network's and below the loss of the held-out
cameras' own mean (an oracle constant). Measured: 0.582 against 3.21 untrained and 0.720 for the constant (100
steps: 0.550). The full-size check's FID_k falls only to 0.75 × the untrained one's after 300 steps (2 minutes).

``pytest -s`` prints each check's numbers.
"""

from __future__ import annotations

import copy
import dataclasses
from pathlib import Path

import numpy as np
import pytest
import torch

from choreocam.audio.aistpp import parse_aistpp_name
from choreocam.data.aistpp import AistppProtocol, AistppWindowDataset, collate_dance_windows
from choreocam.data.windows import WindowSpec
from choreocam.diffusion.parameterization import split_prediction
from choreocam.models.dance_denoiser import latent_denoiser_preset, music_feature_stats
from choreocam.models.dance_vae import dance_vae_preset
from choreocam.pipelines.synth_smpl import synth_aistpp
from choreocam.training.config import TrainConfig
from choreocam.training.dance_tasks import (
    DanceVAETask,
    DanceVAETaskConfig,
    DanceWindowBatches,
    LatentDiffusionTask,
    LatentTaskConfig,
    LatentWindowBatches,
    fit_motion_normalizer,
)
from choreocam.training.engine import fit

pytestmark = [pytest.mark.timeout(600), pytest.mark.usefixtures("one_torch_thread")]

SEED = 0
LR = 2e-3
BATCH = 32
GENRES = ("KR", "HO")
MINUTES = 6.0
FPS = 20.0
FRAMES = 40  # 2 s
TRAIN_STRIDE = 4
HELD_OUT_STRIDE = 10
D_MODEL = 32
N_LATENT = FRAMES // 4  # one time-local token per 4 frames
VAE_STEPS = 200
LATENT_STEPS = 300
MUSIC_STEPS = 600
NOISE_DRAWS = 8  # noisy copies of every held-out window
CAMERA_STEPS = 50


def _train_cfg(steps: int) -> TrainConfig:
    return TrainConfig(optimizer="adamw", lr=LR, weight_decay=0.0, batch_size=BATCH, max_steps=steps,
                       accelerator="cpu", devices=1, log_every=50, checkpoint_every=10**6, val_every=None,
                       seed=SEED, loggers=("csv",))


# -- dance ------------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def dance(tmp_path_factory) -> dict:
    """The synthetic AIST++ folder, its train windows and its held-out windows (val + test: unseen songs)."""
    root = tmp_path_factory.mktemp("small_dance") / "aistpp"
    synth_aistpp(root, preset="small", seed=SEED, genres=GENRES, minutes=MINUTES, music_style="funk")

    def windows(split: str, stride: int) -> AistppWindowDataset:
        protocol = AistppProtocol(f"small-{FPS:g}fps", WindowSpec(FRAMES, stride, fps=FPS), int(60 // FPS),
                                  "enchantdance219")
        return AistppWindowDataset(root, split=split, protocol=protocol, music_kind="fact35")

    train = windows("train", TRAIN_STRIDE)
    held = [windows(split, HELD_OUT_STRIDE) for split in ("val", "test")]
    items = [ds[i] for ds in held for i in range(len(ds))]
    songs = [parse_aistpp_name(ds.names[ds[i].sequence]).music_id for ds in held for i in range(len(ds))]
    train_songs = {parse_aistpp_name(name).music_id for name in train.names}
    assert not train_songs & set(songs)  # held out: songs never seen in training
    return {"root": root, "train": train, "held_out": collate_dance_windows(items), "songs": songs,
            "norm": fit_motion_normalizer(train, kind="zscore")}


@pytest.fixture(scope="module")
def vae_run(dance, tmp_path_factory) -> dict:
    torch.manual_seed(SEED)
    cfg = dance_vae_preset("tiny", d_model=D_MODEL, ffn_dim=2 * D_MODEL, dropout=0.0, n_latent_tokens=N_LATENT,
                           latent_layout="local")
    task = DanceVAETask(DanceVAETaskConfig(model=cfg, reconstruction="l2", kl_weight=1e-4), normalizer=dance["norm"])
    untrained = copy.deepcopy(task.model).eval()
    res = fit(task, DanceWindowBatches(dance["train"]), None, _train_cfg(VAE_STEPS), tmp_path_factory.mktemp("vae"))
    return {"untrained": untrained, "vae": res.task.model.eval()}


def _reconstruction_error(vae: torch.nn.Module, x: torch.Tensor) -> float:
    with torch.no_grad():
        mu, _ = vae.encode(x)
        return float(((vae.decode(mu, x.shape[1]) - x) ** 2).mean())


def test_tiny_dance_vae_reconstructs_held_out_windows(dance, vae_run):
    x = dance["norm"].transform(dance["held_out"].motion)
    trained = _reconstruction_error(vae_run["vae"], x)
    untrained = _reconstruction_error(vae_run["untrained"], x)
    mean_pose = float((x**2).mean())  # the training mean pose is 0 in the z-scored frames
    print(f"\n[Dance VAE, {VAE_STEPS} steps] held-out reconstruction MSE (normalised frames): trained {trained:.4f}, "
          f"untrained {untrained:.4f}, training mean pose {mean_pose:.4f}")
    assert trained < 0.3 * untrained
    assert trained < 0.5 * mean_pose


def _denoiser_task(dance: dict, vae: torch.nn.Module) -> LatentDiffusionTask:
    """The generation model's denoiser, small: standardised music, music on every latent token, x₀-prediction."""
    torch.manual_seed(SEED + 1)
    cfg = latent_denoiser_preset("tiny", d_model=D_MODEL, n_latent_tokens=N_LATENT, ffn_dim=2 * D_MODEL, n_layers=2,
                                 music_dim=35, n_genres=0, dropout=0.0, music_encoder_dim=D_MODEL,
                                 music_encoder_ffn_dim=2 * D_MODEL, time_embed_dim=D_MODEL, music_norm=True,
                                 prediction="x0", latent_frames=FRAMES, latent_music=True)
    train = dance["train"]
    return LatentDiffusionTask(LatentTaskConfig(denoiser=cfg, music_drop=0.3, genre_drop=0.0, null_drop=0.1), vae,
                               normalizer=dance["norm"],
                               music_stats=music_feature_stats(train[i].music for i in range(len(train))))


def _train_denoiser(dance: dict, vae: torch.nn.Module, steps: int, run_dir: Path) -> dict:
    task = _denoiser_task(dance, vae)
    untrained = copy.deepcopy(task.model.denoiser).eval()
    latents = LatentWindowBatches(dance["train"], vae, normalizer=dance["norm"])
    res = fit(task, latents, None, _train_cfg(steps), run_dir)
    return {"untrained": untrained, "denoiser": res.task.model.denoiser.eval(), "schedule": task.schedule,
            "train_latent_mean": latents.mean.mean(dim=0)}


def _held_out_latents(dance: dict, vae: torch.nn.Module) -> torch.Tensor:
    with torch.no_grad():
        mu, _ = vae.encode(dance["norm"].transform(dance["held_out"].motion))
    return mu


def _clean_latent_error(den: torch.nn.Module, schedule, z0: torch.Tensor, music: torch.Tensor) -> float:
    """Mean squared error of the predicted clean latent of ``z0`` noised to random steps (fixed draws)."""
    g = torch.Generator().manual_seed(SEED + 7)
    z0 = z0.repeat(NOISE_DRAWS, 1, 1)
    music = music.repeat(NOISE_DRAWS, 1, 1)
    t = torch.randint(0, schedule.alphas_cumprod.shape[0], (z0.shape[0],), generator=g)
    noise = torch.randn(z0.shape, generator=g)
    z_t = schedule.add_noise(z0, noise, t)
    a = schedule.alphas_cumprod[t].to(z0.dtype).view(-1, 1, 1)
    with torch.no_grad():
        z0_hat = split_prediction(den(z_t, t, music), z_t, a, prediction=den.config.prediction)[0]
    return float(((z0_hat - z0) ** 2).mean())


@pytest.fixture(scope="module")
def latent_run(dance, vae_run, tmp_path_factory) -> dict:
    return _train_denoiser(dance, vae_run["vae"], LATENT_STEPS, tmp_path_factory.mktemp("latent"))


def test_tiny_latent_denoiser_denoises_held_out_windows(dance, vae_run, latent_run):
    z0, music, sched = _held_out_latents(dance, vae_run["vae"]), dance["held_out"].music, latent_run["schedule"]
    trained = _clean_latent_error(latent_run["denoiser"], sched, z0, music)
    untrained = _clean_latent_error(latent_run["untrained"], sched, z0, music)
    mean_latent = float(((z0 - latent_run["train_latent_mean"]) ** 2).mean())
    print(f"\n[latent denoiser, {LATENT_STEPS} steps] held-out clean-latent MSE: trained {trained:.4f}, untrained "
          f"{untrained:.4f}, training latents' mean {mean_latent:.4f}")
    assert trained < 0.5 * untrained
    assert trained < 0.75 * mean_latent


def _other_song(songs: list[str]) -> torch.Tensor:
    """For every held-out window, a window of a different song (drawn once, seeded)."""
    rng = np.random.default_rng(SEED)
    return torch.tensor([int(rng.choice([j for j, s in enumerate(songs) if s != song])) for song in songs])


@pytest.mark.slow
def test_latent_denoiser_uses_the_music_of_held_out_songs(dance, vae_run, tmp_path):
    run = _train_denoiser(dance, vae_run["vae"], MUSIC_STEPS, tmp_path / "latent")
    z0, music, sched = _held_out_latents(dance, vae_run["vae"]), dance["held_out"].music, run["schedule"]
    own = _clean_latent_error(run["denoiser"], sched, z0, music)
    other = _clean_latent_error(run["denoiser"], sched, z0, music[_other_song(dance["songs"])])
    print(f"\n[latent denoiser, {MUSIC_STEPS} steps] held-out clean-latent MSE with its own song {own:.4f}, with "
          f"another held-out song {other:.4f} (ratio {own / other:.3f})")
    assert own < 0.8 * other


# -- camera -----------------------------------------------------------------------------------------------
@pytest.mark.slow
def test_tiny_camera_denoiser_learns_the_held_out_cameras(tmp_path):
    from choreocam.data.dcm import DcmWindowDataset, fit_dcm_normalizers
    from choreocam.models.camera_denoiser import camera_denoiser_preset
    from choreocam.pipelines.synth_dcm import synth_dcm
    from choreocam.training.camera_task import CameraDiffusionTask, CameraTaskConfig

    rel = synth_dcm(tmp_path / "dcm", preset="tiny", seed=SEED).release_dir
    train = DcmWindowDataset(rel, split="Train", music="fact35")
    norms = fit_dcm_normalizers(train)
    train.set_normalizers(norms)
    held = [DcmWindowDataset(rel, split=s, music="fact35", normalizers=norms) for s in ("Validation", "Test")]
    batch = {k: torch.cat([ds.get_batch(np.arange(len(ds)))[k] for ds in held]) for k in ("camera_polar", "pose",
                                                                                         "music", "mask")}
    arch = dataclasses.replace(camera_denoiser_preset("tiny"), dropout=0.0)
    torch.manual_seed(SEED)
    task = CameraDiffusionTask(CameraTaskConfig(model=arch), norms)

    def held_out_loss(t: CameraDiffusionTask) -> float:  # the task's own loss, same noise and dropout draws
        t.eval()
        with torch.no_grad():
            losses = []
            for draw in range(4):
                torch.manual_seed(100 + draw)
                losses.append(float(t(batch).total))
        return float(np.mean(losses))

    untrained = held_out_loss(task)
    x0 = batch["camera_polar"]
    with torch.no_grad():  # an oracle constant: every frame set to the held-out cameras' own mean
        mean_camera = x0.mean(dim=(0, 1)).expand_as(x0)
        constant = float(task.loss(mean_camera, x0, pose=batch["pose"], mask=batch["mask"]).total)
    cfg = TrainConfig(batch_size=16, max_steps=CAMERA_STEPS, lr=1e-3, accelerator="cpu", devices=1, log_every=50,
                      checkpoint_every=10**6, val_every=None, seed=SEED, loggers=("csv",))  # as the full-size check
    res = fit(task, train, None, cfg, tmp_path / "run")
    trained = held_out_loss(res.task)
    print(f"\n[camera denoiser, {CAMERA_STEPS} steps] held-out camera loss: trained {trained:.4f}, untrained "
          f"{untrained:.4f}, held-out mean camera {constant:.4f}")
    assert trained < 0.3 * untrained
    assert trained < constant
