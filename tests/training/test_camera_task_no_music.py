"""Pieces without their song: the no-music flag forces the music condition off in training and in evaluation."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch

from choreocam.core.errors import ConfigError
from choreocam.data.dcm import DcmWindowDataset, fit_dcm_normalizers
from choreocam.models.camera_denoiser import camera_denoiser_preset
from choreocam.pipelines.camera_eval import evaluate_camera_model, load_eval_pieces
from choreocam.training.camera_task import CameraDiffusionTask, CameraTaskConfig
from tests.fixtures.dcm_builders import own_release


@pytest.fixture(scope="module")
def release(tmp_path_factory):
    return own_release(tmp_path_factory.mktemp("own"), fold="quiet")  # Train: the duo (music), Test: quiet (none)


def _task(norms, **drops):
    torch.manual_seed(0)
    cfg = CameraTaskConfig(model=camera_denoiser_preset("tiny"), **drops)
    return CameraDiffusionTask(cfg, norms)


def _capture(task):
    seen = {}
    forward = task.model.forward

    def spy(x_t, t, pose, music, keep_pose, keep_music):
        seen["keep_pose"], seen["keep_music"] = keep_pose.clone(), keep_music.clone()
        return forward(x_t, t, pose, music, keep_pose, keep_music)

    task.model.forward = spy
    return seen


def test_flag_reaches_the_condition_mask(release):
    train = DcmWindowDataset(release, split="Train", music="fact35")
    norms = fit_dcm_normalizers(train)
    test = DcmWindowDataset(release, split="Test", music="fact35", normalizers=norms)
    assert test.piece_has_music.tolist() == [False]
    # no random dropout: the music is kept exactly where the piece has its song
    train.set_normalizers(norms)
    batch = {k: torch.cat([a, b]) for (k, a), b in zip(train.get_batch([0, 1]).items(),
                                                        test.get_batch([0, 1]).values(), strict=True)}
    assert batch["music_available"].tolist() == [True, True, False, False]
    task = _task(norms, dance_drop=0.0, music_drop=0.0)
    seen = _capture(task)
    out = task(batch)
    assert torch.isfinite(out.total)
    assert seen["keep_music"].tolist() == [True, True, False, False] and seen["keep_pose"].all()
    # with dropout the flag still wins: a music-less window never keeps its music
    task = _task(norms, music_drop=0.5)
    seen = _capture(task)
    for _ in range(5):
        task(batch)
        assert not seen["keep_music"][2:].any()
    # a batch without the key (DCM proper, or another dataset) trains as before
    task = _task(norms, dance_drop=0.0, music_drop=0.0)
    seen = _capture(task)
    task({k: v for k, v in batch.items() if k != "music_available"})
    assert seen["keep_music"].all()
    with pytest.raises(ConfigError, match="music_available has 3 rows, the batch 4"):
        task({**batch, "music_available": batch["music_available"][:3]})


def test_evaluation_samples_without_music(release):
    pieces = load_eval_pieces(release, split="Test", music="fact35")
    assert [p.has_music for p in pieces] == [False] and not pieces[0].music.any()
    calls = []

    class Fake:
        def __init__(self, n):
            from choreocam.geometry.camera import CameraPose

            eye = np.tile([0.0, 10.0, 40.0], (n, 1))
            self.pose = CameraPose(eye=eye, x_axis=np.tile([1.0, 0, 0], (n, 1)), y_axis=np.tile([0, 1.0, 0], (n, 1)),
                                   z_axis=np.tile([0, 0, -1.0], (n, 1)))
            self.fov = np.full(n, 30.0)

    def generate(joints, music, **kw):
        calls.append(kw)
        return Fake(len(joints))

    evaluate_camera_model(generate, pieces, extras=False)
    assert calls == [{"music_available": False}]


def test_diffusion_generator_drops_the_music_guidance(release, monkeypatch):
    import choreocam.pipelines.camera as camera_pipeline
    from choreocam.pipelines.camera_eval import camera_generator

    seen = []
    monkeypatch.setattr(camera_pipeline, "generate_camera", lambda m, n, j, mu, *, options, **kw: seen.append(options))
    train = DcmWindowDataset(release, split="Train", music="fact35")
    task = _task(fit_dcm_normalizers(train))
    gen = camera_generator(task.model, task.normalizers, options=dataclasses.replace(
        camera_pipeline.CameraGenerationOptions(), steps=2))
    gen(np.zeros((150, 60, 3)), np.zeros((150, 35)))
    gen(np.zeros((150, 60, 3)), np.zeros((150, 35)), music_available=False)
    assert [o.gw2 for o in seen] == [1.0, 0.0] and [o.gw1 for o in seen] == [1.75, 1.75]
