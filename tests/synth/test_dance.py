"""Tests of the procedural dance (choreocam.synth.dance) and its move vocabulary (choreocam.synth.moves)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest

from choreocam.convert.mannequin import build_mannequin
from choreocam.convert.mmd_playback import BakedMotion, bake_motion, dcm_joint_positions
from choreocam.core.errors import ConfigError
from choreocam.formats.vmd import read_vmd, vmd_to_bytes, write_vmd
from choreocam.synth.dance import DanceConfig, ProceduralDance, generate_dance
from choreocam.synth.moves import MOVES, VOCABULARIES, Move, Pose, mirror_move, vocabulary

FPS = 30.0
UPPER = ("上半身", "上半身2", "首", "頭", "下半身", "左肩", "右肩", "左腕", "右腕", "左ひじ", "右ひじ",
         "左手首", "右手首")
LOWER = ("センター", "左足ＩＫ", "右足ＩＫ")


def _grid(bpm: float = 120.0, duration: float = 16.0, offset: float = 0.3) -> tuple[np.ndarray, np.ndarray]:
    beats = np.arange(offset, duration - 0.1, 60.0 / bpm)
    return beats, beats[::4]


def _dance(seed: int = 0, *, bpm: float = 120.0, duration: float = 16.0,
           sections: list[tuple[float, float, float]] | None = None,
           **kw: object) -> tuple[ProceduralDance, np.ndarray]:
    beats, down = _grid(bpm, duration)
    if sections is None:
        sections = [(0.0, duration / 2, 0.1), (duration / 2, duration, 0.95)]
    d = generate_dance(beat_times=beats, downbeat_times=down, sections=sections, duration_s=duration, seed=seed,
                       **kw)  # type: ignore[arg-type]
    return d, beats


@pytest.fixture(scope="module")
def model():
    return build_mannequin()


@pytest.fixture(scope="module")
def dances(model) -> list[tuple[ProceduralDance, np.ndarray, BakedMotion]]:
    out = []
    for seed, bpm in ((0, 120.0), (1, 97.0), (2, 150.0)):
        d, beats = _dance(seed, bpm=bpm)
        out.append((d, beats, bake_motion(model, d.motion)))
    return out


def _index(baked: BakedMotion) -> dict[str, int]:
    return {n: i for i, n in enumerate(baked.bone_names)}


# -- determinism and structure --------------------------------------------------------------------
def test_same_seed_same_dance_and_other_seed_differs():
    a, _ = _dance(5)
    b, _ = _dance(5)
    c, _ = _dance(6)
    assert vmd_to_bytes(a.motion) == vmd_to_bytes(b.motion)
    np.testing.assert_array_equal(a.contacts, b.contacts)
    assert a.moves == b.moves
    assert vmd_to_bytes(a.motion) != vmd_to_bytes(c.motion)


def test_seed_may_be_a_generator():
    a, _ = _dance(seed=np.random.default_rng(11))  # type: ignore[arg-type]
    b, _ = _dance(seed=np.random.default_rng(11))  # type: ignore[arg-type]
    assert vmd_to_bytes(a.motion) == vmd_to_bytes(b.motion)


def test_keyed_bones_exist_in_the_mannequin(dances, model):
    names = set(model.skeleton.names)
    for d, _, baked in dances:
        keyed = set(d.motion.bone_names())
        assert keyed <= names
        assert set(UPPER) | set(LOWER) <= keyed
        assert baked.unmatched_bones == []
        ik_names = set(d.motion.ik[0].bone_names())
        assert ik_names == {"左足ＩＫ", "右足ＩＫ", "左つま先ＩＫ", "右つま先ＩＫ"}
        assert d.motion.ik[0].bones["enabled"].all()
        assert d.model_name == d.motion.model_name == "マネキン"


def test_moves_tile_the_beats(dances):
    for d, beats, _ in dances:
        frames = np.floor(beats * FPS + 0.5).astype(int)
        assert d.moves[0].start_frame == frames[0]
        assert d.moves[-1].end_frame == frames[-1]
        for a, b in zip(d.moves[:-1], d.moves[1:], strict=True):
            assert a.end_frame == b.start_frame
        assert all(m.start_frame in set(frames.tolist()) for m in d.moves)
        assert {m.name for m in d.moves} <= {m.name for m in MOVES}
        assert {m.section for m in d.moves} == {0, 1}


def test_key_frames_sit_on_the_beat_grid(dances):
    for d, beats, _ in dances:
        idx = np.arange(len(beats), dtype=float)
        half = np.interp(np.arange(0, len(beats) - 0.75, 0.5), idx, beats) * FPS
        quarter = np.interp(np.arange(0, len(beats) - 0.9, 0.25), idx, beats) * FPS
        names = np.array(d.motion.bone_names())
        frames = d.motion.bones["frame"].astype(float)
        end = frames.max()
        moving = 0
        for bone in UPPER + LOWER:
            f = frames[(names == bone) & (frames > 0) & (frames < end)]
            grid = half if bone in UPPER else quarter
            if len(f):  # some bones move only in some moves
                moving += 1
                assert np.abs(f[:, None] - grid[None, :]).min(axis=1).max() <= 1.0, bone
        assert moving >= 10
        assert end == np.floor(16.0 * FPS + 0.5)


def test_curves_ease_into_stops():
    d, _ = _dance(3)
    curves = d.motion.bones["interpolation"][:, [0, 8, 4, 12]]  # X channel (x1, x2, y1, y2)
    x1, y1 = curves[:, 0].astype(int), curves[:, 2].astype(int)
    assert ((y1 == 0) & (x1 > 42)).any()  # eased starts
    assert (y1 == x1).any()  # straight starts (a channel running through a key)
    assert (d.motion.bones["interpolation"] <= 127).all()


# -- the baked motion -----------------------------------------------------------------------------
def test_baked_motion_is_finite_and_feet_stay_above_the_floor(dances):
    for d, _, baked in dances:
        assert baked.n_frames == d.n_frames == d.contacts.shape[0]
        assert np.isfinite(baked.positions).all()
        ix = _index(baked)
        for side in "左右":
            for bone in ("足首", "つま先"):
                assert baked.positions[:, ix[side + bone], 1].min() >= -0.05, side + bone


def test_ik_reaches_its_targets(dances):
    for _, _, baked in dances:
        ix = _index(baked)
        for side in "左右":
            ankle, target = baked.positions[:, ix[side + "足首"]], baked.positions[:, ix[side + "足ＩＫ"]]
            err = np.linalg.norm(ankle - target, axis=1)
            assert err.max() < 0.05, side


def test_planted_feet_do_not_slide(dances):
    for d, _, baked in dances:
        ix = _index(baked)
        assert d.contacts.dtype == bool and d.contacts.shape[1] == 2
        assert d.contacts.mean() > 0.5 and not d.contacts.all()  # the energetic half steps, kicks or jumps
        for k, side in enumerate("左右"):
            ankle = baked.positions[:, ix[side + "足首"]]
            toe = baked.positions[:, ix[side + "つま先"]]
            on = np.concatenate([[False], d.contacts[:, k], [False]])
            starts = np.nonzero(on[1:] & ~on[:-1])[0]
            ends = np.nonzero(~on[1:] & on[:-1])[0]
            assert len(starts) > 0
            for a, b in zip(starts, ends, strict=True):
                for joint in (ankle, toe):
                    assert np.linalg.norm(joint[a:b] - joint[a], axis=1).max() < 0.05, (side, a, b)
                assert toe[a:b, 1].max() < 0.05  # planted means on the floor
            lifted = ~d.contacts[:, k]
            if lifted.any():
                assert ankle[lifted, 1].max() > 1.2 + 0.1  # off the floor when not planted


def test_centre_lowers_so_knees_bend(dances):
    for _, _, baked in dances:
        ix = _index(baked)
        for side in "左右":
            hip, knee, ankle = (baked.positions[:, ix[side + b]] for b in ("足", "ひざ", "足首"))
            a, b = hip - knee, ankle - knee
            cos = np.sum(a * b, axis=1) / np.linalg.norm(a, axis=1) / np.linalg.norm(b, axis=1)
            interior = np.degrees(np.arccos(np.clip(cos, -1, 1)))
            assert interior.max() < 170.0  # never locked straight
            assert interior.min() > 60.0  # never folded flat


def test_final_pose_is_the_symmetric_base_pose(dances):
    for _, _, baked in dances:
        ix = _index(baked)
        p = baked.positions[-1]
        for bone in ("手首", "ひじ", "足首", "つま先"):
            left, right = p[ix["左" + bone]], p[ix["右" + bone]]
            np.testing.assert_allclose(left * [-1, 1, 1], right, atol=2e-3)
        assert p[ix["左手首"], 1] < p[ix["左腕"], 1] - 3.0  # arms hang down
        assert p[ix["左手首"], 0] > p[ix["左腕"], 0]


def test_kinematic_beats_follow_the_music(dances):
    for _, beats, baked in dances:
        joints = dcm_joint_positions(baked, warn=False)
        speed = np.linalg.norm(np.diff(joints, axis=0), axis=2).mean(axis=1)  # speed between frames f and f+1
        interior = (speed[1:-1] < speed[:-2]) & (speed[1:-1] <= speed[2:])
        minima = np.nonzero(interior)[0] + 1 + 0.5
        music = beats * FPS
        dist = np.abs(music[:, None] - minima[None, :]).min(axis=1).mean()
        off_beat = music[:-1] + 0.37 * np.diff(music)  # points between the beats, as a baseline
        baseline = np.abs(off_beat[:, None] - minima[None, :]).min(axis=1).mean()
        assert dist < 3.0
        assert dist < baseline


def test_higher_energy_moves_faster(model):
    for seed in range(3):
        d, _ = _dance(seed, sections=[(0.0, 8.0, 0.1), (8.0, 16.0, 0.9)])
        joints = dcm_joint_positions(bake_motion(model, d.motion), warn=False)
        speed = np.linalg.norm(np.diff(joints, axis=0), axis=2).mean(axis=1)
        low, high = speed[15:230].mean(), speed[250:470].mean()
        assert high > 1.5 * low, seed
        amps = {m.section: m.amplitude for m in d.moves}
        assert amps[1] > amps[0]


def test_intensity_scales_the_motion(model):
    calm, _ = _dance(4, config=DanceConfig(intensity=0.5))
    full, _ = _dance(4)
    speeds = []
    for d in (calm, full):
        joints = dcm_joint_positions(bake_motion(model, d.motion), warn=False)
        speeds.append(np.linalg.norm(np.diff(joints, axis=0), axis=2).mean())
    assert speeds[0] < speeds[1]


# -- inputs ---------------------------------------------------------------------------------------
def test_vmd_round_trip(tmp_path, model, dances):
    d, _, baked = dances[0]
    path = tmp_path / "dance.vmd"
    write_vmd(d.motion, path)
    back = read_vmd(path)
    assert vmd_to_bytes(back) == vmd_to_bytes(d.motion)
    np.testing.assert_array_equal(back.bones, d.motion.bones)
    again = bake_motion(model, back)
    np.testing.assert_allclose(again.positions, baked.positions, atol=1e-5)


def test_no_downbeats_odd_meter_and_section_objects():
    @dataclass
    class Section:
        start_s: float
        end_s: float
        energy: float

    beats, _ = _grid(110.0, 10.0)
    d = generate_dance(beat_times=beats, downbeat_times=[], sections=[Section(0.0, 10.0, 0.5)], duration_s=10.0,
                       seed=1)
    frames = np.floor(beats * FPS + 0.5).astype(int)
    assert [m.start_frame for m in d.moves] == frames[:-1:4].tolist()[: len(d.moves)]
    waltz = generate_dance(beat_times=beats, downbeat_times=beats[1::3], sections=np.array([[0.0, 10.0, 0.7]]),
                           duration_s=10.0, seed=2)
    assert waltz.moves[0].start_frame == frames[0]  # the pickup beat
    assert waltz.moves[1].start_frame == frames[1]


def test_sections_may_leave_the_tail_after_the_last_beat():
    beats = np.arange(0.5, 8.0, 0.5)  # last beat 7.5 s
    d = generate_dance(beat_times=beats, downbeat_times=beats[::4], sections=[(0.0, 3.0, 0.2), (3.0, 7.6, 0.8)],
                       duration_s=8.0, seed=0)
    assert d.motion.bones["frame"].max() == 240
    with pytest.raises(ConfigError, match="at least the last beat"):
        generate_dance(beat_times=beats, downbeat_times=beats[::4], sections=[(0.0, 7.0, 0.2)], duration_s=8.0,
                       seed=0)
    with pytest.raises(ConfigError, match="at most duration_s"):
        generate_dance(beat_times=beats, downbeat_times=beats[::4], sections=[(0.0, 9.0, 0.2)], duration_s=8.0,
                       seed=0)


def test_other_fps_matches_the_bake(model):
    d, _ = _dance(2, duration=8.0, sections=[(0.0, 8.0, 0.6)], fps=60.0)
    baked = bake_motion(model, d.motion, fps=60.0)
    assert d.contacts.shape == (baked.n_frames, 2)
    assert d.moves[0].start_frame == np.floor(0.3 * 60 + 0.5)


def test_calm_vocabulary_has_no_jumps():
    d, _ = _dance(0, sections=[(0.0, 16.0, 1.0)], config=DanceConfig(vocabulary="calm"))
    assert {m.name for m in d.moves} <= {m.name for m in VOCABULARIES["calm"]}
    assert not {"jump", "kick", "turn"} & {m.name for m in d.moves}


GOOD = {"beat_times": np.arange(0.5, 8.0, 0.5), "downbeat_times": np.arange(0.5, 8.0, 2.0),
        "sections": [(0.0, 8.0, 0.5)], "duration_s": 8.0, "seed": 0}


@pytest.mark.parametrize(("change", "match"), [
    ({"beat_times": []}, "at least 2 beat times"),
    ({"beat_times": [1.0]}, "at least 2 beat times"),
    ({"beat_times": [0.5, 1.5, 1.0, 2.0]}, "strictly increasing"),
    ({"beat_times": [0.5, np.nan, 2.0]}, "finite"),
    ({"beat_times": np.arange(0.5, 9.5, 0.5)}, r"must lie in \[0, duration_s"),
    ({"beat_times": np.arange(0.5, 4.0, 0.1)}, "at least 0.1333 s"),
    ({"beat_times": np.zeros((3, 2))}, "1-d"),
    ({"downbeat_times": [0.75]}, "not on a beat"),
    ({"downbeat_times": [2.5, 0.5]}, "downbeat_times must be strictly increasing"),
    ({"duration_s": 0.0}, "duration_s"),
    ({"duration_s": -3.0}, "duration_s"),
    ({"duration_s": float("inf")}, "duration_s"),
    ({"sections": []}, "sections is empty"),
    ({"sections": [(0.0, 6.0, 0.5)]}, "do not cover the song"),
    ({"sections": [(1.0, 8.0, 0.5)]}, "do not cover the song"),
    ({"sections": [(0.0, 3.0, 0.5), (4.0, 8.0, 0.5)]}, "do not cover the song"),
    ({"sections": [(0.0, 8.0, 1.5)]}, "energy"),
    ({"sections": [(0.0, 8.0)]}, r"expected \(start_s, end_s, energy\)"),
    ({"sections": [(4.0, 2.0, 0.5)]}, "not after its start"),
    ({"sections": [(4.0, 8.0, 0.5), (0.0, 4.0, 0.5)]}, "in time order"),
    ({"seed": 1.5}, "seed"),
    ({"seed": -1}, "non-negative integer"),
    ({"fps": 0}, "fps"),
    ({"config": "fast"}, "DanceConfig"),
])
def test_bad_inputs_raise(change, match):
    with pytest.raises(ConfigError, match=match):
        generate_dance(**{**GOOD, **change})


@pytest.mark.parametrize(("kw", "match"), [
    ({"vocabulary": "tango"}, "unknown move vocabulary"),
    ({"intensity": 0.0}, "intensity"),
    ({"ease": 1.0}, "ease"),
    ({"reach": 1.2}, "reach"),
    ({"bounce": -1.0}, "bounce"),
    ({"jitter": True}, "jitter"),
])
def test_bad_config_raises(kw, match):
    with pytest.raises(ConfigError, match=match):
        DanceConfig(**kw)


# -- the vocabulary -------------------------------------------------------------------------------
def test_vocabulary_is_valid_data(model):
    names = set(model.skeleton.names)
    assert len({m.name for m in MOVES}) == len(MOVES)
    kinds = {m.kind for m in MOVES}
    assert {"step", "sway", "arms", "turn", "jump", "hit", "kick"} <= kinds
    for move in MOVES:
        assert 0.0 <= move.energy <= 1.0
        for pose in move.poses:
            assert set(pose.bones) <= names, move.name
            assert 0 <= pose.beat < move.beats
    turn = next(m for m in MOVES if m.kind == "turn")
    assert turn.poses[-1].turn % 360.0 == 0.0 and turn.poses[-1].turn != 0.0
    assert vocabulary("standard") == MOVES


def test_mirror_move_known_answer_and_involution():
    move = Move("t", "arms", 2, 0.5, (
        Pose(0.0, {"左腕": (1.0, 2.0, 3.0), "上半身": (4.0, 5.0, 6.0)}, center=(0.5, -0.2, 0.1), turn=30.0,
             feet={"左": (1.0, 0.5, -0.5)}),
    ))
    m = mirror_move(move)
    p = m.poses[0]
    assert dict(p.bones) == {"右腕": (1.0, 2.0, 3.0), "上半身": (4.0, -5.0, -6.0)}
    assert p.center == (-0.5, -0.2, 0.1) and p.turn == -30.0
    assert dict(p.feet) == {"右": (-1.0, 0.5, -0.5)}
    assert mirror_move(m) == move


@pytest.mark.parametrize(("build", "match"), [
    (lambda: Pose(0.25), "multiple of 0.5"),
    (lambda: Pose(0.0, feet={"中": (0, 0, 0)}), "expected only"),
    (lambda: Pose(0.0, feet={"左": (0, -1, 0)}), "lift must be >= 0"),
    (lambda: Move("x", "arms", 4, 0.5, (Pose(1.0),)), "must increase from 0"),
    (lambda: Move("x", "arms", 4, 1.5, (Pose(0.0),)), "energy"),
    (lambda: Move("x", "turn", 4, 0.5, (Pose(0.0), Pose(0.5, turn=120.0))), "at most 90 degrees"),
])
def test_bad_move_data_raises(build, match):
    with pytest.raises(ConfigError, match=match):
        build()
