"""Scoring a camera model on DCM pieces, and the training previews (VMD + storyboard)."""

from __future__ import annotations

import os

import pytest

from choreocam.core.errors import ConfigError
from choreocam.evaluation.suite import CameraPiece
from choreocam.formats.vmd import read_vmd
from choreocam.pipelines.camera import CameraGenerationOptions, generate_camera
from choreocam.pipelines.camera_eval import (
    DcmEvalPiece,
    diffusion_camera_generator,
    evaluate_camera_model,
    predicted_piece,
    write_camera_preview,
)
from tests.pipelines.test_camera_generation import N, setup  # noqa: F401 - the module fixture


def _pieces(model, norm, joints, music, n: int = 3) -> list[DcmEvalPiece]:
    out = []
    for i in range(n):
        cam = generate_camera(model, norm, joints, music, options=CameraGenerationOptions(steps=2, seed=10 + i,
                                                                                        postprocess=False))
        p = cam.pose
        gt = CameraPiece(p.eye, p.x_axis, p.y_axis, p.z_axis, cam.fov, joints, name=f"C_{i}_0")
        out.append(DcmEvalPiece(gt=gt, joints=joints, music=music))
    return out


def test_a_generator_that_returns_the_ground_truth_scores_zero_fid(setup):  # noqa: F811
    model, norm, joints, music = setup
    # each piece has its own music array so that the stand-in generator finds the piece's GT
    pieces = [DcmEvalPiece(gt=p.gt, joints=p.joints, music=p.music.copy())
              for p in _pieces(model, norm, joints, music)]
    by_music = {id(p.music): p for p in pieces}
    calls = []

    class Same:
        def __init__(self, piece):
            self.pose = type("P", (), {"eye": piece.gt.eye, "x_axis": piece.gt.x_axis, "y_axis": piece.gt.y_axis,
                                       "z_axis": piece.gt.z_axis})()
            self.fov = piece.gt.fov

    def generate(j, m):
        calls.append(m.shape)
        return Same(by_music[id(m)])

    rep = evaluate_camera_model(generate, pieces, label="copy", extras=False)
    assert len(calls) == 3
    assert rep.rows["copy"]["FID_k"] == pytest.approx(0.0, abs=1e-6)
    assert rep.rows["copy"]["FID_s"] == pytest.approx(0.0, abs=1e-6)
    assert rep.rows["copy"]["DMR"] == pytest.approx(rep.rows["Ground Truth"]["DMR"])

    # a model's cameras differ from the GT: FID > 0
    rep2 = evaluate_camera_model(diffusion_camera_generator(model, norm, options=CameraGenerationOptions(steps=2)),
                                 pieces, label="model", extras=False)
    assert rep2.rows["model"]["FID_k"] > 1e-3


def test_predicted_piece_checks_the_length(setup):  # noqa: F811
    model, norm, joints, music = setup
    piece = _pieces(model, norm, joints, music, n=1)[0]
    short = generate_camera(model, norm, joints[:200], music[:200], options=CameraGenerationOptions(steps=1))
    with pytest.raises(ConfigError, match="the generated camera has 200 frames, the piece 260"):
        predicted_piece(short, piece)
    with pytest.raises(ConfigError, match="no piece to evaluate"):
        evaluate_camera_model(lambda j, m: None, [])


def test_preview_writes_an_editable_camera_and_a_storyboard(setup, tmp_path):  # noqa: F811
    model, norm, joints, music = setup
    cam = generate_camera(model, norm, joints, music, options=CameraGenerationOptions(steps=2))
    try:
        files = write_camera_preview(cam, joints, tmp_path / "p", title="step 7", size=(160, 90))
    except Exception as err:  # noqa: BLE001
        if os.environ.get("CI") or "OpenGL" not in str(err):
            raise
        pytest.skip(f"no OpenGL: {err}")
    assert [f.name for f in files] == ["camera.vmd", "storyboard.png"]
    motion = read_vmd(files[0])
    assert motion.is_camera_file() and int(motion.cameras["frame"].max()) == N - 1
    from PIL import Image

    with Image.open(files[1]) as im:
        assert im.width >= 160 and im.height >= 90
    only_vmd = write_camera_preview(cam, joints, tmp_path / "q", render=False)
    assert [f.name for f in only_vmd] == ["camera.vmd"]
    with pytest.raises(ConfigError, match=r"joints must be \(260, 60, 3\)"):
        write_camera_preview(cam, joints[:10], tmp_path / "r")
