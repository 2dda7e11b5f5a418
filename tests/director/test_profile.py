"""Tests of choreocam.director.profile: camera style statistics on hand-built cameras, pooling, distance."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from choreocam.convert.mmd_playback import sample_camera_track
from choreocam.core.errors import ConfigError
from choreocam.director.analysis import cut_starts
from choreocam.director.profile import camera_profile, pool_profiles, profile_distance, profile_from_json
from choreocam.formats.vmd import read_vmd
from tests.director.dancers import FPS, beat_grid, rest_pose
from tests.fixtures.render_builders import camera_vmd

N = 300


def _still_dancer(n: int = N) -> np.ndarray:
    return np.tile(rest_pose()[None], (n, 1, 1))


def _profile(tmp_path, keys, *, beats=None, name="cam.vmd"):
    motion = read_vmd(camera_vmd(tmp_path / name, keys))
    track = sample_camera_track(motion, fps=FPS)
    return camera_profile(track, _still_dancer(len(track.samples.fov)), cut_starts(motion), fps=FPS, beats=beats,
                          phrase_frames=[0], source=name)


def test_a_dutch_roll_is_measured(tmp_path):
    roll = _profile(tmp_path, [(0, -40.0, (0, 10, 0), (0, 0, math.radians(12)), 30),
                               (N - 1, -40.0, (0, 10, 0), (0, 0, math.radians(12)), 30)])
    assert roll.distribution("roll")["dutch"] == pytest.approx(1.0)
    level = _profile(tmp_path, [(0, -40.0, (0, 10, 0), (0, 0, 0), 30), (N - 1, -40.0, (0, 10, 0), (0, 0, 0), 30)],
                     name="level.vmd")
    assert level.distribution("roll")["level"] == pytest.approx(1.0)
    assert level.distribution("move")["static"] == 1.0 and level.scalar("zooms_per_minute") == 0.0
    assert level.distribution("facing")["front"] == pytest.approx(1.0)
    assert level.distribution("vertical")["eye"] == pytest.approx(1.0)
    assert level.scalar("dancer_missing") == 0.0 and level.scalar("head_on_screen") == pytest.approx(1.0)


def test_a_zoom_from_30_to_20_degrees(tmp_path):
    p = _profile(tmp_path, [(0, -40.0, (0, 10, 0), (0, 0, 0), 30), (N - 1, -40.0, (0, 10, 0), (0, 0, 0), 20)])
    assert p.n_shots == 1 and p.distribution("move")["zoom"] == 1.0
    assert p.scalar("zooms_per_minute") == pytest.approx(60.0 / (N / FPS))
    fov = p.distribution("fov")
    assert fov["<20"] == 0.0 and fov["<25"] > 0.4 and fov["<30"] > 0.4  # 20..30 degrees, evenly
    # MMD's rotation x < 0 tilts the view down (a high angle), > 0 up (a low angle)
    high = _profile(tmp_path, [(0, -40.0, (0, 10, 0), (math.radians(-20), 0, 0), 30),
                               (N - 1, -40.0, (0, 10, 0), (math.radians(-20), 0, 0), 30)], name="high.vmd")
    low = _profile(tmp_path, [(0, -40.0, (0, 10, 0), (math.radians(25), 0, 0), 30),
                              (N - 1, -40.0, (0, 10, 0), (math.radians(25), 0, 0), 30)], name="low.vmd")
    assert high.distribution("vertical")["high"] == 1.0 and low.distribution("vertical")["low"] == 1.0

def test_cuts_on_every_downbeat(tmp_path):
    beats = beat_grid(N)  # 120 BPM, first beat at frame 6, a downbeat every 4 beats (60 frames)
    keys, pose = [], [(-40.0, (0, 10, 0), (0, 0, 0), 30), (-25.0, (0, 12, 0), (0, 0.4, 0), 25)]
    downs = [int(f) for f in beats.downbeat_frames if 0 < f < N - 1]
    bounds = [0, *downs, N - 1]
    for k, (a, b) in enumerate(zip(bounds[:-1], bounds[1:], strict=True)):
        d, t, r, f = pose[k % 2]
        keys.append((a, d, t, r, f))
        keys.append((b - 1, d, t, r, f))  # the next shot's key at b: a cut pair (b - 1, b)
    p = _profile(tmp_path, keys, beats=beats)
    assert p.n_cuts == len(downs)
    assert p.distribution("cut_on")["downbeat"] == pytest.approx(1.0)
    assert p.shots_per_minute == pytest.approx(60.0 * (len(downs) + 1) / p.seconds)


def test_pooling_and_distance(tmp_path):
    a = _profile(tmp_path, [(0, -40.0, (0, 10, 0), (0, 0, math.radians(12)), 30),
                            (N - 1, -40.0, (0, 10, 0), (0, 0, math.radians(12)), 30)], name="a.vmd")
    b = _profile(tmp_path, [(0, -40.0, (0, 10, 0), (0, 0, 0), 30), (N - 1, -40.0, (0, 10, 0), (0, 0, 0), 20)],
                 name="b.vmd")
    both = pool_profiles([a, b])
    assert both.frames == a.frames + b.frames and both.n_shots == 2 and both.sources == ["a.vmd", "b.vmd"]
    assert both.counts["roll"]["dutch"] == a.counts["roll"]["dutch"] + b.counts["roll"]["dutch"]
    assert profile_distance(a, a)["total"] == 0.0
    d_ab, d_ba = profile_distance(a, b), profile_distance(b, a)
    assert d_ab == d_ba and 0 < d_ab["total"] <= 1 and d_ab["roll"] == pytest.approx(1.0)
    assert profile_distance(pool_profiles([a, a]), a)["total"] == pytest.approx(0.0)
    # the pooled style lies between its members
    assert profile_distance(both, a)["roll"] == pytest.approx(0.5)
    back = profile_from_json(json.loads(json.dumps(both.to_json())))
    assert profile_distance(back, both)["total"] == 0.0 and back.counts == both.counts


def test_bad_profiles(tmp_path):
    p = _profile(tmp_path, [(0, -40.0, (0, 10, 0), (0, 0, 0), 30), (N - 1, -40.0, (0, 10, 0), (0, 0, 0), 30)])
    doc = p.to_json()
    with pytest.raises(ConfigError, match="camera profile version 2"):
        profile_from_json({**doc, "version": 2}, source="old.json")
    with pytest.raises(ConfigError, match="not a choreocam camera profile"):
        profile_from_json({"format": "something"}, source="x.json")
    broken = json.loads(json.dumps(doc))
    del broken["counts"]["roll"]["dutch"]
    with pytest.raises(ConfigError, match="counts.roll must have the bins"):
        profile_from_json(broken, source="b.json")
    with pytest.raises(ConfigError, match="at least one camera profile"):
        pool_profiles([])


def test_profile_commands(tmp_path, capsys):
    """camera profile / pool / distance from the command line, and their one-line errors."""
    from choreocam.cli.main import main
    from tests.fixtures.render_builders import dance_vmd

    cam = camera_vmd(tmp_path / "cam.vmd", [(0, -40.0, (0, 10, 0), (0, 0, 0.2), 30),
                                            (N - 1, -40.0, (0, 10, 0), (0, 0, 0.2), 20)])
    dance = dance_vmd(tmp_path / "dance.vmd")
    assert main(["camera", "profile", str(cam), "--motion", str(dance), "-o", str(tmp_path / "a.json")]) == 0
    assert "| roll |" in capsys.readouterr().out
    assert main(["camera", "pool", str(tmp_path / "a.json"), str(tmp_path / "a.json"), "-o",
                 str(tmp_path / "style.json")]) == 0
    assert main(["camera", "distance", str(tmp_path / "a.json"), str(tmp_path / "style.json")]) == 0
    assert "| total | 0.000 |" in capsys.readouterr().out
    assert main(["camera", "profile", str(dance), "--motion", str(dance)]) == 2
    err = capsys.readouterr().err
    assert "no camera keys" in err and len(err.strip().splitlines()) == 1
    doc = json.loads((tmp_path / "a.json").read_text())
    (tmp_path / "old.json").write_text(json.dumps({**doc, "version": 0}))
    assert main(["camera", "distance", str(tmp_path / "a.json"), str(tmp_path / "old.json")]) == 2
    assert "version 0" in capsys.readouterr().err


def test_profile_plot(tmp_path):
    from PIL import Image

    from choreocam.render.plots import plot_camera_profile

    p = _profile(tmp_path, [(0, -40.0, (0, 10, 0), (0, 0, 0.2), 30), (N - 1, -40.0, (0, 10, 0), (0, 0, 0.2), 20)])
    assert p.shots and p.shots[0]["start_s"] == 0.0 and p.shots[-1]["end_s"] == pytest.approx(p.seconds)
    out = plot_camera_profile({"a": {k: p.distribution(k) for k in ("size", "roll")}}, tmp_path / "p.png",
                              shots=[(s["start_s"], s["end_s"], s["size"]) for s in p.shots])
    with Image.open(out) as im:
        assert im.size[0] > 500 and len(set(im.convert("RGB").getdata())) > 10  # drawn, not blank
    with pytest.raises(ConfigError, match="expected start < end"):
        plot_camera_profile({"a": {}}, tmp_path / "q.png", shots=[(2.0, 1.0, "full")])
    with pytest.raises(ConfigError, match="PNG"):
        plot_camera_profile({"a": {"size": p.distribution("size")}}, tmp_path / "q.jpg")


def test_styles_drive_the_director(tmp_path, capsys):
    """--style: classic (the old director), animator (the shipped pool), or any profile JSON."""
    from choreocam.cli.main import main
    from choreocam.director.profile import load_style, style_config
    from tests.fixtures.render_builders import dance_vmd, song

    assert load_style("classic") is None
    animator = load_style("animator")
    assert len(animator.sources) == 5 and animator.shots == []  # pooled counts only
    cfg = style_config(animator, seed=4)
    assert cfg.seed == 4 and cfg.dutch_probability > 0.1 and cfg.zoom_probability > 0.05
    assert cfg.mean_shot_seconds == pytest.approx(60.0 / animator.shots_per_minute)
    rolled = _profile(tmp_path, [(0, -40.0, (0, 10, 0), (0, 0, math.radians(15)), 30),
                                 (N - 1, -40.0, (0, 10, 0), (0, 0, math.radians(15)), 30)], name="r.vmd")
    assert style_config(rolled).dutch_probability == pytest.approx(1.0)
    (tmp_path / "rolled.json").write_text(json.dumps(rolled.to_json()))
    wav = song(tmp_path / "s.wav", seconds=4.0)
    dance = dance_vmd(tmp_path / "d.vmd", frames=120)
    for style in ("classic", "animator", str(tmp_path / "rolled.json")):
        assert main(["camera", "generate", "--music", str(wav), "--motion", str(dance), "--style", style, "-o",
                     str(tmp_path / "c.vmd"), "--force"]) == 0
    assert "dancer missing in 0.0 %" in capsys.readouterr().out
    assert main(["camera", "generate", "--music", str(wav), "--motion", str(dance), "--style",
                 str(tmp_path / "none.json"), "-o", str(tmp_path / "c.vmd"), "--force"]) == 2
    err = capsys.readouterr().err
    assert "style profile" in err and len(err.strip().splitlines()) == 1
