from __future__ import annotations

import numpy as np
import pytest

from choreocam.cli.main import main
from tests.fixtures.render_builders import dance_vmd, front_camera, song
from tests.render.video_probe import decoded_audio, video_info

pytestmark = pytest.mark.usefixtures("gl")


def test_render_command(tmp_path, capsys):
    dance, cam = dance_vmd(tmp_path / "d.vmd", frames=30), front_camera(tmp_path / "c.vmd", frames=30)
    music = song(tmp_path / "s.wav", seconds=2.0)
    out = tmp_path / "p.mp4"
    code = main(["render", "--motion", str(dance), "--camera", str(cam), "--music", str(music), "--music-offset",
                 "6", "--size", "160x90", "--view", "both", "--msaa", "0", "--quiet", "-o", str(out)])
    assert code == 0
    msg = capsys.readouterr().out
    assert "31 frames" in msg and "320x90" in msg and "music from s.wav" in msg
    frames, _, meta = video_info(out)
    assert frames == 31 and meta["size"] == (320, 90)
    y = decoded_audio(out)
    assert np.abs(y[: int(0.18 * 8000)]).max() < 1e-3  # 6 frames (0.2 s) of silence before the song
    assert np.abs(y[int(0.25 * 8000):]).max() > 5e-3


def test_storyboard_command(tmp_path, capsys):
    dance, cam = dance_vmd(tmp_path / "d.vmd", frames=60), front_camera(tmp_path / "c.vmd", frames=60)
    out = tmp_path / "b.png"
    assert main(["storyboard", "--motion", str(dance), "--camera", str(cam), "-o", str(out)]) == 0
    assert "2 shots" in capsys.readouterr().out and out.is_file()


@pytest.mark.parametrize(("args", "message"), [
    (["--size", "641x360"], "even numbers of pixels"),
    (["--view", "shot"], "needs a camera"),
    (["--music-offset", "5"], "--music-offset needs --music"),
    (["--start", "99"], "past the end of the motion"),
    (["--msaa", "3"], "--msaa must be 0, 2, 4, 8 or 16"),
])
def test_render_errors_are_one_line(tmp_path, capsys, args, message):
    dance = dance_vmd(tmp_path / "d.vmd", frames=30)
    code = main(["render", "--motion", str(dance), "--quiet", "-o", str(tmp_path / "p.mp4"), *args])
    err = capsys.readouterr().err
    assert code == 2 and message in err and err.count("\n") == 1
    assert not (tmp_path / "p.mp4").exists()


def test_render_refuses_to_overwrite_its_input(tmp_path, capsys):
    dance = dance_vmd(tmp_path / "d.vmd", frames=30)
    clip = tmp_path / "song.mp4"
    clip.write_bytes(b"x")
    code = main(["render", "--motion", str(dance), "--music", str(clip), "--quiet", "-o", str(clip)])
    assert code == 2 and "would overwrite the input" in capsys.readouterr().err
    assert clip.read_bytes() == b"x"
