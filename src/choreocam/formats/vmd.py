"""VMD (Vocaloid Motion Data): MMD's motion, morph, camera, light, self-shadow and IK/visibility keys.

Layout (all little-endian; u32 counts; f32 floats; names fixed-width cp932, NUL-padded):

====================  =====================================================================
header                30-byte signature (``Vocaloid Motion Data file`` = version 1,
                      ``Vocaloid Motion Data 0002`` = version 2), model name (10 bytes in v1,
                      20 in v2)
bones (111 B each)    name 15 · u32 frame · f32×3 position · f32×4 rotation (x, y, z, w) ·
                      64 interpolation bytes
morphs (23 B)         name 15 · u32 frame · f32 weight
cameras (61 B)        u32 frame · f32 distance · f32×3 target · f32×3 rotation (Euler, rad) ·
                      24 interpolation bytes · u32 view angle (degrees) · u8 perspective flag
lights (28 B)         u32 frame · f32×3 colour · f32×3 direction
self-shadow (9 B)     u32 frame · u8 mode · f32 distance
IK / visibility       u32 frame · u8 visible · u32 n · n × (name 20 · u8 enabled)
====================  =====================================================================

Each section is a u32 count followed by its records. A file may end after any section (many
camera files end after the light count); :attr:`VmdMotion.sections` records how many section
counts the file held so that writing reproduces it byte for byte, and bytes after the last
section are kept in :attr:`VmdMotion.trailing`.

Values are kept exactly as stored: MMD's left-handed, y-up coordinates in MMD units, radians,
integer degrees, raw interpolation bytes and raw name bytes (the ``name`` fields of the record
arrays hold the raw bytes; :meth:`VmdMotion.bone_names` and friends decode them). Keys stay in
file order; nothing is sorted.

Interpolation, decoded by :func:`bone_curves` / :func:`camera_curves` as ``(x1, x2, y1, y2)``
per channel (control points P1 = (x1, y1)/127, P2 = (x2, y2)/127 of a cubic Bezier from (0, 0)
to (1, 1)):

* bone keys: channels X, Y, Z, rotation. Channel c is read from row c of the 4 × 16 block at
  byte offsets 16c + (0, 4, 8, 12) = (x1, y1, x2, y2). Newer MMD versions store a physics
  toggle in bytes 2–3 of row 0, so row 0 is not used for Z and rotation.
* camera keys: channels target X, Y, Z, rotation, distance, view angle; channel c is bytes
  4c .. 4c+3 in the order (x1, x2, y1, y2).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from choreocam.core.errors import FormatError
from choreocam.core.paths import PathLike, atomic_write_bytes, require_file
from choreocam.formats.binary import BinaryReader, decode_fixed_name, decode_fixed_names, encode_fixed_name

__all__ = [
    "BONE_KEY_DTYPE",
    "CAMERA_KEY_DTYPE",
    "CAMERA_MODEL_NAME",
    "IK_BONE_DTYPE",
    "LIGHT_KEY_DTYPE",
    "LINEAR_CURVE",
    "MORPH_KEY_DTYPE",
    "SECTIONS",
    "SHADOW_KEY_DTYPE",
    "VMD_V1_SIGNATURE",
    "VMD_V2_SIGNATURE",
    "VmdIkKey",
    "VmdMotion",
    "bone_curves",
    "camera_curves",
    "camera_cuts",
    "encode_bone_curves",
    "encode_camera_curves",
    "parse_vmd",
    "read_vmd",
    "vmd_to_bytes",
    "write_vmd",
]

VMD_V1_SIGNATURE = b"Vocaloid Motion Data file"
VMD_V2_SIGNATURE = b"Vocaloid Motion Data 0002"
SIGNATURE_SIZE = 30
#: The model name MMD requires for camera/light motion files.
CAMERA_MODEL_NAME = "カメラ・照明"
#: A linear Bezier curve as (x1, x2, y1, y2).
LINEAR_CURVE = (20, 107, 20, 107)

BONE_KEY_DTYPE = np.dtype(
    [
        ("name", "S15"),
        ("frame", "<u4"),
        ("position", "<f4", (3,)),
        ("rotation", "<f4", (4,)),
        ("interpolation", "u1", (64,)),
    ]
)
MORPH_KEY_DTYPE = np.dtype([("name", "S15"), ("frame", "<u4"), ("weight", "<f4")])
CAMERA_KEY_DTYPE = np.dtype(
    [
        ("frame", "<u4"),
        ("distance", "<f4"),
        ("target", "<f4", (3,)),
        ("rotation", "<f4", (3,)),
        ("interpolation", "u1", (24,)),
        ("fov", "<u4"),
        ("perspective", "u1"),
    ]
)
LIGHT_KEY_DTYPE = np.dtype([("frame", "<u4"), ("color", "<f4", (3,)), ("direction", "<f4", (3,))])
SHADOW_KEY_DTYPE = np.dtype([("frame", "<u4"), ("mode", "u1"), ("distance", "<f4")])
IK_BONE_DTYPE = np.dtype([("name", "S20"), ("enabled", "u1")])
_IK_HEADER_SIZE = 9  # u32 frame, u8 visible, u32 count

#: Section names in file order, with their record dtypes (IK records are variable-size).
SECTIONS: tuple[tuple[str, np.dtype | None], ...] = (
    ("bones", BONE_KEY_DTYPE),
    ("morphs", MORPH_KEY_DTYPE),
    ("cameras", CAMERA_KEY_DTYPE),
    ("lights", LIGHT_KEY_DTYPE),
    ("shadows", SHADOW_KEY_DTYPE),
    ("ik", None),
)
_SECTION_NAMES = tuple(name for name, _ in SECTIONS)
_RECORD_LABELS = {"bones": "bone key", "morphs": "morph key", "cameras": "camera key", "lights": "light key",
                  "shadows": "self-shadow key"}

assert BONE_KEY_DTYPE.itemsize == 111 and MORPH_KEY_DTYPE.itemsize == 23 and CAMERA_KEY_DTYPE.itemsize == 61
assert LIGHT_KEY_DTYPE.itemsize == 28 and SHADOW_KEY_DTYPE.itemsize == 9 and IK_BONE_DTYPE.itemsize == 21


@dataclass
class VmdIkKey:
    """One IK/visibility key: the model's visibility and the enabled state of each named IK bone.

    Attributes:
        frame: frame number (30 fps).
        visible: visibility byte as stored (MMD writes 0 or 1).
        bones: structured array of :data:`IK_BONE_DTYPE` (raw 20-byte name, enabled byte).
    """

    frame: int
    visible: int
    bones: np.ndarray = field(default_factory=lambda: np.zeros(0, IK_BONE_DTYPE))

    def bone_names(self) -> list[str]:
        return decode_fixed_names(self.bones["name"])


def _empty(dtype: np.dtype) -> np.ndarray:
    return np.zeros(0, dtype)


@dataclass
class VmdMotion:
    """A whole VMD file, lossless.

    Attributes:
        signature: the raw 30-byte signature field (the version is read from its prefix).
        model_name_raw: the raw model name field (10 bytes in v1, 20 in v2).
        bones, morphs, cameras, lights, shadows: structured arrays of the ``*_KEY_DTYPE`` dtypes,
            in file order.
        ik: IK/visibility keys in file order.
        sections: how many section counts the file holds (1..6). Writing emits at least this many,
            more if a later section has keys.
        trailing: bytes after the last section, written back unchanged.
        source: the file it was read from ("" when built in memory): named in playback errors, never written.
    """

    signature: bytes
    model_name_raw: bytes
    bones: np.ndarray = field(default_factory=lambda: _empty(BONE_KEY_DTYPE))
    morphs: np.ndarray = field(default_factory=lambda: _empty(MORPH_KEY_DTYPE))
    cameras: np.ndarray = field(default_factory=lambda: _empty(CAMERA_KEY_DTYPE))
    lights: np.ndarray = field(default_factory=lambda: _empty(LIGHT_KEY_DTYPE))
    shadows: np.ndarray = field(default_factory=lambda: _empty(SHADOW_KEY_DTYPE))
    ik: list[VmdIkKey] = field(default_factory=list)
    sections: int = 6
    trailing: bytes = b""
    source: str = field(default="", compare=False, repr=False)

    # -- construction ----------------------------------------------------------------------------
    @classmethod
    def new(cls, *, model_name: str = "", version: int = 2) -> VmdMotion:
        """An empty motion for a new file (all six section counts are written).

        Names longer than the model-name field are truncated at a character boundary with a warning.
        """
        if version not in (1, 2):
            raise FormatError(f"VMD version must be 1 or 2, got {version!r}")
        sig = (VMD_V2_SIGNATURE if version == 2 else VMD_V1_SIGNATURE).ljust(SIGNATURE_SIZE, b"\x00")
        raw = encode_fixed_name(model_name, 10 * version, what="VMD model name")
        return cls(signature=sig, model_name_raw=raw)

    @classmethod
    def new_camera(cls) -> VmdMotion:
        """An empty version-2 camera motion named ``カメラ・照明``, as MMD expects of camera files."""
        return cls.new(model_name=CAMERA_MODEL_NAME, version=2)

    # -- decoded views ---------------------------------------------------------------------------
    @property
    def version(self) -> int:
        """1 or 2, from the signature prefix."""
        return _version_of(self.signature, path="VmdMotion")

    @property
    def model_name(self) -> str:
        return decode_fixed_name(self.model_name_raw)

    @property
    def signature_text(self) -> str:
        return decode_fixed_name(self.signature, "ascii")

    def bone_names(self) -> list[str]:
        """Decoded bone name of every bone key (undecodable bytes as U+FFFD)."""
        return decode_fixed_names(self.bones["name"])

    def morph_names(self) -> list[str]:
        return decode_fixed_names(self.morphs["name"])

    def is_camera_file(self) -> bool:
        """True when the file carries camera keys and no bone or morph keys."""
        return len(self.cameras) > 0 and len(self.bones) == 0 and len(self.morphs) == 0

    def frame_range(self) -> tuple[int, int] | None:
        """(first, last) keyed frame over every section, or ``None`` for a file with no keys."""
        frames = [a["frame"] for a in (self.bones, self.morphs, self.cameras, self.lights, self.shadows) if len(a)]
        if self.ik:
            frames.append(np.array([k.frame for k in self.ik], dtype=np.int64))
        if not frames:
            return None
        return int(min(int(f.min()) for f in frames)), int(max(int(f.max()) for f in frames))

    def section_counts(self) -> dict[str, int]:
        return {name: len(getattr(self, name)) for name in _SECTION_NAMES}


# -- reading -------------------------------------------------------------------------------------
_VMD_PREFIX = b"Vocaloid Motion Data "  # shared by both signatures
#: (test on the file's first bytes, description) of files that end up where a VMD or a model is expected.
_KNOWN_STARTS: tuple[tuple[Callable[[bytes], bool], str], ...] = (
    (lambda h: h.startswith(_VMD_PREFIX), "a VMD motion"),
    (lambda h: h.startswith(b"Pmd"), "a PMD model"),
    (lambda h: h.startswith(b"PMX "), "a PMX model"),
    (lambda h: h.lstrip(b"\xef\xbb\xbf \t\r\n")[:9].upper() == b"HIERARCHY", "a BVH file"),
    (lambda h: h.lstrip(b"\xef\xbb\xbf \t\r\n")[:1] in (b"{", b"["), "a JSON file"),
    (lambda h: h[:4] == b"RIFF" and h[8:12] == b"WAVE", "a WAV file"),
    (lambda h: h[:3] == b"ID3" or h[:2] in (b"\xff\xfb", b"\xff\xf3", b"\xff\xf2"), "an MP3 file"),
    (lambda h: h[:4] == b"OggS", "an Ogg file"),
    (lambda h: h[:4] == b"fLaC", "a FLAC file"),
    (lambda h: h[4:8] == b"ftyp", "an MP4/MOV file"),
    (lambda h: h[:8] == b"\x89PNG\r\n\x1a\n", "a PNG image"),
    (lambda h: h[:3] == b"\xff\xd8\xff", "a JPEG image"),
    (lambda h: h[:4] == b"PK\x03\x04", "a ZIP archive (.zip, .npz)"),
    (lambda h: h[:6] == b"\x93NUMPY", "a NumPy .npy file"),
    (lambda h: h[:1] == b"\x80" and h[1:2] in (b"\x02", b"\x03", b"\x04", b"\x05"), "a Python pickle"),
    (lambda h: h[:2] == b"\x1f\x8b", "a gzip file"),
)


def _looks_like(head: bytes) -> str:
    """What a file starting with ``head`` (its first 30 or so bytes) appears to be, as a clause; '' if unknown."""
    for test, kind in _KNOWN_STARTS:
        if test(head):
            return f"the file looks like {kind}"
    if head and all(32 <= b < 127 or b in (9, 10, 13) for b in head):
        return "the file looks like text"
    return ""


def _excerpt(head: bytes, limit: int = 16) -> str:
    """A short printable excerpt of a file's first bytes: up to the first NUL or line break, at most ``limit``."""
    line = head.replace(b"\r", b"\n").lstrip(b"\n").split(b"\n", 1)[0]
    cut = line.split(b"\x00", 1)[0] or line[:8]  # binary from byte 0: its first bytes, escaped
    shown = repr(cut[:limit])
    return shown + "..." if len(cut) > limit else shown


