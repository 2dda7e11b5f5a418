from __future__ import annotations

import numpy as np
import pytest
from PIL import Image

from choreocam.convert.mannequin import build_mannequin
from choreocam.core.errors import ConfigError, FormatError
from choreocam.render.preview import (
    RenderOptions,
    load_camera,
    load_dancer,
    parse_size,
    render_preview,
    render_storyboard,
)
from choreocam.render.storyboard import format_time, shot_spans
from choreocam.render.video import AudioTrack
from tests.fixtures.render_builders import away_camera, dance_vmd, front_camera, song
from tests.render.helpers import base_colour, matches, patch, pixel_of
from tests.render.video_probe import decoded_audio, read_frames, video_info

W, H = 320, 180
pytestmark = pytest.mark.usefixtures("gl")


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("scene")
    return {
        "dance": dance_vmd(d / "dance.vmd", frames=60),
        "front": front_camera(d / "front.vmd", frames=60),
        "away": away_camera(d / "away.vmd", frames=60),
        "song": song(d / "song.wav", seconds=61 / 30),
    }


@pytest.fixture(scope="module")
def dancer(files):
    return load_dancer(files["dance"])


def _colours():
    return {m.name_en: base_colour(m) for m in build_mannequin().materials}


def test_shot_video_frames_audio_and_pixels(tmp_path, files, dancer):
    shot = load_camera(files["front"])
    out = tmp_path / "shot.mp4"
    res = render_preview(dancer, out, shot=shot, music=AudioTrack(files["song"]),
                         options=RenderOptions(width=W, height=H))
    assert res.n_frames == 61 and res.width == W
    frames, seconds, meta = video_info(out)
    assert abs(frames - 61) <= 1 and seconds == pytest.approx(61 / 30, abs=1 / 30)
    assert meta["audio_codec"] == "aac"
    assert len(decoded_audio(out)) / 8000 == pytest.approx(61 / 30, abs=0.05)
    video = read_frames(out)
    index = {n: i for i, n in enumerate(dancer.asset.bone_names)}
    top = _colours()["top"]
    for f in (5, 20, 45):
        pos = dancer.points[f]
        chest = (pos[index["上半身2"]] + pos[index["首"]]) / 2
        pose, fov, _, _ = shot.at(f)
        assert matches(patch(video[f], pixel_of(chest, pose, fov, W, H), r=2), top), f"frame {f}"


def test_a_camera_pointed_away_shows_no_dancer(tmp_path, files, dancer):
    out = tmp_path / "away.mp4"
    render_preview(dancer, out, shot=load_camera(files["away"]),
                   options=RenderOptions(width=W, height=H, duration=0.5))
    video = read_frames(out)
    c = _colours()
    for frame in video[::5]:
        for name in ("skin", "top", "hair"):
            assert matches(frame, c[name], tol=20).sum() == 0


def test_both_views_draw_the_frustum_in_the_overview(tmp_path, files, dancer):
    out = tmp_path / "both.mp4"
    res = render_preview(dancer, out, shot=load_camera(files["front"]),
                         options=RenderOptions(width=W, height=H, view="both", start=1.0, duration=0.5))
    assert res.n_frames == 15 and res.width == 2 * W
    video = read_frames(out)
    assert video.shape[1:] == (H, 2 * W, 3)
    yellow = np.array([255, 217, 64])
    right = np.linalg.norm(video[0, :, W:].astype(float) - yellow, axis=-1) < 60
    left = np.linalg.norm(video[0, :, :W].astype(float) - yellow, axis=-1) < 60
    assert right.sum() > 20 and left.sum() == 0
    assert matches(video[0, :, W:], _colours()["top"]).sum() > 10  # the dancer is in the overview


def test_overview_without_camera_and_skeleton_style(tmp_path, files):
    sk = load_dancer(files["dance"], style="skeleton")
    assert sk.points.shape[1:] == (60, 3)
    out = tmp_path / "sk.mp4"
    res = render_preview(sk, out, options=RenderOptions(width=W, height=H, duration=0.2))
    assert res.n_frames == 6 and video_info(out)[0] == 6


def test_storyboard_has_one_tile_per_shot(tmp_path, files, dancer):
    shot = load_camera(files["front"])
    assert shot.cuts.tolist() == [29]
    out = tmp_path / "board.png"
    res = render_storyboard(dancer, out, shot=shot, options=RenderOptions(width=W, height=H))
    assert res.shots == ((0, 30), (30, 61)) and res.n_shots == 2
    with Image.open(out) as im:
        assert im.size[0] == 2 * (W + 8) + 8 and im.size[1] > H
    res = render_storyboard(dancer, tmp_path / "every.png", options=RenderOptions(width=W, height=H), every=0.5)
    assert res.n_shots == 5


def test_errors(tmp_path, files, dancer):
    with pytest.raises(ConfigError, match="view 'shot' needs a camera"):
        render_preview(dancer, tmp_path / "x.mp4", options=RenderOptions(view="shot"))
    with pytest.raises(ConfigError, match="start 9 s is past the end of the motion"):
        render_preview(dancer, tmp_path / "x.mp4", options=RenderOptions(start=9.0))
    with pytest.raises(FormatError, match="this is a camera motion"):
        load_dancer(files["front"])
    with pytest.raises(FormatError, match="has no camera keys"):
        load_camera(files["dance"])
    with pytest.raises(ConfigError, match="view must be one of shot, overview, both"):
        RenderOptions(view="side")
    assert not (tmp_path / "x.mp4").exists()


def test_parse_size_and_helpers():
    assert parse_size("640x360") == (640, 360) and parse_size("1280×720") == (1280, 720)
    for bad in ("640", "641x360", "axb", "8x8"):
        with pytest.raises(ConfigError, match="size"):
            parse_size(bad)
    assert shot_spans(np.array([9, 19, 40]), 5, 30) == [(5, 10), (10, 20), (20, 30)]
    assert format_time(75.5) == "1:15.50" and format_time(3725.0) == "1:02:05.00"
