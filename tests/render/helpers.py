"""Pixel checks for rendered frames: where points project, and whether a pixel shows a material's colour."""

from __future__ import annotations

import numpy as np

from choreocam.geometry.camera import CameraPose, project_points
from choreocam.render.assets import MMD_LIGHT

SHADOW_TINT = np.array([0.70, 0.70, 0.80])  # the shader's shadow tint (render/gl.py)


def base_colour(material) -> np.ndarray:  # noqa: ANN001 - a formats Material
    return np.clip(np.asarray(material.ambient) + np.asarray(material.diffuse[:3]) * MMD_LIGHT, 0, 1)


def shades(rgb: np.ndarray) -> np.ndarray:
    """(K, 3) colours, 0..255, that the toon shader can give a surface of base colour ``rgb``."""
    k = np.linspace(0.0, 1.0, 21)[:, None]
    return 255.0 * np.asarray(rgb) * (SHADOW_TINT + k * (1.0 - SHADOW_TINT))


def matches(pixels: np.ndarray, rgb: np.ndarray, *, tol: float = 30.0) -> np.ndarray:
    """Which of ``pixels`` ((..., 3) uint8) are within ``tol`` of a shade of ``rgb``."""
    p = np.asarray(pixels, np.float64)[..., None, :]
    return np.min(np.linalg.norm(p - shades(rgb), axis=-1), axis=-1) < tol


def pixel_of(point: np.ndarray, pose: CameraPose, fov: float, width: int, height: int) -> tuple[int, int]:
    """(row, column) of a world point seen through ``pose``."""
    uv, depth = project_points(np.asarray(point)[None], pose, fov, aspect=width / height)
    assert depth[0] > 0
    u, v = uv[0]
    return int(round((1 - v) / 2 * height - 0.5)), int(round((u + 1) / 2 * width - 0.5))


def patch(frame: np.ndarray, rc: tuple[int, int], r: int = 1) -> np.ndarray:
    """The median colour of the (2r+1)² patch around a pixel."""
    row, col = rc
    block = frame[max(row - r, 0):row + r + 1, max(col - r, 0):col + r + 1].reshape(-1, 3)
    return np.median(block, axis=0)
