from __future__ import annotations

import math

import numpy as np
import pytest

from choreocam.core.errors import ConfigError
from choreocam.geometry.camera import camera_to_world, mmd_camera_pose, project_points
from choreocam.render.views import (
    camera_path_lines,
    frustum_lines,
    look_at_pose,
    orthographic,
    overview_pose,
    perspective,
    view_matrix,
)


def _ndc(proj: np.ndarray, view: np.ndarray, p: np.ndarray) -> np.ndarray:
    c = proj.astype(np.float64) @ view.astype(np.float64) @ np.append(p, 1.0)
    return c[:3] / c[3]


def test_view_matrix_inverts_camera_to_world(rng):
    pose = mmd_camera_pose(rng.uniform(-50, -10, 5), rng.normal(size=(5, 3)) * 5, rng.uniform(-1, 1, (5, 3)))
    v = view_matrix(pose)
    c2w = camera_to_world(pose)
    np.testing.assert_allclose(v.astype(np.float64) @ c2w, np.broadcast_to(np.eye(4), (5, 4, 4)), atol=1e-5)


def test_perspective_matches_project_points_and_the_vertical_fov(rng):
    pose = mmd_camera_pose(np.array(-30.0), np.array([0.0, 10.0, 0.0]), np.array([0.2, 0.5, 0.1]))
    fov, aspect = 27.0, 16 / 9
    pts = rng.normal(size=(20, 3)) * 4 + np.array([0.0, 10.0, 0.0])
    uv, depth = project_points(pts, pose, fov, aspect=aspect)
    ndc = np.array([_ndc(perspective(fov, aspect), view_matrix(pose), p) for p in pts])
    np.testing.assert_allclose(ndc[:, :2], uv, atol=1e-4)
    # a point at the top edge of the vertical field of view lands on NDC y = 1
    top = pose.eye + 10 * pose.z_axis + 10 * math.tan(math.radians(fov / 2)) * pose.y_axis
    assert _ndc(perspective(fov, aspect), view_matrix(pose), top)[1] == pytest.approx(1.0, abs=1e-5)


def test_depth_maps_near_and_far_planes():
    proj = perspective(40.0, 1.0, near=1.0, far=100.0)
    assert (proj.astype(np.float64) @ [0, 0, -1.0, 1])[2] / 1.0 == pytest.approx(-1.0, abs=1e-6)
    c = proj.astype(np.float64) @ [0, 0, -100.0, 1]
    assert c[2] / c[3] == pytest.approx(1.0, abs=1e-5)


def test_orthographic_shows_two_half_heights():
    ortho = orthographic(5.0, 2.0)
    assert (ortho @ [10.0, 5.0, -3.0, 1.0])[:2] == pytest.approx([1.0, 1.0])


def test_bad_fov_is_refused():
    with pytest.raises(ConfigError, match=r"field of view must be in \(0, 180\)"):
        perspective(0.0, 1.0)


def test_overview_sees_every_point(rng):
    pts = rng.normal(size=(200, 3)) * np.array([20.0, 5.0, 8.0]) + np.array([10.0, 8.0, -3.0])
    pose = overview_pose(pts, fov=40.0, aspect=16 / 9)
    uv, depth = project_points(pts, pose, 40.0, aspect=16 / 9)
    assert np.all(depth > 0) and np.all(np.abs(uv) <= 1.0)
    assert pose.eye[1] > pts[:, 1].mean()  # from above


def test_look_at_pose_is_level_and_orthonormal():
    pose = look_at_pose(np.array([10.0, 5.0, 10.0]), np.array([0.0, 5.0, 0.0]))
    axes = np.stack([pose.x_axis, pose.y_axis, pose.z_axis])
    np.testing.assert_allclose(axes @ axes.T, np.eye(3), atol=1e-12)
    assert pose.x_axis[1] == pytest.approx(0.0)
    with pytest.raises(ConfigError, match="coincide"):
        look_at_pose(np.zeros(3), np.zeros(3))


def test_frustum_and_path_lines():
    pose = look_at_pose(np.array([0.0, 0.0, 10.0]), np.zeros(3))
    lines = frustum_lines(pose, 90.0, 1.0, depth=2.0)
    assert lines.shape == (9, 2, 3)
    np.testing.assert_allclose(lines[0, 0], [0, 0, 10])
    np.testing.assert_allclose(np.abs(lines[0, 1] - [0, 0, 8]), [2, 2, 0], atol=1e-6)
    path = camera_path_lines(np.arange(12.0).reshape(4, 3))
    assert path.shape == (3, 2, 3) and np.all(path[1:, 0] == path[:-1, 1])
    assert camera_path_lines(np.zeros((1, 3))).shape == (0, 2, 3)
