from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from PIL import Image

from choreocam.convert.mannequin import build_mannequin
from choreocam.core.errors import ConfigError, FormatError
from choreocam.geometry.skeletons import SMPL_PARENTS
from choreocam.render.assets import MeshAsset, SkeletonAsset, load_texture, skin_matrices
from choreocam.render.preview import load_joints_npz


def test_mesh_asset_flips_handedness_and_winding():
    model = build_mannequin()
    asset = MeshAsset.from_model(model)
    np.testing.assert_allclose(asset.positions, model.mesh.positions * [1, 1, -1])
    np.testing.assert_array_equal(asset.faces, model.mesh.faces[:, [0, 2, 1]])
    np.testing.assert_allclose(asset.weights.sum(axis=1), 1.0, atol=1e-6)
    assert asset.joints.min() >= 0 and asset.joints.max() < asset.n_bones
    # counter-clockwise from outside: the face normal points away from the body part's centre (the
    # mannequin's pieces are convex), i.e. along the stored vertex normals.
    p = asset.positions[asset.faces]
    face_n = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    vert_n = asset.normals[asset.faces].sum(axis=1)
    assert np.mean(np.einsum("ij,ij->i", face_n, vert_n) > 0) > 0.99
    assert [m.name for m in asset.materials] == [m.name for m in model.materials]


def test_rest_pose_skinning_is_identity():
    asset = MeshAsset.from_model(build_mannequin())
    world = np.tile(np.eye(4, dtype=np.float32), (asset.n_bones, 1, 1))
    world[:, :3, 3] = asset.rest
    np.testing.assert_allclose(skin_matrices(world, asset.rest), np.broadcast_to(np.eye(4), world.shape), atol=1e-6)


def test_skinning_moves_vertices_with_their_bone(rng):
    rest = rng.normal(size=(3, 3)).astype(np.float32)
    world = np.tile(np.eye(4, dtype=np.float32), (3, 1, 1))
    c, s = np.cos(0.7), np.sin(0.7)
    world[1, :3, :3] = [[c, -s, 0], [s, c, 0], [0, 0, 1]]
    world[:, :3, 3] = rest + [0.0, 2.0, 0.0]
    skin = skin_matrices(world, rest)
    v = rest[1] + np.array([1.0, 0.0, 0.0], np.float32)  # one unit along x from bone 1
    moved = skin[1] @ np.append(v, 1.0)
    np.testing.assert_allclose(moved[:3], world[1, :3, 3] + world[1, :3, 0], atol=1e-6)


def test_textures_are_found_case_insensitively_and_missing_ones_warn(tmp_path):
    model = build_mannequin()
    model.textures = ["tex\\shirt.png", "gone.bmp*extra.sph", "only.spa"]
    mats = [dataclasses.replace(m) for m in model.materials]
    mats[1].texture, mats[2].texture, mats[3].texture = 0, 1, 2
    model.materials = mats
    (tmp_path / "Tex").mkdir()
    Image.new("RGBA", (4, 2), (255, 0, 0, 255)).save(tmp_path / "Tex" / "Shirt.PNG")
    with pytest.warns(UserWarning, match=r"1 texture\(s\) not found .*gone\.bmp"):
        asset = MeshAsset.from_model(model, texture_dir=tmp_path)
    assert asset.materials[1].texture.shape == (2, 4, 4)
    assert asset.materials[1].texture[0, 0].tolist() == [255, 0, 0, 255]
    assert asset.materials[2].texture is None and asset.materials[3].texture is None


def test_invisible_materials_are_dropped():
    model = build_mannequin()
    model.materials[0].diffuse[3] = 0.0
    assert len(MeshAsset.from_model(model).materials) == len(model.materials) - 1


def test_bad_meshes_are_refused():
    model = build_mannequin()
    model.mesh.bone_indices[5, 0] = 999
    with pytest.raises(FormatError, match="vertex 5 is weighted to bone 999"):
        MeshAsset.from_model(model)


def test_load_texture_rejects_non_images(tmp_path):
    bad = tmp_path / "x.png"
    bad.write_bytes(b"not an image")
    with pytest.raises(FormatError, match="x.png: not a readable image"):
        load_texture(bad)


def test_skeleton_asset_validates():
    with pytest.raises(ConfigError, match=r"shape \(frames, joints, 3\)"):
        SkeletonAsset(joints=np.zeros((2, 3)), parents=np.zeros(3, int), fps=30)
    with pytest.raises(ConfigError, match="parents must have shape"):
        SkeletonAsset(joints=np.zeros((2, 3, 3)), parents=np.zeros(2, int), fps=30)
    with pytest.raises(ConfigError, match="NaN"):
        SkeletonAsset(joints=np.full((2, 3, 3), np.nan), parents=-np.ones(3, int), fps=30)
    sk = SkeletonAsset(joints=np.zeros((2, 3, 3)), parents=np.array([-1, 0, 1]), fps=30,
                       names=("hip", "左足", "right"))
    child, parent = sk.bones()
    assert child.tolist() == [1, 2] and parent.tolist() == [0, 1]
    col = sk.colours()
    assert col[1, 2] > col[1, 0] and col[2, 0] > col[2, 2]


def test_joint_npz_smpl_defaults_and_units(tmp_path, rng):
    joints = rng.normal(size=(5, 24, 3)) * 0.3 + [0, 1.0, 0]
    np.savez(tmp_path / "m.npz", joints=joints, units=np.array("m"), fps=np.float64(60))
    sk = load_joints_npz(tmp_path / "m.npz")
    assert sk.parents.tolist() == list(SMPL_PARENTS) and sk.fps == 60
    np.testing.assert_allclose(sk.joints, joints * 12.5, rtol=1e-6)
    np.savez(tmp_path / "guess.npz", positions=joints)
    with pytest.warns(UserWarning, match="taken as metres"):
        load_joints_npz(tmp_path / "guess.npz")


def test_joint_npz_errors(tmp_path):
    np.savez(tmp_path / "a.npz", other=np.zeros(3))
    with pytest.raises(FormatError, match=r"a.npz: expected a 'positions' or 'joints' array"):
        load_joints_npz(tmp_path / "a.npz")
    np.savez(tmp_path / "b.npz", positions=np.zeros((4, 7, 3)))
    with pytest.raises(FormatError, match="7 joints is neither SMPL"):
        load_joints_npz(tmp_path / "b.npz")
    np.savez(tmp_path / "c.npz", positions=np.zeros((4, 3, 3)), parents=np.array([0, 5, 1]))
    with pytest.raises(FormatError, match="'parents' must be -1 or joint indices below 3"):
        load_joints_npz(tmp_path / "c.npz")
    (tmp_path / "d.npz").write_bytes(b"PK\x03\x04 broken")
    with pytest.raises(FormatError, match="d.npz: not a readable .npz"):
        load_joints_npz(tmp_path / "d.npz")


def test_joint_npz_never_unpickles(tmp_path):
    np.savez(tmp_path / "p.npz", positions=np.array([object()], dtype=object))
    with pytest.raises(FormatError, match="p.npz: not a readable .npz of plain arrays"):
        load_joints_npz(tmp_path / "p.npz")
