"""Tests of choreocam.convert.smpl_export: BVH on the SMPL skeleton and AMASS-style npz."""

from __future__ import annotations

import functools

import numpy as np
import pytest

from choreocam.convert.bvh_export import bvh_joint_positions
from choreocam.convert.smpl_export import (
    BVH_EULER_ORDERS,
    SMPL_BVH_NAMES,
    SmplSequence,
    read_amass_npz,
    smpl_arrays,
    smpl_bvh,
    smpl_to_amass_npz,
    smpl_to_bvh,
)
from choreocam.core.errors import ConfigError, FormatError, UsageError
from choreocam.formats.bvh import read_bvh
from choreocam.geometry.smpl import Y_UP_TO_Z_UP, smpl_forward_kinematics
from choreocam.synth.smpl_dance import generate_smpl_dance


@functools.cache
def _dance():
    beats = np.arange(0.0, 3.0 - 1e-9, 0.5)
    d = generate_smpl_dance(beat_times=beats, downbeat_times=beats[::4], sections=[(0.0, 3.0, 0.8)],
                            duration_s=3.0, genre="BR", seed=2, fps=60.0)
    return d.rotation_matrices(), d.trans


def _bvh_joints(bvh) -> np.ndarray:
    """(F, 24, 3) positions of the 24 SMPL joints (End Sites dropped) in SMPL order."""
    pos = bvh_joint_positions(bvh)
    index = {j.name: k for k, j in enumerate(bvh.joints)}
    return pos[:, [index[n] for n in SMPL_BVH_NAMES]]


def test_bvh_round_trip_reproduces_smpl_fk(tmp_path) -> None:
    rot, trans = _dance()
    path = smpl_to_bvh((rot, trans), tmp_path / "dance.bvh", fps=60.0)
    bvh = read_bvh(path)
    assert bvh.n_frames == len(rot) and bvh.frame_time == pytest.approx(1 / 60)
    names = [j.name for j in bvh.joints if not j.end_site]
    assert sorted(names) == sorted(SMPL_BVH_NAMES) and names[0] == "Pelvis"
    assert sum(j.end_site for j in bvh.joints) == 5  # head, hands, feet
    rot_orders = {j.name: "".join(c[0] for c in j.channels[-3:]) for j in bvh.joints if not j.end_site}
    assert rot_orders == dict(zip(SMPL_BVH_NAMES, BVH_EULER_ORDERS, strict=True))
    assert rot_orders["L_Knee"] == "XYZ" and rot_orders["L_Elbow"] == "ZXY" and rot_orders["Pelvis"] == "YXZ"
    assert bvh.joints[0].channels[:3] == ("Xposition", "Yposition", "Zposition")
    expected = np.asarray(smpl_forward_kinematics(rot, trans, rotation_format="matrix")) * 100.0
    np.testing.assert_allclose(_bvh_joints(bvh), expected, atol=2e-3)  # 6 decimals of cm and degrees


def test_bvh_z_up_input_is_written_y_up_and_scale() -> None:
    rot, trans = _dance()
    zrot = rot.copy()
    zrot[:, 0] = Y_UP_TO_Z_UP @ rot[:, 0]
    ztrans = trans @ Y_UP_TO_Z_UP.T
    bvh = smpl_bvh(SmplSequence(zrot, ztrans, up="z", fps=60.0), fps=60.0, scale=1.0)
    expected = np.asarray(smpl_forward_kinematics(rot, trans, rotation_format="matrix"))
    np.testing.assert_allclose(_bvh_joints(bvh), expected, atol=1e-9)
    # no Euler flips: deep knee bends and turns stay continuous (the dance moves < 20° per frame)
    assert np.abs(np.diff(bvh.motion[:, 3:], axis=0)).max() < 30.0


