"""Tests of choreocam.convert.smpl_retarget: SMPL motion → VMD on the MMD standard skeleton, verified by playback."""

from __future__ import annotations

import functools
import math

import numpy as np
import pytest

from choreocam.convert.mannequin import build_mannequin
from choreocam.convert.mmd_playback import bake_motion
from choreocam.convert.smpl_export import SmplSequence
from choreocam.convert.smpl_retarget import (
    BONE_MAP,
    DEFAULT_ANKLE_HEIGHT,
    default_scale,
    retarget_report,
    smpl_to_vmd,
)
from choreocam.core.errors import ConfigError, FormatError
from choreocam.formats.model import read_model
from choreocam.formats.vmd import parse_vmd, vmd_to_bytes
from choreocam.geometry.smpl import SMPL_REST_OFFSETS, Y_UP_TO_Z_UP
from choreocam.synth.smpl_dance import generate_smpl_dance
from tests.conftest import sample_file

COS_FK = 0.99


def _grid(bpm: float, seconds: float) -> dict:
    beats = np.arange(0.0, seconds - 1e-9, 60.0 / bpm)
    return {"beat_times": beats, "downbeat_times": beats[::4],
            "sections": [(0.0, seconds / 2, 0.4), (seconds / 2, seconds, 0.9)], "duration_s": seconds}


@functools.cache
def _dance(genre: str = "PO", seconds: float = 4.0, fps: float = 60.0):
    d = generate_smpl_dance(**_grid(112.0, seconds), genre=genre, seed=3, fps=fps)
    return d.rotation_matrices(), d.trans


@functools.cache
def _mannequin():
    return build_mannequin()


def _rest(n: int = 3, pelvis_y: float | None = None):
    o = SMPL_REST_OFFSETS
    drop = ((o[1] + o[4] + o[7]) + (o[2] + o[5] + o[8]))[1] / 2
    y = DEFAULT_ANKLE_HEIGHT - drop if pelvis_y is None else pelvis_y
    rot = np.broadcast_to(np.eye(3), (n, 24, 3, 3)).copy()
    trans = np.tile([0.0, y, 0.0], (n, 1))
    return rot, trans


# -- FK legs: world directions of every mapped bone follow SMPL ----------------------------------------
def test_fk_directions_root_and_keys_on_the_mannequin() -> None:
    frames = _dance("PO")
    rep = retarget_report(frames, fps=60.0, model=_mannequin(), legs="fk")
    for bone in ("下半身", "上半身", "上半身2", "首", "頭", "左腕", "右腕", "左ひじ", "右ひじ", "左足", "右足",
                 "左ひざ", "右ひざ", "左足首", "右足首", "左肩", "左手首"):
        assert bone in rep.bones
        assert rep.min_cosine()[bone] > COS_FK, (bone, rep.max_angle_deg()[bone])
    assert rep.root_error.max() < 1e-3  # the hip midpoint follows the scaled SMPL hip midpoint
    assert rep.cosine.shape[0] == 120  # 4 s at 60 fps → 120 keys at 30 fps
    vmd = smpl_to_vmd(frames, fps=60.0, model=_mannequin())
    names = set(vmd.bone_names())
    assert {"センター", "下半身", "上半身", "左足", "左ひざ", "左足首"} <= names
    assert not names & {"左足ＩＫ", "右足ＩＫ"}
    assert np.array_equal(np.unique(vmd.bones["frame"]), np.arange(120))
    # the leg IK (and toe IK) is switched off by an IK record at frame 0
    assert len(vmd.ik) == 1 and vmd.ik[0].frame == 0
    assert set(vmd.ik[0].bone_names()) == {"左足ＩＫ", "右足ＩＫ", "左つま先ＩＫ", "右つま先ＩＫ"}
    assert not vmd.ik[0].bones["enabled"].any()
    # a byte round trip plays the same
    again = parse_vmd(vmd_to_bytes(vmd))
    a = bake_motion(_mannequin(), vmd, n_frames=10).positions
    b = bake_motion(_mannequin(), again, n_frames=10).positions
    np.testing.assert_array_equal(a, b)


