"""Memory follows the excerpt shown, not the motion's length (issue 19 §1.1): ``render`` and ``storyboard`` play
only the frames they draw, and a window of a bake equals the same frames of the whole bake."""

from __future__ import annotations

import re
import time

import numpy as np
import pytest
from PIL import Image

from choreocam.convert.mannequin import build_mannequin
from choreocam.convert.mmd_playback import bake_motion, bone_keys_for_model, ik_enabled, played_frames
from choreocam.core.errors import ConfigError
from choreocam.formats.vmd import IK_BONE_DTYPE, VmdIkKey, read_vmd, write_vmd
from choreocam.geometry.interpolation import sample_bones, sample_times
from choreocam.render.preview import RenderOptions, load_camera, load_dancer, render_preview, render_storyboard
from tests.render.video_probe import video_info
from tests.robustness.conftest import one_line_error, run_cli

LONG_FRAME = 1_000_000  # 9.3 hours: inside MAX_VMD_FRAME, far over the memory budget for a whole bake


def _ik_keys(frame: int, enabled: int) -> VmdIkKey:
    bones = np.zeros(2, IK_BONE_DTYPE)
    bones[0] = ("左足ＩＫ".encode("cp932"), enabled)
    bones[1] = ("右つま先ＩＫ".encode("cp932"), enabled)
    return VmdIkKey(frame=frame, visible=1, bones=bones)


@pytest.fixture(scope="module")
def dances(inputs, tmp_path_factory):
    """The generated dance with two IK bones switched off at frame 50 and on again at 120 (and the IK section
    extended past the last bone key), and a copy of the plain dance with its last key moved to frame 1,000,000."""
    root = tmp_path_factory.mktemp("window")
    ik = read_vmd(inputs.dance)
    ik.ik = [*ik.ik, _ik_keys(50, 0), _ik_keys(120, 1), _ik_keys(int(ik.bones["frame"].max()) + 3, 0)]
    write_vmd(ik, root / "ik.vmd")
    long = read_vmd(inputs.dance)
    long.bones["frame"][-1] = LONG_FRAME
    write_vmd(long, root / "long.vmd")
    return {"ik": root / "ik.vmd", "long": root / "long.vmd"}


@pytest.mark.parametrize("fps", [30.0, 60.0])
def test_a_window_equals_the_same_frames_of_the_whole_bake(dances, fps):
    model, motion = build_mannequin(), read_vmd(dances["ik"])
    total = played_frames(model, motion, fps=fps)
    whole = bake_motion(model, motion, fps=fps, n_frames=total + 12)  # a few frames past the last key
    assert whole.first_frame == 0
    names = model.skeleton.names
    on = ik_enabled(motion, names, total + 12, fps=fps)
    switched = on[:, names.index("左足ＩＫ")]
    assert switched.any() and not switched.all()  # the windows cross IK switches
    keys, _ = bone_keys_for_model(motion, names)
    samples = sample_bones(keys, len(names), fps=fps, n_frames=total + 12)
    mid = total // 2 - 7
    for first, n in ((0, 25), (mid, 31), (total - 4, 9), (total + 3, 9)):
        part = bake_motion(model, motion, fps=fps, first_frame=first, n_frames=n)
        assert part.first_frame == first and part.n_frames == n
        np.testing.assert_array_equal(part.world, whole.world[first:first + n])
        np.testing.assert_array_equal(part.positions, whole.positions[first:first + n])
        np.testing.assert_array_equal(ik_enabled(motion, names, n, fps=fps, first_frame=first), on[first:first + n])
        s = sample_bones(keys, len(names), fps=fps, n_frames=n, first_frame=first)
        np.testing.assert_array_equal(s.times, samples.times[first:first + n])
        np.testing.assert_array_equal(s.translation, samples.translation[first:first + n])
        np.testing.assert_array_equal(s.rotation, samples.rotation[first:first + n])
    # without n_frames a window runs to the last key (and is empty past it)
    tail = bake_motion(model, motion, fps=fps, first_frame=mid)
    assert tail.n_frames == total - mid
    np.testing.assert_array_equal(tail.world, whole.world[mid:total])
    assert bake_motion(model, motion, fps=fps, first_frame=total + 3).n_frames == 0
    np.testing.assert_array_equal(sample_times(3, fps, first_frame=5), np.arange(5, 8) * (30.0 / fps))


