"""The real WAVEFILE dance on miku_v2.pmd through its camera, with its music (skips without ../shared/samples)."""

from __future__ import annotations

import numpy as np
import pytest

from choreocam.formats.model import read_model
from choreocam.geometry.camera import project_points
from choreocam.render.preview import RenderOptions, load_camera, load_dancer, render_preview, render_storyboard
from choreocam.render.video import AudioTrack
from tests.conftest import sample_file
from tests.render.helpers import base_colour, matches, patch
from tests.render.video_probe import decoded_audio, read_frames, video_info

pytestmark = pytest.mark.usefixtures("gl")
W, H = 320, 180


def test_wavefile_excerpt_through_its_camera(tmp_path):
    dance = sample_file("mmd", "wavefile", "wavefile_v2.vmd")
    camera = sample_file("mmd", "wavefile", "wavefile_camera.vmd")
    music = sample_file("mmd", "wavefile", "wavefile_short.mp3")
    model = sample_file("mmd", "models", "default", "miku_v2.pmd")
    with pytest.warns(UserWarning, match="not found"):  # the sample's eye texture is not included
        dancer = load_dancer(dance, model=model)
    shot = load_camera(camera)
    out = tmp_path / "wave.mp4"
    res = render_preview(dancer, out, shot=shot, music=AudioTrack(music, offset=160 / 30),
                         options=RenderOptions(width=W, height=H, start=20.0, duration=2.0))
    assert res.n_frames == 60
    frames, seconds, _ = video_info(out)
    assert frames == 60 and seconds == pytest.approx(2.0, abs=1 / 30)
    assert len(decoded_audio(out)) / 8000 == pytest.approx(2.0, abs=0.05)

    video = read_frames(out)
    colours = [base_colour(m) for m in read_model(model).materials]
    chest = dancer.asset.bone_names.index("上半身")
    hits = seen = 0
    for k in range(0, 60, 6):
        f = 600 + k
        pose, fov, _, _ = shot.at(f)
        uv, depth = project_points(dancer.points[f, chest][None], pose, fov, aspect=W / H)
        if depth[0] <= 0 or np.abs(uv[0]).max() > 0.9:
            continue
        seen += 1
        row, col = int((1 - uv[0, 1]) / 2 * H), int((uv[0, 0] + 1) / 2 * W)
        pixel = patch(video[k], (row, col), r=1)
        hits += any(bool(matches(pixel, c, tol=40)) for c in colours)
    assert seen >= 5 and hits >= seen - 1

    board = render_storyboard(dancer, tmp_path / "board.png", shot=shot,
                              options=RenderOptions(width=160, height=90, duration=30.0))
    assert board.n_shots == len(board.shots) >= 8