def test_the_check_can_fail_without_the_ik_off_record() -> None:
    """With the IK switched back on, the IK pulls the FK legs to the rest ankle targets: the check catches it."""
    frames = _dance("PO")
    vmd = smpl_to_vmd(frames, fps=60.0)
    vmd.ik = []
    rep = retarget_report(frames, fps=60.0, motion=vmd)
    assert min(rep.min_cosine()[b] for b in ("左ひざ", "右ひざ", "左足", "右足")) < COS_FK
    assert rep.min_cosine()["左腕"] > COS_FK  # the upper body does not depend on it


def test_root_path_scaled_and_groove() -> None:
    frames = _dance("HO", seconds=3.0)
    rep = retarget_report(frames, fps=60.0, groove=True)
    assert rep.root_error.max() < 1e-3
    vmd = smpl_to_vmd(frames, fps=60.0, groove=True)
    names = np.array(vmd.bone_names())
    center, groove = vmd.bones[names == "センター"], vmd.bones[names == "グルーブ"]
    assert np.all(center["position"][:, 1] == 0) and np.ptp(groove["position"][:, 1]) > 0
    assert np.all(groove["position"][:, [0, 2]] == 0)
    # the horizontal root path is the SMPL one times the scale (z flipped into MMD's left-handed frame)
    trans = frames[1]
    scale = default_scale()
    plain = smpl_to_vmd(frames, fps=60.0)
    c = plain.bones[np.array(plain.bone_names()) == "センター"]["position"].astype(np.float64)
    smpl_x = trans[::2, 0] * scale
    assert np.abs((c[:, 0] - c[0, 0]) - (smpl_x - smpl_x[0])).max() < 0.35  # plus the pelvis-turn lever


def test_rest_pose_maps_to_the_aligned_offsets() -> None:
    """The SMPL T-pose plays as the MMD model with its bones turned onto SMPL's rest directions (FK legs: the
    planted ones also move the ankles to SMPL's stance width)."""
    rot, trans = _rest()
    model = _mannequin()
    vmd = smpl_to_vmd((rot, trans), fps=30.0, model=model, legs="fk")
    baked = bake_motion(model, vmd, n_frames=3)
    idx = {n: i for i, n in enumerate(baked.bone_names)}
    p = baked.positions[0].astype(np.float64)
    o = SMPL_REST_OFFSETS
    for a, b, smpl in (("左腕", "左ひじ", o[18]), ("右腕", "右ひじ", o[19]), ("左ひじ", "左手首", o[20]),
                       ("左足", "左ひざ", o[4]), ("左ひざ", "左足首", o[7]), ("左肩", "左腕", o[16]),
                       ("上半身", "上半身2", o[6]), ("首", "頭", o[15])):
        d = p[idx[b]] - p[idx[a]]
        cos = d @ smpl / np.linalg.norm(d) / np.linalg.norm(smpl)
        assert cos > 0.99999, (a, b, cos)
    # the A-pose arm (35° below horizontal) is raised to SMPL's nearly horizontal T-pose arm
    arm = p[idx["左ひじ"]] - p[idx["左腕"]]
    assert abs(math.degrees(math.atan2(arm[1], arm[0]))) < 5.0
    # standing: the rest hips land on the model's rest hips, the feet near the floor
    rest = np.asarray(model.skeleton.positions, np.float64)
    np.testing.assert_allclose((p[idx["左足"]] + p[idx["右足"]]) / 2 * [1, 1, -1],
                               (rest[idx["左足"]] + rest[idx["右足"]]) / 2, atol=1e-4)
    assert abs(p[idx["左足首"], 1] - rest[idx["左足首"], 1]) < 0.2


