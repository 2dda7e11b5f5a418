"""Camera matrices for the renderer: MMD camera poses → OpenGL view/projection, the overview camera, overlays.

Conventions: right-handed, y-up world in MMD units (:mod:`choreocam.geometry.coordinates`); a
:class:`~choreocam.geometry.camera.CameraPose` looks along its ``z_axis`` with ``y_axis`` up. OpenGL
matrices are (..., 4, 4) float32 for column vectors (``clip = proj @ view @ world``); a camera looks
down its own −Z, so ``view = inverse(camera_to_world(pose))``. Field of view is vertical, in degrees
(MMD's view angle).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from choreocam.core.errors import ConfigError
from choreocam.geometry.camera import CameraPose

__all__ = [
    "NEAR",
    "FAR",
    "ViewSpec",
    "camera_path_lines",
    "frustum_lines",
    "look_at_pose",
    "orthographic",
    "overview_pose",
    "perspective",
    "view_matrix",
]

#: Clip planes in MMD units (about 8 cm): 0.5 units ≈ 4 cm in front of the lens, 5000 ≈ 400 m.
NEAR = 0.5
FAR = 5000.0


def perspective(fov: np.ndarray | float, aspect: float, *, near: float = NEAR, far: float = FAR) -> np.ndarray:
    """(..., 4, 4) OpenGL perspective projection for a vertical field of view ``fov`` (degrees)."""
    fov = np.asarray(fov, np.float64)
    if not np.all(np.isfinite(fov)) or np.any((fov <= 0) | (fov >= 180)):
        raise ConfigError(f"field of view must be in (0, 180) degrees, got {fov.min()!r}..{fov.max()!r}")
    f = 1.0 / np.tan(np.radians(fov) / 2.0)
    out = np.zeros((*fov.shape, 4, 4))
    out[..., 0, 0] = f / aspect
    out[..., 1, 1] = f
    out[..., 2, 2] = (far + near) / (near - far)
    out[..., 2, 3] = 2.0 * far * near / (near - far)
    out[..., 3, 2] = -1.0
    return out.astype(np.float32)


def orthographic(
    half_height: np.ndarray | float, aspect: float, *, near: float = -FAR, far: float = FAR
) -> np.ndarray:
    """(..., 4, 4) OpenGL orthographic projection showing ``2 · half_height`` units vertically."""
    h = np.maximum(np.asarray(half_height, np.float64), 1e-6)
    out = np.zeros((*h.shape, 4, 4))
    out[..., 0, 0] = 1.0 / (h * aspect)
    out[..., 1, 1] = 1.0 / h
    out[..., 2, 2] = -2.0 / (far - near)
    out[..., 2, 3] = -(far + near) / (far - near)
    out[..., 3, 3] = 1.0
    return out.astype(np.float32)


def view_matrix(pose: CameraPose) -> np.ndarray:
    """(..., 4, 4) world-to-camera matrices of numpy poses (rows right, up, −facing)."""
    eye = np.asarray(pose.eye, np.float64)
    rows = np.stack([np.asarray(pose.x_axis, np.float64), np.asarray(pose.y_axis, np.float64),
                     -np.asarray(pose.z_axis, np.float64)], axis=-2)  # (..., 3, 3)
    out = np.zeros((*eye.shape[:-1], 4, 4))
    out[..., :3, :3] = rows
    out[..., :3, 3] = -np.einsum("...ij,...j->...i", rows, eye)
    out[..., 3, 3] = 1.0
    return out.astype(np.float32)


def look_at_pose(
    eye: np.ndarray, target: np.ndarray, *, up: tuple[float, float, float] = (0.0, 1.0, 0.0)
) -> CameraPose:
    """A level camera at ``eye`` looking at ``target`` (both (..., 3)); ``up`` picks the roll."""
    eye = np.asarray(eye, np.float64)
    facing = np.asarray(target, np.float64) - eye
    norm = np.linalg.norm(facing, axis=-1, keepdims=True)
    if np.any(norm < 1e-9):
        raise ConfigError("look_at_pose: the eye and the target coincide")
    facing = facing / norm
    right = np.cross(facing, np.asarray(up, np.float64))
    rn = np.linalg.norm(right, axis=-1, keepdims=True)
    right = np.where(rn < 1e-9, np.array([1.0, 0.0, 0.0]), right / np.maximum(rn, 1e-12))
    return CameraPose(eye=eye, x_axis=right, y_axis=np.cross(right, facing), z_axis=facing)


def overview_pose(
    points: np.ndarray,
    *,
    fov: float = 40.0,
    aspect: float = 16 / 9,
    direction: tuple[float, float, float] = (0.55, 0.42, 1.0),
    margin: float = 1.1,
) -> CameraPose:
    """A fixed camera that sees every one of ``points`` ((N, 3), e.g. the dancer over time and the shot path).

    It looks at the centre of the points' bounding box from ``direction`` (right-handed: the default
    is front-right and above — MMD models face +z here) at the distance where the bounding sphere
    fits the narrower field of view, times ``margin``.
    """
    pts = np.asarray(points, np.float64).reshape(-1, 3)
    pts = pts[np.all(np.isfinite(pts), axis=-1)]
    if pts.shape[0] == 0:
        raise ConfigError("overview_pose: no finite points to frame")
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    centre = (lo + hi) / 2.0
    radius = max(float(np.linalg.norm(pts - centre, axis=-1).max()), 5.0)
    half = math.radians(fov) / 2.0
    half_narrow = min(half, math.atan(math.tan(half) * aspect))
    dist = margin * radius / math.sin(half_narrow)
    d = np.asarray(direction, np.float64)
    d = d / np.linalg.norm(d)
    return look_at_pose(centre + d * dist, centre)


@dataclass
class ViewSpec:
    """One panel of a rendered frame.

    Attributes:
        view: (4, 4) world-to-camera matrix.
        projection: (4, 4) projection matrix.
        lines: optional (N, 2, 3) world-space segments drawn over the scene (frustum, path).
        line_colours: (N, 3) RGB in 0..1 for ``lines``.
        draw_floor: whether to draw the floor grid.
    """

    view: np.ndarray
    projection: np.ndarray
    lines: np.ndarray | None = None
    line_colours: np.ndarray | None = None
    draw_floor: bool = True


def frustum_lines(pose: CameraPose, fov: float, aspect: float, *, depth: float = 6.0) -> np.ndarray:
    """(9, 2, 3) segments of a camera pyramid: 4 edges from the eye, the far rectangle, an "up" tick."""
    eye = np.asarray(pose.eye, np.float64)
    x, y, z = (np.asarray(a, np.float64) for a in (pose.x_axis, pose.y_axis, pose.z_axis))
    h = depth * math.tan(math.radians(fov) / 2.0)
    w = h * aspect
    c = eye + z * depth
    corners = [c + sx * w * x + sy * h * y for sx, sy in ((-1, -1), (1, -1), (1, 1), (-1, 1))]
    segs = [(eye, k) for k in corners]
    segs += [(corners[i], corners[(i + 1) % 4]) for i in range(4)]
    segs.append((c + h * y, c + 1.35 * h * y))
    return np.asarray(segs, np.float32)


def camera_path_lines(eyes: np.ndarray, *, step: int = 1) -> np.ndarray:
    """(N − 1, 2, 3) segments joining consecutive eye positions ``eyes`` ((N, 3)), every ``step``-th one."""
    e = np.asarray(eyes, np.float32)[::max(1, int(step))]
    if e.shape[0] < 2:
        return np.zeros((0, 2, 3), np.float32)
    return np.stack([e[:-1], e[1:]], axis=1)