def test_amass_round_trip_exact(tmp_path) -> None:
    rot, trans = _dance()
    path = smpl_to_amass_npz((rot, trans), tmp_path / "dance.npz", fps=60.0, gender="female")
    with np.load(path, allow_pickle=False) as data:
        assert data["poses"].shape == (len(rot), 72) and data["trans"].shape == (len(rot), 3)
        assert float(data["mocap_framerate"]) == 60.0 and str(data["gender"]) == "female"
        np.testing.assert_array_equal(data["betas"], np.zeros(10))
        # the file is z-up like AMASS
        np.testing.assert_allclose(data["trans"], trans @ Y_UP_TO_Z_UP.T, atol=1e-12)
    back = read_amass_npz(path)
    assert back.up == "y" and back.fps == 60.0 and back.n_frames == len(rot)
    np.testing.assert_allclose(back.rotations, rot, atol=1e-10)
    np.testing.assert_allclose(back.translation, trans, atol=1e-12)
    z = read_amass_npz(path, up="z")
    np.testing.assert_allclose(z.translation, trans @ Y_UP_TO_Z_UP.T, atol=1e-12)
    # a second write of the read-back motion gives the same arrays
    again = smpl_to_amass_npz(back, tmp_path / "again.npz", fps=back.fps, gender="female")
    with np.load(path) as a, np.load(again) as b:
        np.testing.assert_allclose(a["poses"], b["poses"], atol=1e-10)


def test_read_amass_smplh_layout_and_bad_files(tmp_path) -> None:
    n = 4
    rng = np.random.default_rng(0)
    poses = rng.normal(scale=0.3, size=(n, 156))
    path = tmp_path / "smplh.npz"
    np.savez(path, poses=poses, trans=rng.normal(size=(n, 3)), mocap_frame_rate=np.array(120.0),
             gender=np.array(b"male"), betas=np.zeros(16))
    seq = read_amass_npz(path, up="z")
    assert seq.fps == 120.0 and seq.rotations.shape == (n, 24, 3, 3)
    np.testing.assert_allclose(seq.rotations[:, 22:], np.broadcast_to(np.eye(3), (n, 2, 3, 3)))
    smpl_arrays(seq)  # valid rotations

    np.savez(tmp_path / "no_trans.npz", poses=poses[:, :72], mocap_framerate=np.array(30.0))
    with pytest.raises(FormatError, match="'trans' is missing"):
        read_amass_npz(tmp_path / "no_trans.npz")
    np.savez(tmp_path / "short.npz", poses=poses[:, :30], trans=np.zeros((n, 3)), mocap_framerate=np.array(30.0))
    with pytest.raises(FormatError, match="'poses' must be"):
        read_amass_npz(tmp_path / "short.npz")
    np.savez(tmp_path / "obj.npz", poses=np.array([{"a": 1}], dtype=object), trans=np.zeros((1, 3)),
             mocap_framerate=np.array(30.0))
    with pytest.raises(FormatError, match="unpickling"):
        read_amass_npz(tmp_path / "obj.npz")
    (tmp_path / "junk.npz").write_bytes(b"not a zip")
    with pytest.raises(FormatError, match="not a readable"):
        read_amass_npz(tmp_path / "junk.npz")
    with pytest.raises(UsageError):
        read_amass_npz(tmp_path / "missing.npz")


def test_bad_inputs_raise_typed_errors(tmp_path) -> None:
    rot, trans = _dance()
    with pytest.raises(ConfigError, match="fps"):
        smpl_to_bvh((rot, trans), tmp_path / "a.bvh", fps=0.0)
    with pytest.raises(ConfigError, match="scale"):
        smpl_to_bvh((rot, trans), tmp_path / "a.bvh", fps=30.0, scale=-1.0)
    with pytest.raises(ConfigError, match=r"rotations must have shape"):
        smpl_to_bvh((rot[..., :2], trans), tmp_path / "a.bvh", fps=30.0)
    bad = rot.copy()
    bad[0, 0] = 2 * np.eye(3)
    with pytest.raises(ConfigError, match=r"rotations\[0, 0\] \(Pelvis\) is not a rotation matrix"):
        smpl_to_amass_npz((bad, trans), tmp_path / "a.npz", fps=30.0)
    with pytest.raises(ConfigError, match="gender"):
        smpl_to_amass_npz((rot, trans), tmp_path / "a.npz", fps=30.0, gender="other")
    with pytest.raises(ConfigError, match="betas"):
        smpl_to_amass_npz((rot, trans), tmp_path / "a.npz", fps=30.0, betas=np.zeros(3))
    with pytest.raises(ConfigError, match="fps"):
        smpl_to_amass_npz((rot, trans), tmp_path / "a.npz", fps=float("nan"))
    with pytest.raises(UsageError, match="does not exist"):
        smpl_to_bvh((rot, trans), tmp_path / "nowhere" / "a.bvh", fps=30.0)
    assert not list(tmp_path.iterdir())  # nothing half-written