def test_ik_legs_land_the_ankles() -> None:
    frames = _dance("PO")
    rep = retarget_report(frames, fps=60.0, legs="ik")
    assert np.nanmax(rep.ankle_error) < 0.3  # MMD units (~2.6 cm); CCD from the straight leg
    assert np.nanmean(rep.ankle_error) < 0.1
    seeded = retarget_report(frames, fps=60.0, legs="ik", seed_ik=True)
    assert np.nanmax(seeded.ankle_error) < 0.02
    assert seeded.min_cosine()["左ひざ"] > COS_FK
    for bone in ("上半身", "左腕", "頭"):
        assert rep.min_cosine()[bone] > COS_FK
    vmd = smpl_to_vmd(frames, fps=60.0, legs="ik")
    names = set(vmd.bone_names())
    assert {"左足ＩＫ", "右足ＩＫ"} <= names and not names & {"左足", "左ひざ", "左足首"}
    assert vmd.ik == []


# -- planted legs: FK legs, the ankles put on the SMPL ankles ------------------------------------------------
def test_planted_legs_land_the_ankles_where_fk_misses_them() -> None:
    """With a scale that makes the model's legs longer than the mapped SMPL legs, FK feet land elsewhere (and so
    slide); the planted legs put the ankles on the targets, bend the knees the same way, keep the feet."""
    frames = _dance("BR")
    scale = 0.9 * default_scale()
    fk = retarget_report(frames, fps=60.0, legs="fk", scale=scale)
    planted = retarget_report(frames, fps=60.0, legs="planted", scale=scale)
    assert np.nanmax(fk.ankle_error) > 0.3  # MMD units: the check can fail
    assert np.nanmax(planted.ankle_error) < 1e-3
    angle = planted.max_angle_deg()
    for bone in ("上半身", "頭", "左腕", "右ひじ", "下半身"):  # not a leg: as FK, exact
        assert planted.min_cosine()[bone] > 0.9999, bone
    for bone in ("左足", "右足", "左ひざ", "右ひざ"):  # the legs swing a little, never flip
        assert angle[bone] < 25.0, (bone, angle[bone])
    for bone in ("左足首", "右足首"):  # the foot keeps its FK world rotation
        assert planted.min_cosine()[bone] > COS_FK, (bone, angle[bone])
    vmd = smpl_to_vmd(frames, fps=60.0, legs="planted")
    assert {"左足", "左ひざ", "左足首", "左つま先"} <= set(vmd.bone_names())
    assert vmd.ik and not any(vmd.ik[0].bones["enabled"])  # leg IK off, as fk


def test_planted_knees_bend_where_the_smpl_knees_bend() -> None:
    """A deep squat with the knees bent forward, and one with them bent backwards (impossible for a human, but a
    flip test): the planted knee follows the SMPL knee's side in both, where a solver from the rest pose would not."""
    from choreocam.geometry.rotations import axis_angle_to_matrix

    rot, trans = _rest(2)
    for k, sign in enumerate((1.0, -1.0)):
        bend = sign * 1.2
        for hip, knee, ankle in ((1, 4, 7), (2, 5, 8)):
            rot[k, hip] = axis_angle_to_matrix(np.array([-bend, 0.0, 0.0]))
            rot[k, knee] = axis_angle_to_matrix(np.array([2 * bend, 0.0, 0.0]))
            rot[k, ankle] = axis_angle_to_matrix(np.array([-bend, 0.0, 0.0]))
    trans[:, 1] -= 0.2
    scale = 0.9 * default_scale()
    rep = retarget_report((rot, trans), fps=30.0, legs="planted", scale=scale)
    assert np.nanmax(rep.ankle_error) < 1e-3
    vmd = smpl_to_vmd((rot, trans), fps=30.0, legs="planted", scale=scale)
    model = _mannequin()
    baked = bake_motion(model, vmd, fps=30.0, n_frames=2)
    idx = {n: i for i, n in enumerate(baked.bone_names)}
    p = baked.positions.astype(np.float64)  # the played model faces +z, as the SMPL dancer
    for k, sign in enumerate((1.0, -1.0)):
        for s in ("左", "右"):
            hip, knee, ankle = (p[k, idx[s + b]] for b in ("足", "ひざ", "足首"))
            out_of_line = knee - (hip + ankle) / 2
            assert np.sign(out_of_line[2]) == sign, (k, s, out_of_line)


