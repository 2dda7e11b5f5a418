from __future__ import annotations

import numpy as np
import pytest

from choreocam.convert.mannequin import build_mannequin
from choreocam.convert.mmd_playback import bake_motion
from choreocam.core.errors import ConfigError
from choreocam.formats.vmd import VmdMotion
from choreocam.geometry.skeletons import SMPL_PARENTS
from choreocam.render.assets import MeshAsset, SkeletonAsset, skin_matrices
from choreocam.render.gl import BACKGROUND, Renderer
from choreocam.render.views import ViewSpec, look_at_pose, perspective, view_matrix
from tests.render.helpers import base_colour, matches, patch, pixel_of

W, H, FOV = 320, 180, 30.0


@pytest.fixture(scope="module")
def scene():
    model = build_mannequin()
    baked = bake_motion(model, VmdMotion.new(), n_frames=1)
    asset = MeshAsset.from_model(model)
    index = {n: i for i, n in enumerate(baked.bone_names)}
    return model, asset, skin_matrices(baked.world[0], asset.rest), baked.positions[0], index


def _spec(pose):
    return ViewSpec(view=view_matrix(pose), projection=perspective(FOV, W / H))


def test_front_view_shows_the_model_colours_where_its_joints_project(gl, scene):
    model, asset, skin, pos, index = scene
    pose = look_at_pose(np.array([0.0, 11.0, 45.0]), np.array([0.0, 10.0, 0.0]))
    with Renderer(W, H, asset) as r:
        frame = r.render(skin, [_spec(pose)]).copy()
    assert frame.shape == (H, W, 3) and frame.dtype == np.uint8
    colours = {m.name_en: base_colour(m) for m in model.materials}
    chest = (pos[index["上半身2"]] + pos[index["首"]]) / 2
    face = pos[index["頭"]] + np.array([0.0, 1.2, 0.6])
    assert matches(patch(frame, pixel_of(chest, pose, FOV, W, H)), colours["top"])
    assert matches(patch(frame, pixel_of(face, pose, FOV, W, H)), colours["skin"])
    # the background above the head is the clear colour
    top = frame[2, W // 2].astype(float)
    np.testing.assert_allclose(top, np.array(BACKGROUND) * 255, atol=3)


def test_a_camera_pointed_away_shows_no_dancer(gl, scene):
    model, asset, skin, _, _ = scene
    away = look_at_pose(np.array([0.0, 11.0, 45.0]), np.array([0.0, 11.0, 90.0]))
    front = look_at_pose(np.array([0.0, 11.0, 45.0]), np.array([0.0, 10.0, 0.0]))
    with Renderer(W, H, asset) as r:
        seen_away = r.render(skin, [_spec(away)]).copy()
        seen_front = r.render(skin, [_spec(front)]).copy()
    distinctive = [base_colour(m) for m in model.materials if m.name_en in ("skin", "top", "hair", "shoes")]
    away_hits = sum(int(matches(seen_away, c).sum()) for c in distinctive)
    front_hits = sum(int(matches(seen_front, c).sum()) for c in distinctive)
    assert away_hits == 0
    assert front_hits > 0.02 * W * H


def test_skinning_follows_the_bones(gl, scene):
    model, asset, _, _, index = scene
    baked = bake_motion(model, VmdMotion.new(), n_frames=1)
    world = baked.world[0].copy()
    world[:, 0, 3] += 6.0  # move everything 6 units to the dancer's left (+x)
    pose = look_at_pose(np.array([0.0, 11.0, 45.0]), np.array([0.0, 10.0, 0.0]))
    with Renderer(W, H, asset) as r:
        moved = r.render(skin_matrices(world, asset.rest), [_spec(pose)]).copy()
    chest = (baked.positions[0, index["上半身2"]] + baked.positions[0, index["首"]]) / 2 + [6.0, 0.0, 0.0]
    top = base_colour(next(m for m in model.materials if m.name_en == "top"))
    assert matches(patch(moved, pixel_of(chest, pose, FOV, W, H)), top)
    assert not matches(patch(moved, pixel_of(chest - [6.0, 0, 0], pose, FOV, W, H)), top)


def test_capsule_skeleton(gl, rng):
    rest = np.array([[0, 10, 0], [1.5, 9, 0], [-1.5, 9, 0], [0, 12, 0], [2, 5, 0], [-2, 5, 0], [0, 14, 0],
                     [2, 1, 0], [-2, 1, 0], [0, 15, 0], [2, 0, 1], [-2, 0, 1], [0, 17, 0], [1, 16, 0], [-1, 16, 0],
                     [0, 18.5, 0], [3, 16, 0], [-3, 16, 0], [5, 14, 0], [-5, 14, 0], [7, 12, 0], [-7, 12, 0],
                     [7.5, 11, 0], [-7.5, 11, 0]], float)
    sk = SkeletonAsset(joints=rest[None].astype(np.float32), parents=np.asarray(SMPL_PARENTS), fps=30,
                       names=("pelvis", "left_hip"), radius=0.5)
    pose = look_at_pose(np.array([0.0, 10.0, 45.0]), np.array([0.0, 10.0, 0.0]))
    with Renderer(W, H, sk) as r:
        frame = r.render(sk.joints[0], [_spec(pose)]).copy()
    assert matches(patch(frame, pixel_of(rest[0], pose, FOV, W, H)), sk.colours()[0])
    knee_thigh = (rest[1] + rest[4]) / 2  # the left thigh capsule: left_hip is blue
    assert matches(patch(frame, pixel_of(knee_thigh, pose, FOV, W, H)), sk.colours()[4], tol=45)
    empty = patch(frame, pixel_of(np.array([5.0, 5.0, 0.0]), pose, FOV, W, H))
    assert not matches(empty, sk.colours()[0])


def test_two_views_side_by_side(gl, scene):
    _, asset, skin, _, _ = scene
    a = look_at_pose(np.array([0.0, 11.0, 45.0]), np.array([0.0, 10.0, 0.0]))
    b = look_at_pose(np.array([0.0, 11.0, 45.0]), np.array([0.0, 11.0, 90.0]))
    with Renderer(W, H, asset, views=2) as r:
        both = r.render(skin, [_spec(a), _spec(b)]).copy()
        with pytest.raises(ConfigError, match="draws 2 view"):
            r.render(skin, [_spec(a)])
        with pytest.raises(ConfigError, match=r"expected \(\d+, 4, 4\) skinning matrices"):
            r.render(skin[:3], [_spec(a), _spec(b)])
    with Renderer(W, H, asset) as r:
        left = r.render(skin, [_spec(a)]).copy()
    assert both.shape == (H, 2 * W, 3)
    assert np.abs(both[:, :W].astype(int) - left.astype(int)).max() <= 2


def test_bad_sizes(gl, scene):
    with pytest.raises(ConfigError, match="width must be a whole number of pixels"):
        Renderer(8, 100, scene[1])
