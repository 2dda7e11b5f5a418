"""What the renderer draws, prepared on the CPU: skinned MMD meshes and capsule skeletons.

Everything here is numpy (no OpenGL), right-handed and in MMD units, so it is testable without a
display. :class:`MeshAsset` converts a PMD/PMX model (left-handed, as stored) to right-handed
vertices, normals and triangles (winding flipped with the handedness, so OpenGL's counter-clockwise
front faces are MMD's front faces), keeps up to four bone weights per vertex (SDEF and QDEF are
blended linearly) and resolves material textures next to the model file. Skinning matrices for a
baked frame are ``world_b · T(−rest_b)``: MMD bones have no rest rotation, only a rest position.

:class:`SkeletonAsset` is joint-only motion (AIST++/SMPL joints, a baked ``.npz``): one capsule per
parent–child bone.
"""

from __future__ import annotations

import re
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from choreocam.core.errors import ConfigError, FormatError, MissingDependencyError
from choreocam.formats.mmd_model import MmdModel

__all__ = [
    "MAX_TEXTURE_PIXELS",
    "MAX_TEXTURE_SIDE",
    "MeshAsset",
    "MaterialDraw",
    "SkeletonAsset",
    "load_texture",
    "skin_matrices",
]

#: Largest texture side decoded, in pixels (GPUs' usual GL_MAX_TEXTURE_SIZE) ...
MAX_TEXTURE_SIDE = 16384
#: ... and largest pixel count (8192 x 8192: 256 MiB as RGBA); larger textures are drawn in the material colour.
MAX_TEXTURE_PIXELS = 8192 * 8192

#: Extensions of sphere-map textures, which are not drawn.
_SPHERE_EXTS = (".sph", ".spa")


@dataclass(frozen=True)
class MaterialDraw:
    """One material's draw call: faces ``[first_face, first_face + n_faces)`` of the asset.

    ``colour`` is the unlit base RGBA in 0..1 (MMD: ambient + diffuse × the default light colour,
    clamped; alpha from the diffuse), ``texture`` an (H, W, 4) uint8 image or ``None``.
    """

    name: str
    first_face: int
    n_faces: int
    colour: np.ndarray
    double_sided: bool
    texture: np.ndarray | None


#: MMD's default light colour (154/255 grey), which scales the diffuse colour.
MMD_LIGHT = 154.0 / 255.0


@dataclass(frozen=True)
class MeshAsset:
    """A model's mesh ready to draw: (V, …) arrays, right-handed, MMD units.

    Attributes:
        positions, normals: (V, 3) float32 rest-pose vertices and unit normals.
        uvs: (V, 2) float32 texture coordinates (v down, as MMD stores them).
        joints: (V, 4) int32 bone indices (unused slots 0 with weight 0).
        weights: (V, 4) float32 bone weights summing to 1.
        faces: (T, 3) int32 triangles, counter-clockwise from the front.
        rest: (B, 3) float32 bone rest positions.
        bone_names: (B,) names, the order of the baked motion's bones.
        materials: draw calls in MMD's order.
    """

    positions: np.ndarray
    normals: np.ndarray
    uvs: np.ndarray
    joints: np.ndarray
    weights: np.ndarray
    faces: np.ndarray
    rest: np.ndarray
    bone_names: tuple[str, ...]
    materials: tuple[MaterialDraw, ...]

    @property
    def n_bones(self) -> int:
        return int(self.rest.shape[0])

    @property
    def n_triangles(self) -> int:
        return int(self.faces.shape[0])

    @classmethod
    def from_model(cls, model: MmdModel, *, texture_dir: Path | str | None = None) -> MeshAsset:
        """Prepare ``model`` for drawing; textures are looked up under ``texture_dir`` (the model's folder).

        Missing, unreadable or too large texture files (see :func:`load_texture`) fall back to the
        material colour, with one warning naming them (and the size of a too large one). Materials
        whose alpha is 0 (MMD's way to hide parts) are dropped.

        Raises:
            FormatError: the mesh references bones or vertices that do not exist, or the
                materials cover more faces than the mesh has.
        """
        mesh, n_bones = model.mesh, len(model.skeleton)
        idx = np.asarray(mesh.bone_indices, np.int64)
        w = np.asarray(mesh.bone_weights, np.float64).copy()
        w[idx < 0] = 0.0
        if np.any(idx >= n_bones):
            bad = int(np.argmax(np.any(idx >= n_bones, axis=1)))
            raise FormatError(f"model {model.name!r}: vertex {bad} is weighted to bone {int(idx[bad].max())}, "
                              f"but the model has {n_bones} bones")
        total = w.sum(axis=1, keepdims=True)
        w = np.where(total > 1e-8, w / np.where(total > 1e-8, total, 1.0), np.array([1.0, 0.0, 0.0, 0.0]))
        joints = np.where(idx < 0, 0, idx).astype(np.int32)
        faces = np.asarray(mesh.faces, np.int64)
        if faces.size and (faces.min() < 0 or faces.max() >= mesh.n_vertices):
            raise FormatError(f"model {model.name!r}: a face references vertex {int(faces.max())}, "
                              f"but the mesh has {mesh.n_vertices} vertices")
        flip = np.array([1.0, 1.0, -1.0], np.float32)
        materials = _materials(model, faces.shape[0], texture_dir)
        return cls(
            positions=(np.asarray(mesh.positions, np.float32) * flip),
            normals=_unit(np.asarray(mesh.normals, np.float32) * flip),
            uvs=np.asarray(mesh.uvs, np.float32),
            joints=joints, weights=w.astype(np.float32),
            faces=np.ascontiguousarray(faces[:, [0, 2, 1]].astype(np.int32)),
            rest=np.asarray(model.skeleton.positions, np.float32) * flip,
            bone_names=tuple(model.skeleton.names), materials=materials,
        )


