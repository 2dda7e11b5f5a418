from __future__ import annotations

import numpy as np
import pytest

from choreocam.core.errors import ConfigError, UsageError
from choreocam.render.video import AudioTrack, VideoWriter, audio_alignment
from tests.fixtures.render_builders import song
from tests.render.video_probe import decoded_audio, loudest_time, read_frames, video_info


def _frames(n: int, w: int = 64, h: int = 48) -> list[np.ndarray]:
    out = []
    for i in range(n):
        f = np.zeros((h, w, 3), np.uint8)
        f[:, : w // 2] = (200, 40, 40)
        f[:, w // 2:] = (40, 40, 200) if i % 2 else (40, 200, 40)
        out.append(f)
    return out


def test_audio_alignment_known_answers():
    assert audio_alignment(0.0, 160 / 30) == (0.0, pytest.approx(5.3333333))
    assert audio_alignment(10.0, 160 / 30) == (pytest.approx(10 - 5.3333333), 0.0)
    assert audio_alignment(2.0, 0.0) == (2.0, 0.0)


def test_writes_h264_with_the_frame_count_and_colours(tmp_path):
    out = tmp_path / "v.mp4"
    with VideoWriter(out, width=64, height=48, fps=30.0) as w:
        for f in _frames(45):
            w.write(f)
    frames, seconds, meta = video_info(out)
    assert frames == 45 and seconds == pytest.approx(1.5, abs=1 / 30)
    assert meta["codec"] == "h264" and meta["fps"] == 30.0
    back = read_frames(out)
    assert np.abs(back[0, 24, 10].astype(int) - [200, 40, 40]).max() < 20
    assert np.abs(back[1, 24, 50].astype(int) - [40, 40, 200]).max() < 20
    assert np.abs(back[2, 24, 50].astype(int) - [40, 200, 40]).max() < 20
    assert not list(tmp_path.glob("*.part"))


@pytest.mark.parametrize(("start", "offset", "expected"), [(0.0, 0.0, 1.0), (0.0, 0.5, 1.5), (0.6, 0.0, 0.4)])
def test_music_is_aligned_to_the_motion(tmp_path, start, offset, expected):
    music = song(tmp_path / "s.wav", seconds=3.0, burst_at=1.0)
    out = tmp_path / "v.mp4"
    with VideoWriter(out, width=64, height=48, fps=30.0, audio=AudioTrack(music, offset=offset), start=start) as w:
        w.open(60)
        for f in _frames(60):
            w.write(f)
    y = decoded_audio(out)
    assert len(y) / 8000 == pytest.approx(2.0, abs=0.05)  # cut at the video's length
    assert loudest_time(y) == pytest.approx(expected, abs=0.04)


def test_an_error_leaves_no_file(tmp_path):
    out = tmp_path / "v.mp4"
    with pytest.raises(RuntimeError), VideoWriter(out, width=64, height=48, fps=30.0) as w:
        w.write(_frames(1)[0])
        raise RuntimeError("boom")
    assert not out.exists() and not list(tmp_path.iterdir())


def test_an_existing_file_survives_a_failed_write(tmp_path):
    out = tmp_path / "v.mp4"
    out.write_bytes(b"old")
    with pytest.raises(ConfigError, match=r"video frame must be \(48, 64, 3\) uint8"), \
            VideoWriter(out, width=64, height=48, fps=30.0) as w:
        w.write(np.zeros((10, 10, 3), np.uint8))
    assert out.read_bytes() == b"old"


def test_bad_arguments(tmp_path):
    with pytest.raises(ConfigError, match="must be an .mp4"):
        VideoWriter(tmp_path / "v.avi", width=64, height=48, fps=30)
    with pytest.raises(ConfigError, match="must be even"):
        VideoWriter(tmp_path / "v.mp4", width=63, height=48, fps=30)
    with pytest.raises(ConfigError, match="fps must be positive"):
        VideoWriter(tmp_path / "v.mp4", width=64, height=48, fps=0)
    with pytest.raises(UsageError, match="none.wav: music file does not exist"):
        VideoWriter(tmp_path / "v.mp4", width=64, height=48, fps=30, audio=AudioTrack(tmp_path / "none.wav"))
    clip = tmp_path / "clip.mp4"
    clip.write_bytes(b"a video with sound")
    with pytest.raises(UsageError, match="would overwrite the input file"):
        VideoWriter(clip, width=64, height=48, fps=30, audio=AudioTrack(clip))
    with pytest.raises(ConfigError, match="no frames were written"):
        VideoWriter(tmp_path / "v.mp4", width=64, height=48, fps=30).close()
