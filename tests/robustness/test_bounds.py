"""Bounded memory (issue 19 §1.1, 1.8): one number or one edited key frame is refused before any allocation, under
a memory cap so that a regression fails here instead of taking the machine."""

from __future__ import annotations

import time

import numpy as np
import pytest

from choreocam.core.errors import ConfigError
from choreocam.core.limits import MAX_VMD_FRAME, check_fps, check_frame_offset, check_memory, check_seconds
from choreocam.formats.vmd import read_vmd, write_vmd
from tests.robustness.conftest import one_line_error, run_cli


@pytest.fixture(scope="module")
def edited(inputs, tmp_path_factory):
    """Copies of the dance and camera with one key moved to frame 2^31 (a 4-byte edit), and one to 1,000,000."""
    root = tmp_path_factory.mktemp("edited")
    out = {}
    for name, src, section in (("dance", inputs.dance, "bones"), ("camera", inputs.camera, "cameras")):
        for tag, frame in (("far", 2**31), ("long", 1_000_000)):
            m = read_vmd(src)
            getattr(m, section)["frame"][-1] = frame
            out[f"{name}_{tag}"] = root / f"{name}_{tag}.vmd"
            write_vmd(m, out[f"{name}_{tag}"])
    nan = read_vmd(inputs.camera)
    nan.cameras["distance"][1] = np.nan
    out["camera_nan"] = root / "camera_nan.vmd"
    write_vmd(nan, out["camera_nan"])
    return out


def _cases(i, e, tmp):  # noqa: ANN001, ANN202
    song, o = str(i.song), str(tmp)
    return {
        "bake, key at 2^31": (["motion", "bake", "--motion", str(e["dance_far"]), "-o", o + "/a.npz"],
                              "past the last"),
        "bake, 9-hour dance": (["motion", "bake", "--motion", str(e["dance_long"]), "-o", o + "/a.npz"], "GiB"),
        "render 1 s, key at 2^31": (["render", "--motion", str(e["dance_far"]), "--duration", "1", "-o",
                                     o + "/a.mp4", "--quiet"], "past the last"),
        "film, key at 2^31": (["film", song, "--dance", str(e["dance_far"]), "-o", o + "/f", "--no-render",
                               "--quiet"], "past the last"),
        "camera generate, key at 2^31": (["camera", "generate", "--music", song, "--motion", str(e["dance_far"]),
                                          "-o", o + "/c.vmd"], "past the last"),
        "camera sample, key at 2^31": (["camera", "sample", str(e["camera_far"]), "-o", o + "/s.npz"],
                                       "past the last"),
        "camera sample --fps 1e9": (["camera", "sample", str(i.camera), "--fps", "1e9", "-o", o + "/s.npz"],
                                    "frame rate"),
        "music beats --fps 1000": (["music", "beats", song, "--fps", "1000"], "frame rate"),
        "film --music-offset 1e9": (["film", song, "--music-offset", "1e9", "-o", o + "/f", "--no-render",
                                     "--quiet"], "10 hours"),
        "render --start 1e12": (["render", "--motion", str(i.dance), "--start", "1e12", "-o", o + "/a.mp4",
                                 "--quiet"], "10 hours"),
        "render --music-offset 1e12": (["render", "--motion", str(i.dance), "--music", song, "--music-offset",
                                        "1e12", "-o", o + "/a.mp4", "--quiet"], "10 hours"),
        "music generate --seconds 1e9": (["music", "generate", "--seconds", "1e9", "-o", o + "/g.wav"], "at most"),
        "NaN camera distance, sample": (["camera", "sample", str(e["camera_nan"]), "-o", o + "/s.npz"],
                                        "not a finite number"),
        "NaN camera distance, render": (["render", "--motion", str(i.dance), "--camera", str(e["camera_nan"]),
                                         "-o", o + "/a.mp4", "--quiet"], "not a finite number"),
    }


CASES = ["bake, key at 2^31", "bake, 9-hour dance", "render 1 s, key at 2^31", "film, key at 2^31",
         "camera generate, key at 2^31", "camera sample, key at 2^31", "camera sample --fps 1e9",
         "music beats --fps 1000", "film --music-offset 1e9", "render --start 1e12", "render --music-offset 1e12",
         "music generate --seconds 1e9", "NaN camera distance, sample", "NaN camera distance, render"]


@pytest.mark.parametrize("case", CASES)
def test_refused_at_once_under_a_memory_cap(inputs, edited, tmp_path, case):
    args, expected = _cases(inputs, edited, tmp_path)[case]
    t0 = time.perf_counter()
    r = run_cli(args, memory=3 << 30, timeout=90)
    seconds = time.perf_counter() - t0
    assert r.returncode == 2, (r.returncode, r.stderr[-2000:])
    assert expected in one_line_error(r.stderr)
    assert seconds < 60, seconds  # refused before the work, not after it
    assert sorted(p.name for p in tmp_path.iterdir()) == []


def test_limit_functions():
    assert check_fps(30) == 30.0 and check_fps(240) == 240.0
    for bad in (0, -1, 241, float("nan"), float("inf"), True, "30"):
        with pytest.raises(ConfigError, match="frame rate"):
            check_fps(bad)
    assert check_seconds(0, allow_zero=True) == 0.0
    for bad in (0, -1, 36001, float("nan")):
        with pytest.raises(ConfigError, match="10 hours"):
            check_seconds(bad)
    assert check_frame_offset(160.0) == 160 and check_frame_offset(-MAX_VMD_FRAME) == -MAX_VMD_FRAME
    for bad in (1.5, MAX_VMD_FRAME + 1, float("nan")):
        with pytest.raises(ConfigError, match="music offset"):
            check_frame_offset(bad)
    check_memory(1 << 20, what="x")
    with pytest.raises(ConfigError, match="x needs about 1024.0 GiB"):
        check_memory(1 << 40, what="x")


def test_running_out_of_memory_is_one_line(inputs, tmp_path):
    """Within the bounds but past the machine (here a 1-GiB address-space cap): one line, exit 2, nothing written."""
    m = read_vmd(inputs.camera)
    m.cameras["frame"][-1] = 1_000_000
    long_camera = tmp_path / "long.vmd"
    write_vmd(m, long_camera)
    out = tmp_path / "samples.npz"
    r = run_cli(["camera", "sample", str(long_camera), "--fps", "240", "-o", str(out)], memory=1 << 30)
    assert r.returncode == 2
    assert "out of memory" in one_line_error(r.stderr)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["long.vmd"]