def _version_of(signature: bytes, *, path: str) -> int:
    if signature.startswith(VMD_V2_SIGNATURE):
        return 2
    if signature.startswith(VMD_V1_SIGNATURE):
        return 1
    looks = _looks_like(signature)
    raise FormatError(
        f"{path}: header at byte 0: signature {_excerpt(signature)} is not a VMD signature "
        f"({VMD_V1_SIGNATURE.decode()!r} or {VMD_V2_SIGNATURE.decode()!r} expected)" + (f"; {looks}" if looks else "")
    )


def parse_vmd(data: bytes | bytearray | memoryview, *, path: str = "<bytes>") -> VmdMotion:
    """Parse a whole VMD file from memory.

    Args:
        data: the file's bytes.
        path: the name used in error messages.

    Raises:
        FormatError: naming the file, the section and record index and the byte offset.
    """
    r = BinaryReader(data, path=path)
    if r.size == 0:
        raise r.error("the file is empty (a VMD file starts with a 30-byte signature)")
    r.at("header")
    head = bytes(r.data[:SIGNATURE_SIZE])
    if not _VMD_PREFIX.startswith(head[: len(_VMD_PREFIX)]):
        _version_of(head, path=path)  # not a VMD at all, whatever its length: say what it looks like
    r.need(SIGNATURE_SIZE, "signature")
    version = _version_of(head, path=path)
    signature = r.take(SIGNATURE_SIZE, "signature")
    model_name_raw = r.take(10 * version, f"v{version} model name")

    arrays: dict[str, np.ndarray] = {}
    ik: list[VmdIkKey] = []
    sections = 0
    for name, dtype in SECTIONS:
        if r.remaining == 0:
            break
        r.at(f"{name} section")
        if dtype is None:
            count = r.count("I", _IK_HEADER_SIZE, "IK key")
            ik = _read_ik(r, count)
        else:
            label = _RECORD_LABELS[name]
            count = r.count("I", dtype.itemsize, label)
            arrays[name] = r.records(dtype, count, label)
        sections += 1
    if sections == 0:
        r.at("bones section")
        raise r.error("the file ends after the header; a VMD file holds at least the bone key count")
    trailing = r.take(r.remaining, "trailing bytes")
    return VmdMotion(signature=signature, model_name_raw=model_name_raw, ik=ik, sections=sections, trailing=trailing,
                     source=path or "", **arrays)


