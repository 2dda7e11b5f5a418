"""direct_camera on synthetic dancers: framing, cuts, the 180-degree rule, keys, VMD round trip, seeds, errors."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from choreocam.audio.beats import BeatInfo
from choreocam.convert.mmd_playback import sample_camera_track
from choreocam.core.errors import ConfigError
from choreocam.director import (
    FRAMING,
    DirectorConfig,
    direct_camera,
    rule_of_180_violations,
    shot_statistics,
)
from choreocam.director.shots import resolve_body
from choreocam.formats.vmd import camera_cuts, read_vmd, vmd_to_bytes, write_vmd
from choreocam.geometry.camera import CameraPose, joint_visibility
from choreocam.geometry.skeletons import DCM_JOINTS
from tests.director.dancers import FPS, beat_grid, synthetic_dance

N = 1800  # one minute


@pytest.fixture(scope="module")
def dance() -> np.ndarray:
    return synthetic_dance(N)


@pytest.fixture(scope="module")
def beats() -> BeatInfo:
    return beat_grid(N)


@pytest.fixture(scope="module")
def directed(dance, beats):
    return direct_camera(dance, beats=beats)


def _outside(directed, dance) -> int:
    """Frames in which part of the framed body part is outside the frame."""
    body = resolve_body(dance)
    p = directed.track.pose
    out = 0
    for s in directed.shots:
        sl = slice(s.start_frame, s.end_frame)
        pose = CameraPose(p.eye[sl], p.x_axis[sl], p.y_axis[sl], p.z_axis[sl])
        vis = joint_visibility(body.part_points(FRAMING[s.size].contain)[sl], pose, directed.track.samples.fov[sl])
        out += int((~vis.all(axis=1)).sum())
    return out


def test_dancer_stays_in_frame_and_the_framed_part_too(directed, dance):
    stats = shot_statistics(directed, joints=dance)
    assert stats["dancer_missing_rate"] < 0.01
    assert _outside(directed, dance) <= 0.01 * N


def test_shots_cover_the_dance_and_respect_the_minimum_length(directed):
    cfg = directed.config
    shots = directed.shots
    assert shots[0].start_frame == 0 and shots[-1].end_frame == N
    assert all(a.end_frame == b.start_frame for a, b in zip(shots[:-1], shots[1:], strict=True))
    assert min(s.n_frames for s in shots) >= round(cfg.min_shot_seconds * FPS)
    assert len(shots) >= 8  # a minute at ~3.5 s per shot
    assert all(a.size != b.size for a, b in zip(shots[:-1], shots[1:], strict=True))  # a cut changes the size


def test_cuts_fall_on_beats_and_are_key_pairs(directed, beats):
    cuts = directed.cuts
    assert np.array_equal(cuts, [s.start_frame for s in directed.shots[1:]])
    dist = np.abs(cuts[:, None] - beats.beat_frames[None, :]).min(axis=1)
    assert dist.max() <= 1
    # in the VMD each cut is a key pair one frame apart: keys at c - 1 and c
    assert np.array_equal(camera_cuts(directed.motion.cameras) + 1, cuts)


def test_no_consecutive_shots_break_the_180_degree_rule(directed, dance):
    assert rule_of_180_violations(directed.track, dance, directed.cuts) == []


def test_keys_are_few_and_view_angles_integer(directed):
    cams = directed.motion.cameras
    assert cams["frame"].max() == N - 1 and cams["frame"].min() == 0
    interior = len(cams) - 2 * len(directed.shots)
    assert interior / N < 0.1, len(cams)
    fov = directed.track.samples.fov
    assert np.array_equal(fov, np.round(fov))
    for s in directed.shots:
        lo, hi = FRAMING[s.size].fov
        assert lo <= s.fov <= hi and isinstance(s.fov, int)
        assert np.all(fov[s.start_frame:s.end_frame] == s.fov)


def test_written_vmd_reads_back_and_replays_the_reported_track(directed, tmp_path):
    path = tmp_path / "camera.vmd"
    write_vmd(directed.motion, path)
    again = sample_camera_track(read_vmd(path), fps=FPS)
    assert again.pose.eye.shape == (N, 3)
    for name in ("eye", "x_axis", "y_axis", "z_axis"):
        np.testing.assert_allclose(getattr(again.pose, name), getattr(directed.track.pose, name), atol=1e-3)
    assert read_vmd(path).is_camera_file()


def test_the_same_seed_gives_the_same_camera_and_another_seed_another(dance, beats, directed):
    again = direct_camera(dance, beats=beats)
    assert vmd_to_bytes(again.motion) == vmd_to_bytes(directed.motion)
    other = direct_camera(dance, beats=beats, config=DirectorConfig(seed=7))
    assert vmd_to_bytes(other.motion) != vmd_to_bytes(directed.motion)


def test_loud_music_cuts_faster_and_wider(dance, beats, directed):
    half = N // 2
    quiet = [s for s in directed.shots if s.end_frame <= half]
    loud = [s for s in directed.shots if s.start_frame >= half]
    mean_len = lambda shots: np.mean([s.n_frames for s in shots])  # noqa: E731
    assert mean_len(loud) < mean_len(quiet)
    cfg = DirectorConfig(energy_size_gain=1.0, seed=3)
    cam = direct_camera(dance, beats=beats, config=cfg)
    rank = {k: i for i, k in enumerate(FRAMING)}
    size = lambda shots: np.mean([rank[s.size] for s in shots])  # noqa: E731
    assert size([s for s in cam.shots if s.start_frame >= half]) < size([s for s in cam.shots if s.end_frame <= half])


def test_static_config_keeps_cameras_still(dance, beats):
    cam = direct_camera(dance[:600], beats=beat_grid(600), config=DirectorConfig(motion_intensity=0.0))
    assert {s.move for s in cam.shots} <= {"static", "follow"}
    statics = [s for s in cam.shots if s.move == "static"]
    for s in statics:  # exactly two keys: nothing moves
        frames = cam.motion.cameras["frame"]
        assert ((frames >= s.start_frame) & (frames < s.end_frame)).sum() == 2


def test_a_joint_map_films_any_skeleton_like_the_dcm_order(beats):
    j = synthetic_dance(600)
    b = beat_grid(600)
    perm = np.random.default_rng(0).permutation(len(DCM_JOINTS))
    shuffled = j[:, perm]
    joint_map = {name: int(np.nonzero(perm == i)[0][0]) for i, name in enumerate(DCM_JOINTS)}
    a = direct_camera(j, beats=b)
    c = direct_camera(shuffled, beats=b, joint_map=joint_map)
    assert vmd_to_bytes(a.motion) == vmd_to_bytes(c.motion)
    with pytest.raises(ConfigError, match="lacks required joints"):
        direct_camera(shuffled, beats=b, joint_map={"頭": 0})


def _with(beats: BeatInfo, **kw) -> BeatInfo:
    return dataclasses.replace(beats, **kw)


@pytest.mark.parametrize(
    ("make", "match"),
    [
        (lambda j, b: (j[:, :, :2], b, {}), r"shape \(frames >= 2, joints, 3\)"),
        (lambda j, b: (j[:, :30], b, {}), "60 DCM joints"),
        (lambda j, b: (np.where(np.arange(len(j))[:, None, None] == 5, np.nan, j), b, {}), "NaN"),
        (lambda j, b: (j[:-10], b, {}), "beats cover 300 frames but the joints have 290"),
        (lambda j, b: (j, _with(b, beat_frames=np.zeros(0, np.int64), downbeat_frames=np.zeros(0, np.int64)), {}),
         "no beats"),
        (lambda j, b: (j, b, {"energy": np.zeros(10)}), r"energy must have shape \(300,\)"),
        (lambda j, b: (j, b, {"fps": 60.0}), "30 fps"),
        (lambda j, b: (j, b, {"config": "fast"}), "config must be a DirectorConfig"),
        (lambda j, b: (j, "beats", {}), "beats must be a BeatInfo"),
    ],
)
def test_bad_inputs_raise_config_error(make, match):
    j, b, kw = make(synthetic_dance(300), beat_grid(300))
    with pytest.raises(ConfigError, match=match):
        direct_camera(j, beats=b, **kw)


@pytest.mark.parametrize(
    ("kw", "match"),
    [
        ({"mean_shot_seconds": 0.0}, r"mean_shot_seconds must be in \(0"),
        ({"min_shot_seconds": 5.0}, "min_shot_seconds <= mean_shot_seconds"),
        ({"size_mix": (1.0, 0.0)}, "size_mix must be 5 non-negative weights"),
        ({"motion_intensity": 1.5}, r"motion_intensity must be in \[0.0, 1.0\]"),
        ({"seed": -1}, "seed must be a non-negative integer"),
        ({"margin": float("nan")}, "margin must be a finite number"),
    ],
)
def test_bad_config_raises(kw, match):
    with pytest.raises(ConfigError, match=match):
        DirectorConfig(**kw)


def test_a_song_shorter_than_the_minimum_shot_is_one_shot():
    cam = direct_camera(synthetic_dance(30), beats=beat_grid(30, first=3))
    assert len(cam.shots) == 1 and cam.track.pose.eye.shape == (30, 3)


def test_dutch_angles_low_and_high_angles_and_zooms_keep_the_dancer_framed(dance, beats):
    """Every new move on the synthetic dancer (walks, spins, jumps): the framed part stays in frame, and the
    camera profile measures what was asked for."""
    from choreocam.director.analysis import cut_starts
    from choreocam.director.profile import camera_profile

    cfg = DirectorConfig(dutch_probability=0.6, low_angle_probability=0.3, high_angle_probability=0.3,
                         zoom_probability=0.4, dolly_zoom_probability=0.3, seed=3)
    cam = direct_camera(dance, beats=beats, config=cfg)
    moves = {s.move for s in cam.shots}
    assert {"zoom_in", "zoom_out", "dolly_zoom"} & moves
    assert any(abs(s.roll) >= 8 for s in cam.shots) and any(s.elevation < 0 for s in cam.shots)
    assert shot_statistics(cam, joints=dance)["dancer_missing_rate"] == 0.0
    assert _outside(cam, dance) <= 0.01 * N
    assert np.asarray(cam.track.pose.eye)[:, 1].min() > 0.0  # low angles never put the eye under the floor
    prof = camera_profile(cam.track, dance, cut_starts(cam.motion), fps=FPS)
    roll = prof.distribution("roll")
    assert roll["dutch"] + roll["strong"] > 0.2
    assert prof.distribution("vertical")["low"] > 0.05 and prof.distribution("vertical")["high"] > 0.05
    assert prof.scalar("zooms_per_minute") > 2
    classic = camera_profile(direct_camera(dance, beats=beats).track, dance, cut_starts(direct_camera(
        dance, beats=beats).motion), fps=FPS)
    assert classic.distribution("roll")["level"] == 1.0 and classic.scalar("zooms_per_minute") == 0.0


def test_the_style_knobs_are_checked():
    with pytest.raises(ConfigError, match="dutch_probability must be in"):
        DirectorConfig(dutch_probability=1.5)
    with pytest.raises(ConfigError, match="low_angle_probability \\+ high_angle_probability"):
        DirectorConfig(low_angle_probability=0.7, high_angle_probability=0.6)
    with pytest.raises(ConfigError, match="dutch_degrees must be"):
        DirectorConfig(dutch_degrees=(20.0, 10.0))