def test_planted_legs_need_the_leg_bones() -> None:
    model = build_mannequin()
    model.skeleton.names[model.skeleton.names.index("左ひざ")] = "knee"
    with pytest.raises(FormatError, match="legs='planted' needs the bones"):
        smpl_to_vmd(_rest(2), fps=30.0, model=model, legs="planted")


def test_fps_resampling_matches_a_30_fps_input() -> None:
    rot60, trans60 = _dance("LO", seconds=2.0, fps=60.0)
    a = smpl_to_vmd((rot60, trans60), fps=60.0)
    b = smpl_to_vmd((rot60[::2], trans60[::2]), fps=30.0)
    np.testing.assert_allclose(a.bones["rotation"], b.bones["rotation"], atol=1e-6)
    np.testing.assert_allclose(a.bones["position"], b.bones["position"], atol=1e-5)
    c = smpl_to_vmd((rot60, trans60), fps=45.0)  # 2 s at 45 fps: 119 input frames → 80 output frames (0..79)
    assert len(np.unique(c.bones["frame"])) == int((len(rot60) - 1) * 30 / 45 + 1e-9) + 1


def test_z_up_input_and_smpl_frames_like_objects() -> None:
    rot, trans = _dance("LO", seconds=1.0)
    zrot = rot.copy()
    zrot[:, 0] = Y_UP_TO_Z_UP @ rot[:, 0]
    ztrans = trans @ Y_UP_TO_Z_UP.T
    a = smpl_to_vmd((rot, trans), fps=60.0)
    b = smpl_to_vmd(SmplSequence(zrot, ztrans, up="z", fps=60.0), fps=60.0)
    c = smpl_to_vmd((zrot, ztrans), fps=60.0, up="z")
    np.testing.assert_allclose(a.bones["rotation"], b.bones["rotation"], atol=1e-5)
    np.testing.assert_allclose(a.bones["position"], c.bones["position"], atol=1e-4)
    aa = np.zeros((5, 24, 3))
    assert len(smpl_to_vmd((aa, np.zeros((5, 3))), fps=30.0).bones) > 0  # axis-angle input is accepted


def test_bone_map_is_consistent() -> None:
    names = {m.bone for m in BONE_MAP}
    assert {"下半身", "上半身", "上半身2", "首", "頭", "左肩", "左腕", "左ひじ", "左手首", "左足", "左ひざ", "左足首",
            "左つま先"} <= names
    model_bones = set(_mannequin().skeleton.names)
    assert names <= model_bones
    assert default_scale() == pytest.approx(11.4, abs=0.3)


def test_bad_inputs_raise_typed_errors() -> None:
    rot, trans = _rest(4)
    with pytest.raises(ConfigError, match="fps"):
        smpl_to_vmd((rot, trans), fps=0)
    with pytest.raises(ConfigError, match="fps"):
        smpl_to_vmd((rot, trans), fps=-30.0)
    with pytest.raises(ConfigError, match=r"rotations must have shape \(F, 24, 3, 3\)"):
        smpl_to_vmd((rot[:, :22], trans), fps=30.0)
    with pytest.raises(ConfigError, match=r"translation must have shape \(4, 3\)"):
        smpl_to_vmd((rot, trans[:3]), fps=30.0)
    bad = rot.copy()
    bad[2, 16] *= 1.5
    with pytest.raises(ConfigError, match=r"rotations\[2, 16\] \(L_Shoulder\) is not a rotation matrix"):
        smpl_to_vmd((bad, trans), fps=30.0)
    mirror = rot.copy()
    mirror[0, 3] = np.diag([1.0, 1.0, -1.0])
    with pytest.raises(ConfigError, match="not a rotation matrix"):
        smpl_to_vmd((mirror, trans), fps=30.0)
    with pytest.raises(ConfigError, match="legs"):
        smpl_to_vmd((rot, trans), fps=30.0, legs="both")
    with pytest.raises(ConfigError, match="scale"):
        smpl_to_vmd((rot, trans), fps=30.0, scale=0.0)
    with pytest.raises(ConfigError, match="up"):
        smpl_to_vmd((rot, trans), fps=30.0, up="x")
    with pytest.raises(ConfigError, match="contradicts"):
        smpl_to_vmd(SmplSequence(rot, trans, up="y", fps=30.0), fps=30.0, up="z")
    with pytest.raises(ConfigError, match="frames: expected"):
        smpl_to_vmd(rot, fps=30.0)
    with pytest.raises(ConfigError, match="no frame"):
        smpl_to_vmd((rot[:0], trans[:0]), fps=30.0)
    nan = trans.copy()
    nan[1, 1] = np.nan
    with pytest.raises(ConfigError, match="finite"):
        smpl_to_vmd((rot, nan), fps=30.0)
    with pytest.raises(ConfigError, match="MmdModel"):
        smpl_to_vmd((rot, trans), fps=30.0, model="miku.pmx")