def _read_ik(r: BinaryReader, count: int) -> list[VmdIkKey]:
    keys: list[VmdIkKey] = []
    for i in range(count):
        r.at("ik section", i)
        frame = r.u32("IK key frame")
        visible = r.u8("IK key visible flag")
        n = r.count("I", IK_BONE_DTYPE.itemsize, "IK bone")
        bones = r.records(IK_BONE_DTYPE, n, "IK bone")
        keys.append(VmdIkKey(frame=frame, visible=visible, bones=bones))
    return keys


def read_vmd(path: PathLike) -> VmdMotion:
    """Read a VMD file (see :func:`parse_vmd`)."""
    p = require_file(path, what="VMD file")
    return parse_vmd(p.read_bytes(), path=str(p))


# -- writing -------------------------------------------------------------------------------------
def _check_array(motion: VmdMotion, name: str, dtype: np.dtype) -> np.ndarray:
    arr = getattr(motion, name)
    if not isinstance(arr, np.ndarray) or arr.dtype != dtype or arr.ndim != 1:
        got = f"{arr.dtype} with shape {arr.shape}" if isinstance(arr, np.ndarray) else type(arr).__name__
        raise FormatError(f"VmdMotion.{name}: expected a 1-d structured array of dtype {dtype}, got {got}")
    return arr