def test_a_bad_first_frame_is_refused(dances):
    model, motion = build_mannequin(), read_vmd(dances["ik"])
    for bad in (-1, 1.5, True, float("nan"), "3", 1_080_001):
        with pytest.raises(ConfigError, match="first_frame must be a whole number"):
            bake_motion(model, motion, first_frame=bad, n_frames=1)
    with pytest.raises(ConfigError, match="first_frame"):
        sample_times(2, 60.0, first_frame=2_160_001)
    assert sample_times(1, 60.0, first_frame=2_159_999)[0] == pytest.approx(1_079_999.5)


@pytest.mark.usefixtures("gl")
def test_a_windowed_dancer_draws_what_the_whole_one_draws(inputs, dances, tmp_path):
    whole = load_dancer(dances["ik"])
    options = RenderOptions(width=96, height=54, view="both", start=2.0, duration=1.5, samples=0)
    part = load_dancer(dances["ik"], start=options.start, duration=options.duration)
    assert part.n_frames == whole.n_frames and part.first_frame == 60 and len(part.points) == 45
    np.testing.assert_array_equal(part.points, whole.points[60:105])
    np.testing.assert_array_equal(part.pose(70), whole.pose(70))
    shot = load_camera(inputs.camera)
    images = []
    for name, dancer in (("whole", whole), ("part", part)):
        res = render_storyboard(dancer, tmp_path / f"{name}.png", shot=shot, options=options)
        assert res.shots and res.shots[0][0] == 60 and res.shots[-1][1] == 105
        with Image.open(tmp_path / f"{name}.png") as im:
            images.append(np.asarray(im.convert("RGB")))
    np.testing.assert_array_equal(images[0], images[1])  # same poses, frame numbers and time stamps
    res = render_preview(part, tmp_path / "p.mp4", shot=shot, options=options)
    assert res.n_frames == 45 and video_info(tmp_path / "p.mp4")[0] == 45
    # past the motion's end the last pose holds, as for the whole dancer
    late = load_dancer(dances["ik"], start=whole.n_frames / 30 + 1, duration=1, style="skeleton")
    assert len(late.points) == 1 and late.first_frame == whole.n_frames - 1
    with pytest.raises(ConfigError, match="holds motion frames 60..104 only, not frame 30"):
        render_preview(part, tmp_path / "q.mp4", shot=shot, options=RenderOptions(start=1.0, duration=1.0))


@pytest.mark.usefixtures("gl")
def test_one_second_of_a_nine_hour_dance_renders_under_a_memory_cap(inputs, dances, tmp_path):
    out = tmp_path / "one.mp4"
    t0 = time.perf_counter()
    r = run_cli(["render", "--motion", str(dances["long"]), "--camera", str(inputs.camera), "--music",
                 str(inputs.song), "--start", "2", "--duration", "1", "--size", "160x90", "--msaa", "0", "--quiet",
                 "-o", str(out)], memory=3 << 30, timeout=90)
    seconds = time.perf_counter() - t0
    assert r.returncode == 0, r.stderr[-2000:]
    assert "30 frames" in r.stdout and seconds < 45, (r.stdout, seconds)
    assert video_info(out)[0] == 30
    board = tmp_path / "board.png"
    r = run_cli(["storyboard", "--motion", str(dances["long"]), "--view", "overview", "--start", "3000",
                 "--duration", "20", "--size", "96x54", "-o", str(board)], memory=3 << 30, timeout=90)
    assert r.returncode == 0 and board.is_file(), r.stderr[-2000:]


def test_the_whole_nine_hour_dance_is_still_refused(dances, tmp_path):
    long = str(dances["long"])
    for args in (["motion", "bake", "--motion", long, "-o", str(tmp_path / "a.npz")],
                 ["render", "--motion", long, "--start", "2", "--quiet", "-o", str(tmp_path / "a.mp4")]):
        t0 = time.perf_counter()
        r = run_cli(args, memory=3 << 30, timeout=90)
        assert r.returncode == 2, (args, r.stderr[-2000:])
        assert re.search(r"long\.vmd: playing \d{6,} frames .* GiB of memory", one_line_error(r.stderr))
        assert time.perf_counter() - t0 < 45
    assert list(tmp_path.iterdir()) == []