def test_a_model_without_the_trunk_bones_is_refused() -> None:
    model = build_mannequin()
    model.skeleton.names[model.skeleton.names.index("下半身")] = "lower"
    with pytest.raises(FormatError, match="下半身"):
        smpl_to_vmd(_rest(2), fps=30.0, model=model)


# -- the real sample models (skip without ../shared/samples) ----------------------------------------------
@pytest.mark.parametrize("parts", [("mmd", "models", "default", "miku_v2.pmd"),
                                   ("mmd", "models", "low_miku", "miku.pmd")], ids=["miku_v2", "low_miku"])
def test_sample_models_play_the_retarget(parts) -> None:
    model = read_model(sample_file(*parts))
    frames = _dance("PO", seconds=2.0)
    rep = retarget_report(frames, fps=60.0, model=model, legs="fk")
    for bone in ("下半身", "上半身", "首", "頭", "左腕", "右腕", "左ひじ", "右ひじ", "左足", "右足", "左ひざ",
                 "右ひざ", "左足首", "右足首"):
        assert rep.min_cosine()[bone] > COS_FK, (bone, rep.max_angle_deg()[bone])
    assert rep.root_error.max() < 1e-3
    ik = retarget_report(frames, fps=60.0, model=model, legs="ik", seed_ik=True)
    assert np.nanmax(ik.ankle_error) < 0.05
    planted = retarget_report(frames, fps=60.0, model=model, legs="planted")
    assert np.nanmax(planted.ankle_error) < 1e-3
    assert planted.min_cosine()["上半身"] > 0.9999


@pytest.mark.data
def test_real_floor_work_and_spins_retarget_with_planted_feet() -> None:
    """$CHOREOCAM_AISTPP: advanced AIST++ dances (break floor work, house footwork) on the mannequin with planted
    legs: ankles on the SMPL ankles, legs close to the SMPL legs (IK flips knees by up to ~118° on these)."""
    import os
    from pathlib import Path

    from choreocam.data.aistpp import read_aistpp_motion

    folder = os.environ.get("CHOREOCAM_AISTPP")
    if not folder:
        pytest.skip("set CHOREOCAM_AISTPP to the AIST++ annotation folder")
    for name in ("gBR_sFM_cAll_d04_mBR0_ch01", "gHO_sFM_cAll_d19_mHO0_ch01"):
        m = read_aistpp_motion(Path(folder) / "motions" / f"{name}.pkl")
        frames = (m.poses[:1800], m.translation[:1800])
        rep = retarget_report(frames, fps=60.0, legs="planted")
        assert np.nanpercentile(rep.ankle_error / rep.scale * 100, 95) < 0.2, name  # cm
        angle = rep.max_angle_deg()
        assert max(angle[b] for b in ("左足", "右足", "左ひざ", "右ひざ")) < 30.0, (name, angle)
        fk = retarget_report(frames, fps=60.0, legs="fk")
        assert np.nanpercentile(fk.ankle_error / fk.scale * 100, 95) > 1.0  # what planting fixes