def vmd_to_bytes(motion: VmdMotion) -> bytes:
    """Serialise a :class:`VmdMotion`; the inverse of :func:`parse_vmd` byte for byte.

    Raises:
        FormatError: a field has the wrong size or dtype (the message names it).
    """
    if not isinstance(motion.signature, bytes | bytearray) or len(motion.signature) != SIGNATURE_SIZE:
        raise FormatError(f"VmdMotion.signature: expected {SIGNATURE_SIZE} bytes, got {motion.signature!r}")
    version = _version_of(bytes(motion.signature), path="VmdMotion.signature")
    if not isinstance(motion.model_name_raw, bytes | bytearray) or len(motion.model_name_raw) != 10 * version:
        raise FormatError(
            f"VmdMotion.model_name_raw: a version-{version} file needs a {10 * version}-byte model name, "
            f"got {len(motion.model_name_raw)} bytes"
        )
    if not 1 <= motion.sections <= len(SECTIONS):
        raise FormatError(f"VmdMotion.sections: expected 1..{len(SECTIONS)}, got {motion.sections}")
    arrays = {name: _check_array(motion, name, dtype) for name, dtype in SECTIONS if dtype is not None}
    filled = [i + 1 for i, (name, _) in enumerate(SECTIONS) if (len(motion.ik) if name == "ik" else len(arrays[name]))]
    n_sections = max([motion.sections, *filled])
    if motion.trailing and n_sections < len(SECTIONS):
        raise FormatError(
            f"VmdMotion.trailing: {len(motion.trailing)} trailing bytes after section {n_sections} would be read back "
            f"as the next section's count; trailing bytes can only follow the last (IK) section"
        )
    parts: list[bytes] = [bytes(motion.signature), bytes(motion.model_name_raw)]
    for name, dtype in SECTIONS[:n_sections]:
        if dtype is None:
            parts.append(_ik_bytes(motion.ik))
        else:
            arr = arrays[name]
            parts.append(np.uint32(len(arr)).tobytes())
            parts.append(arr.tobytes())
    parts.append(bytes(motion.trailing))
    return b"".join(parts)