def _unit(v: np.ndarray) -> np.ndarray:
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return np.where(n > 1e-12, v / np.maximum(n, 1e-12), np.array([0.0, 1.0, 0.0], np.float32)).astype(np.float32)


def _materials(model: MmdModel, n_faces: int, texture_dir: Path | str | None) -> tuple[MaterialDraw, ...]:
    out: list[MaterialDraw] = []
    missing: list[str] = []
    cache: dict[int, np.ndarray | None] = {}
    for m, (start, end) in zip(model.materials, model.material_face_ranges(), strict=True):
        if end > n_faces:
            raise FormatError(f"model {model.name!r}: material {m.name!r} covers faces {start}..{end}, "
                              f"but the mesh has {n_faces}")
        alpha = float(m.diffuse[3])
        if end <= start or alpha <= 0.0:
            continue
        rgb = np.clip(np.asarray(m.ambient, np.float64) + np.asarray(m.diffuse[:3], np.float64) * MMD_LIGHT, 0, 1)
        texture = None
        if texture_dir is not None and 0 <= m.texture < len(model.textures):
            if m.texture not in cache:
                cache[m.texture] = _find_texture(model.textures[m.texture], Path(texture_dir), missing)
            texture = cache[m.texture]
        out.append(MaterialDraw(name=m.name, first_face=start, n_faces=end - start,
                                colour=np.append(rgb, alpha).astype(np.float32),
                                double_sided=bool(m.flags & 0x01), texture=texture))
    if missing:
        warnings.warn(f"{len(missing)} texture(s) not found or unreadable next to the model, drawn in the "
                      f"material colour instead: {', '.join(sorted(set(missing)))}", stacklevel=3)
    return tuple(out)


def _find_texture(name: str, folder: Path, missing: list[str]) -> np.ndarray | None:
    # PMD joins "texture*sphere"; PMX paths use backslashes and any case.
    parts = [p for p in name.replace("\\", "/").split("*") if p and not p.lower().endswith(_SPHERE_EXTS)]
    if not parts:
        return None
    rel = parts[0]
    path = folder / rel
    if not path.is_file():
        path = _case_insensitive(folder, rel)
    if path is None:
        missing.append(rel)
        return None
    try:
        return load_texture(path)
    except _TextureTooLarge as exc:
        missing.append(f"{rel} ({exc.size_text}, over the {MAX_TEXTURE_SIDE}-pixel side or "
                       f"{MAX_TEXTURE_PIXELS}-pixel limit)")
        return None
    except FormatError:
        missing.append(rel)
        return None


def _case_insensitive(folder: Path, rel: str) -> Path | None:
    here = folder
    for part in [p for p in rel.split("/") if p and p != "."]:
        if not here.is_dir():
            return None
        match = [c for c in here.iterdir() if c.name.lower() == part.lower()]
        if not match:
            return None
        here = match[0]
    return here if here.is_file() else None


class _TextureTooLarge(FormatError):
    """A texture whose header declares more pixels than :data:`MAX_TEXTURE_PIXELS` (it is not decoded)."""

    def __init__(self, path: Path | str, size_text: str) -> None:
        super().__init__(f"{path}: texture of {size_text} is too large to decode (at most {MAX_TEXTURE_SIDE} "
                         f"pixels a side and {MAX_TEXTURE_PIXELS} pixels in all)")
        self.size_text = size_text


def _bomb_size(path: Path | str, exc: Exception) -> str:
    # Pillow refuses images over twice its MAX_IMAGE_PIXELS in Image.open, before the size is returned:
    # read a PNG's size from its IHDR, else take the pixel count from Pillow's message.
    try:
        with open(path, "rb") as fh:
            head = fh.read(24)
    except OSError:
        head = b""
    if head[:8] == b"\x89PNG\r\n\x1a\n" and head[12:16] == b"IHDR":
        return f"{int.from_bytes(head[16:20], 'big')}x{int.from_bytes(head[20:24], 'big')} pixels"
    match = re.search(r"\((\d+) pixels\)", str(exc))
    return f"{match.group(1)} pixels" if match else "more pixels than Pillow's decompression-bomb limit"


