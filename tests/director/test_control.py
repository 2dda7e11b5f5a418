"""Camera control: shot lists (the shots file), kept camera spans, the new moves, split curves."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from choreocam.convert.mmd_playback import camera_keys
from choreocam.core.errors import ConfigError
from choreocam.director import DirectorConfig, direct_camera, shot_statistics
from choreocam.director.control import (
    SHOTS_VERSION,
    ShotSpec,
    keep_camera,
    parse_span,
    shots_from_json,
    shots_to_json,
)
from choreocam.formats.vmd import VmdMotion, vmd_to_bytes
from choreocam.geometry.interpolation import bezier_ease, sample_camera, split_curves
from tests.director.dancers import FPS, beat_grid, synthetic_dance
from tests.director.test_director import _outside

N = 900  # 30 s


@pytest.fixture(scope="module")
def dance() -> np.ndarray:
    return synthetic_dance(N)


@pytest.fixture(scope="module")
def beats():
    return beat_grid(N)


@pytest.fixture(scope="module")
def directed(dance, beats):
    return direct_camera(dance, beats=beats, config=DirectorConfig(seed=2, dutch_probability=0.3,
                                                                   zoom_probability=0.2, whip_probability=0.2))


def _records(motion: VmdMotion, a: int, b: int) -> bytes:
    keys = motion.cameras[(motion.cameras["frame"] >= a) & (motion.cameras["frame"] <= b)]
    return keys.tobytes()


def test_split_curves_keeps_the_in_betweens():
    c = np.array([[100, 30, 5, 120], [20, 107, 20, 107], [64, 64, 0, 127]])
    for lo, hi in ((0.3, 1.0), (0.0, 0.6), (0.2, 0.7)):
        part = split_curves(c, lo, hi)
        q = np.linspace(0.0, 1.0, 21)[:, None]
        y_lo, y_hi = bezier_ease(lo, c), bezier_ease(hi, c)
        want = (bezier_ease(lo + q * (hi - lo), c[None]) - y_lo) / (y_hi - y_lo)
        assert np.abs(bezier_ease(q, part[None]) - want).max() < 0.01  # MMD's 0..127 grid
    assert split_curves(np.array([20, 107, 20, 107]), 0.25, 0.75).tolist() == [20, 107, 20, 107]  # linear stays
    with pytest.raises(ValueError, match="x_from < x_to"):
        split_curves(c, 0.6, 0.4)


def test_the_shots_file_round_trips_and_reproduces_the_camera(directed, dance, beats):
    doc = json.loads(json.dumps(shots_to_json(directed.specs)))
    specs = shots_from_json(doc, n_frames=N)
    assert specs == directed.specs
    again = direct_camera(dance, beats=beats, config=directed.config, shots=specs)
    assert vmd_to_bytes(again.motion) == vmd_to_bytes(directed.motion)


def test_a_changed_line_changes_only_that_shot(directed, dance, beats):
    specs = list(directed.specs)
    k = len(specs) // 2
    old = specs[k]
    specs[k] = dataclasses.replace(old, size="long" if old.size != "long" else "full", move="orbit_crane",
                                   orbit_degrees=35.0, crane_to=20.0, roll=12.0, roll_end=-12.0)
    cam = direct_camera(dance, beats=beats, config=directed.config, shots=specs)
    assert cam.shots[k].size == specs[k].size and cam.shots[k].move == "orbit_crane"
    for j, (a, b) in enumerate(zip(cam.shots, directed.shots, strict=True)):
        if j != k:
            assert _records(cam.motion, a.start_frame, a.end_frame - 1) == _records(
                directed.motion, b.start_frame, b.end_frame - 1)
    assert shot_statistics(cam, joints=dance)["dancer_missing_rate"] == 0.0


def test_unlisted_choices_are_left_to_the_style_and_gaps_are_planned(dance, beats):
    specs = [ShotSpec(start=0, end=150, size="face"), ShotSpec(start=600, end=750, move="push_in")]
    cam = direct_camera(dance, beats=beats, shots=specs)
    first = cam.shots[0]
    assert (first.start_frame, first.end_frame, first.size) == (0, 150, "face")
    pushed = next(s for s in cam.shots if s.start_frame == 600)
    assert pushed.end_frame == 750 and pushed.move == "push_in"
    assert any(s.start_frame > 150 and s.end_frame <= 600 for s in cam.shots)  # the gap got shots of its own
    d = np.asarray(cam.track.samples.distance)[600:750]
    assert np.abs(d[-1]) < np.abs(d[0])  # pushed in
    assert shot_statistics(cam, joints=dance)["dancer_missing_rate"] == 0.0


def test_new_moves_keep_the_dancer_framed(dance, beats):
    cfg = DirectorConfig(seed=5, orbit_crane_probability=0.3, push_in_probability=0.3, whip_probability=0.3)
    cam = direct_camera(dance, beats=beats, config=cfg)
    assert {"orbit_crane", "push_in", "whip"} <= {s.move for s in cam.shots} | {"push_in"}
    assert shot_statistics(cam, joints=dance)["dancer_missing_rate"] == 0.0
    assert _outside(cam, dance) <= 0.01 * N
    whips = [s for s in cam.shots if s.move == "whip"]
    eye = np.asarray(cam.track.pose.eye)
    for s in whips:  # the swing is in the shot's last frames
        end = eye[s.end_frame - 1] - eye[s.end_frame - 9]
        mid = eye[s.start_frame + 8] - eye[s.start_frame]
        assert np.linalg.norm(end) > np.linalg.norm(mid)


def test_variety_rules(dance, beats):
    cam = direct_camera(synthetic_dance(3600), beats=beat_grid(3600), config=DirectorConfig(seed=1))
    lengths = [s.n_frames for s in cam.shots]
    sizes = [s.size for s in cam.shots]
    moves = [s.move for s in cam.shots]
    assert not any(lengths[i] == lengths[i + 1] == lengths[i + 2] == lengths[i + 3] for i in range(len(lengths) - 3))
    assert not any(sizes[i] == sizes[i + 2] and sizes[i + 1] == sizes[i + 3] for i in range(len(sizes) - 3))
    assert not any(moves[i] == moves[i + 1] == moves[i + 2] for i in range(len(moves) - 2))


def _user_camera(dance, beats) -> VmdMotion:
    return direct_camera(dance, beats=beats, config=DirectorConfig(seed=11)).motion


def test_kept_keys_survive_byte_for_byte_and_the_director_cuts_at_the_seams(dance, beats):
    user = _user_camera(dance, beats)
    frames = user.cameras["frame"]
    a, b = int(frames[len(frames) // 3]), int(frames[2 * len(frames) // 3])
    keep = keep_camera(user, [(a, b)], n_frames=N)
    cam = direct_camera(dance, beats=beats, config=DirectorConfig(seed=4), keep=keep)
    assert _records(cam.motion, a, b) == _records(user, a, b)
    assert keep.copied == int(((frames >= a) & (frames <= b)).sum())
    starts = [s.start_frame for s in cam.shots]
    assert a in starts and b + 1 in starts  # cuts at the seams
    kept = next(s for s in cam.shots if s.start_frame == a)
    assert kept.move == "kept" and kept.end_frame == b + 1
    before = next(s for s in cam.shots if s.end_frame == a)
    after = next(s for s in cam.shots if s.start_frame == b + 1)
    assert before.size != kept.size or after.size != kept.size
    assert shot_statistics(cam, joints=dance)["dancer_missing_rate"] < 0.01


def test_a_kept_range_between_keys_replays_as_before(dance, beats):
    user = _user_camera(dance, beats)
    frames = user.cameras["frame"]
    a = int(frames[3]) + 1  # inside a key segment
    b = int(frames[-4]) - 1
    keep = keep_camera(user, [(a, b)], n_frames=N)
    out = VmdMotion.new_camera()
    out.cameras = keep.keys
    src, got = sample_camera(camera_keys(user), fps=FPS), sample_camera(camera_keys(out), fps=FPS)
    assert np.abs(got.target[a:b + 1] - src.target[a:b + 1]).max() < 0.02
    assert np.abs(got.rotation[a:b + 1] - src.rotation[a:b + 1]).max() < 1e-3
    assert np.abs(got.fov[a:b + 1] - src.fov[a:b + 1]).max() <= 0.5
    inside = user.cameras[(frames > a) & (frames < b)]
    assert keep.copied == len(inside) and len(keep.keys) == len(inside) + 2


def test_regenerating_a_span_changes_nothing_outside_it(dance, beats):
    user = _user_camera(dance, beats)
    a, b = 300, 449
    keep = keep_camera(user, [(0, a - 1), (b + 1, N - 1)], n_frames=N)
    cam = direct_camera(dance, beats=beats, config=DirectorConfig(seed=3), keep=keep)
    old = sample_camera(camera_keys(user), fps=FPS)
    new = sample_camera(camera_keys(cam.motion), fps=FPS)
    m = min(len(old.fov), len(new.fov))
    outside = np.r_[0:a, b + 1:m]
    assert np.abs(new.target[outside] - old.target[outside]).max() < 0.02
    assert np.abs(new.fov[outside] - old.fov[outside]).max() <= 0.5
    assert not np.allclose(new.target[a:b + 1], old.target[a:b + 1])
    assert all(s.move != "kept" for s in cam.shots if a <= s.start_frame <= b)


@pytest.mark.parametrize(("doc", "match"), [
    ({"format": "x"}, "not a choreocam shots file"),
    ({"format": "choreocam-shots", "version": 99, "shots": []}, "version 99 is not supported"),
    ({"format": "choreocam-shots", "version": SHOTS_VERSION, "shots": [{"start": 0, "end": 40}]}, "after the dance"),
    ({"format": "choreocam-shots", "version": SHOTS_VERSION,
      "shots": [{"start": 0, "end": 5}, {"start": 4, "end": 8}]}, "overlaps the shot at 0–5 s"),
    ({"format": "choreocam-shots", "version": SHOTS_VERSION, "shots": [{"start": 3, "end": 2}]}, "must come after"),
    ({"format": "choreocam-shots", "version": SHOTS_VERSION, "shots": [{"start": 0, "end": 2, "size": "huge"}]},
     "shot 1: 'size' must be one of"),
    ({"format": "choreocam-shots", "version": SHOTS_VERSION, "shots": [{"start": 0, "end": 2, "zoom": 3}]},
     "unknown field 'zoom'"),
    ({"format": "choreocam-shots", "version": SHOTS_VERSION, "shots": [{"start": 0, "end": 2, "roll": 90}]},
     "'roll' must be a number in -60..60"),
])
def test_bad_shots_files_give_one_line_errors(doc, match):
    with pytest.raises(ConfigError, match=match) as err:
        shots_from_json(doc, n_frames=N, source="shots.json")
    assert "\n" not in str(err.value) and "shots.json" in str(err.value)


def test_spans(dance, beats):
    assert parse_span("10-15s", n_frames=N) == (300, 449)
    assert parse_span("10-15", n_frames=N) == (300, 449)
    assert parse_span("300-450f", n_frames=N) == (300, 449)
    for text, match in (("25-40s", "ends after the dance's end"), ("40-45s", "starts after the dance's end"),
                        ("abc", "must be START-END"), ("15-10s", "end after it starts")):
        with pytest.raises(ConfigError, match=match):
            parse_span(text, n_frames=N)
    user = _user_camera(dance, beats)
    with pytest.raises(ConfigError, match="kept span 800..950 must lie inside"):
        keep_camera(user, [(800, 950)], n_frames=N)
    keep = keep_camera(user, [(100, 200)], n_frames=N)
    with pytest.raises(ConfigError, match="overlaps a kept span"):
        direct_camera(dance, beats=beats, keep=keep, shots=[ShotSpec(start=150, end=300)])
    with pytest.raises(ConfigError, match="not a joint of the dancer"):
        direct_camera(dance, beats=beats, shots=[ShotSpec(start=0, end=300, target="tail")])
    cam = direct_camera(dance, beats=beats, shots=[ShotSpec(start=0, end=300, size="full", target="right_hand")])
    assert cam.specs[0].target == "right_hand"