def _ik_bytes(keys: list[VmdIkKey]) -> bytes:
    out = [np.uint32(len(keys)).tobytes()]
    head = np.dtype([("frame", "<u4"), ("visible", "u1"), ("count", "<u4")])
    for i, key in enumerate(keys):
        bones = key.bones
        if not isinstance(bones, np.ndarray) or bones.dtype != IK_BONE_DTYPE or bones.ndim != 1:
            raise FormatError(f"VmdMotion.ik[{i}].bones: expected a 1-d array of dtype {IK_BONE_DTYPE}")
        if not (0 <= key.frame < 2**32 and 0 <= key.visible < 256):
            raise FormatError(f"VmdMotion.ik[{i}]: frame {key.frame} or visible {key.visible} out of range")
        out.append(np.array([(key.frame, key.visible, len(bones))], head).tobytes())
        out.append(bones.tobytes())
    return b"".join(out)


def write_vmd(motion: VmdMotion, path: PathLike) -> None:
    """Write ``motion`` to ``path`` atomically (temporary file, then rename)."""
    atomic_write_bytes(path, vmd_to_bytes(motion))


# -- interpolation -------------------------------------------------------------------------------
# Byte positions inside the 64-byte bone block of (x1, x2, y1, y2) for channel c: row c, columns 0, 8, 4, 12.
_BONE_CURVE_INDEX = np.array([[16 * c + 0, 16 * c + 8, 16 * c + 4, 16 * c + 12] for c in range(4)])