def load_texture(path: Path | str) -> np.ndarray:
    """Read an image file as (H, W, 4) uint8 RGBA, top row first (Pillow: BMP, PNG, TGA, JPEG, DDS …).

    The size is read from the header first: images over :data:`MAX_TEXTURE_SIDE` pixels a side or
    :data:`MAX_TEXTURE_PIXELS` pixels in all (decompression bombs among them) are refused before
    anything is decoded.

    Raises:
        MissingDependencyError: Pillow is not installed.
        FormatError: the file is not an image Pillow can read, or it is too large.
    """
    try:
        from PIL import Image
    except ImportError as exc:  # pragma: no cover - Pillow is a dependency
        raise MissingDependencyError("reading textures needs Pillow: pip install pillow") from exc
    try:
        with warnings.catch_warnings():
            # Pillow warns (and, over twice its limit, raises) for huge images; both mean "too large" here.
            warnings.simplefilter("error", Image.DecompressionBombWarning)
            with Image.open(path) as im:
                width, height = im.size
                if width > MAX_TEXTURE_SIDE or height > MAX_TEXTURE_SIDE or width * height > MAX_TEXTURE_PIXELS:
                    raise _TextureTooLarge(path, f"{width}x{height} pixels")
                return np.asarray(im.convert("RGBA"), np.uint8).copy()
    except FormatError:
        raise
    except (Image.DecompressionBombError, Image.DecompressionBombWarning) as exc:
        raise _TextureTooLarge(path, _bomb_size(path, exc)) from None
    except MemoryError:
        raise FormatError(f"{path}: not a readable image (out of memory while decoding it)") from None
    except Exception as exc:  # noqa: BLE001 - Pillow's decoders raise many types for a corrupt file
        raise FormatError(f"{path}: not a readable image ({' '.join(str(exc).split())[:200]})") from exc


def skin_matrices(world: np.ndarray, rest: np.ndarray) -> np.ndarray:
    """(..., B, 4, 4) float32 skinning matrices ``world · T(−rest)`` from bone world matrices and rest positions."""
    world = np.asarray(world, np.float32)
    out = world.copy()
    out[..., :3, 3] = world[..., :3, 3] - np.einsum("...ij,...j->...i", world[..., :3, :3], rest)
    return out


# -- joint-only motion ------------------------------------------------------------------------------
@dataclass(frozen=True)
class SkeletonAsset:
    """Joint positions per frame, drawn as capsules: (F, J, 3) float32 right-handed MMD units.

    Attributes:
        joints: (F, J, 3) positions.
        parents: (J,) int parent of each joint, −1 for roots; one capsule per joint with a parent.
        fps: frame rate.
        radius: capsule radius in MMD units.
        names: optional joint names (used to colour left/right sides).
    """

    joints: np.ndarray
    parents: np.ndarray
    fps: float
    radius: float = 0.45
    names: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        j = np.asarray(self.joints)
        if j.ndim != 3 or j.shape[-1] != 3 or j.shape[0] < 1:
            raise ConfigError(f"skeleton joints must have shape (frames, joints, 3), got {j.shape}")
        p = np.asarray(self.parents)
        if p.shape != (j.shape[1],):
            raise ConfigError(f"skeleton parents must have shape ({j.shape[1]},), got {p.shape}")
        if np.any((p < -1) | (p >= j.shape[1])):
            raise ConfigError(f"skeleton parents must be -1 or joint indices below {j.shape[1]}")
        if not np.all(np.isfinite(j)):
            raise ConfigError("skeleton joints contain NaN or infinite values")
        if not (np.isfinite(self.fps) and self.fps > 0):
            raise ConfigError(f"skeleton fps must be positive, got {self.fps!r}")

    @property
    def n_frames(self) -> int:
        return int(self.joints.shape[0])

    def bones(self) -> tuple[np.ndarray, np.ndarray]:
        """(child, parent) index arrays of the drawn capsules."""
        child = np.nonzero(np.asarray(self.parents) >= 0)[0]
        return child, np.asarray(self.parents)[child]

    def colours(self) -> np.ndarray:
        """(J, 3) RGB per joint: left side (名 starting 左 / "left"/"l_") blue, right red, centre grey."""
        n = self.joints.shape[1]
        out = np.tile(np.array([0.78, 0.76, 0.72], np.float32), (n, 1))
        for i, name in enumerate(self.names[:n]):
            low = name.lower()
            if name.startswith("左") or low.startswith(("left", "l_")):
                out[i] = (0.32, 0.55, 0.95)
            elif name.startswith("右") or low.startswith(("right", "r_")):
                out[i] = (0.93, 0.40, 0.36)
        return out