def bone_curves(bones: np.ndarray) -> np.ndarray:
    """Decode bone interpolation: (N, 4 channels X/Y/Z/rotation, 4 = x1, x2, y1, y2) uint8.

    Channel c is read from row c of the block, so the physics toggle newer MMD versions store in
    bytes 2–3 of row 0 is not mistaken for the Z and rotation curves.
    """
    return np.asarray(bones["interpolation"])[:, _BONE_CURVE_INDEX]


def encode_bone_curves(curves: np.ndarray) -> np.ndarray:
    """Encode (N, 4, 4) curves (X, Y, Z, rotation; x1, x2, y1, y2) as MMD writes them: (N, 64) uint8.

    Row 0 is ``Xx1 Yx1 Zx1 Rx1 Xy1 Yy1 Zy1 Ry1 Xx2 Yx2 Zx2 Rx2 Xy2 Yy2 Zy2 Ry2``; rows 1–3 are row 0
    shifted left by 1–3 bytes, padded with ``01 00 00`` as MMD pads them. Values must be in 0..127.
    """
    c = _check_curves(curves, 4, "bone interpolation")
    n = c.shape[0]
    row0 = np.concatenate([c[:, :, 0], c[:, :, 2], c[:, :, 1], c[:, :, 3]], axis=1)  # x1s, y1s, x2s, y2s
    block = np.zeros((n, 4, 16), np.uint8)
    for r in range(1, 4):
        block[:, r, : 16 - r] = row0[:, r:]
        block[:, r, 16 - r] = 1
    block[:, 0] = row0
    return block.reshape(n, 64)


def camera_curves(cameras: np.ndarray) -> np.ndarray:
    """Decode camera interpolation: (N, 6 channels target X/Y/Z, rotation, distance, view angle, 4) uint8.

    Each channel is (x1, x2, y1, y2), stored in that order.
    """
    return np.asarray(cameras["interpolation"]).reshape(-1, 6, 4)


def encode_camera_curves(curves: np.ndarray) -> np.ndarray:
    """Encode (N, 6, 4) camera curves (x1, x2, y1, y2 per channel) into (N, 24) uint8."""
    return _check_curves(curves, 6, "camera interpolation").reshape(-1, 24)


def _check_curves(curves: np.ndarray, channels: int, what: str) -> np.ndarray:
    c = np.asarray(curves)
    if c.ndim != 3 or c.shape[1:] != (channels, 4):
        raise FormatError(f"{what}: expected shape (N, {channels}, 4), got {c.shape}")
    if c.size and (c.min() < 0 or c.max() > 127):
        raise FormatError(f"{what}: control point values must be in 0..127, got {c.min()}..{c.max()}")
    return c.astype(np.uint8)


def camera_cuts(cameras: np.ndarray) -> np.ndarray:
    """Frames ``f`` at which a camera cut happens: keys at ``f`` and ``f + 1`` both exist.

    MMD does not tween between keys one frame apart, so such a pair is a hard cut. Returns the
    sorted unique frames ``f`` (int64).
    """
    frames = np.unique(np.asarray(cameras["frame"], dtype=np.int64))
    if len(frames) < 2:
        return frames[:0]
    return frames[:-1][np.diff(frames) == 1]
