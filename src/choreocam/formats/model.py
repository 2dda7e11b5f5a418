"""Read any MMD model file (PMD or PMX) by its signature into the common :class:`MmdModel`.

The file's first bytes decide, not its extension: ``Pmd`` is PMD 1.0 (:mod:`.pmd`), ``PMX `` is
PMX 2.0 / 2.1 (:mod:`.pmx`). Anything else is a :class:`FormatError`.
"""

from __future__ import annotations

from choreocam.core.errors import FormatError
from choreocam.core.paths import PathLike, require_file
from choreocam.formats.mmd_model import MmdModel
from choreocam.formats.pmd import PMD_SIGNATURE, parse_pmd
from choreocam.formats.pmx import PMX_SIGNATURE, parse_pmx
from choreocam.formats.vmd import _looks_like

__all__ = ["parse_model", "read_model"]


def parse_model(data: bytes | bytearray | memoryview, *, path: str = "<bytes>") -> MmdModel:
    """Parse a PMD or PMX file from memory, choosing the reader by the signature.

    Raises:
        FormatError: the bytes start with neither signature, or the file is malformed.
    """
    head = bytes(data[:4])
    if head.startswith(PMX_SIGNATURE):
        return parse_pmx(data, path=path)
    if head.startswith(PMD_SIGNATURE):
        return parse_pmd(data, path=path)
    if not head:
        raise FormatError(f"{path}: the file is empty, expected a PMD or PMX model (starting with "
                          f"{PMD_SIGNATURE!r} or {PMX_SIGNATURE!r})")
    looks = _looks_like(bytes(data[:32]))
    raise FormatError(
        f"{path}: header at byte 0: signature {head!r} is not an MMD model signature ({PMD_SIGNATURE!r} for PMD, "
        f"{PMX_SIGNATURE!r} for PMX)" + (f"; {looks}" if looks else "")
    )


def read_model(path: PathLike) -> MmdModel:
    """Read a PMD or PMX model file (see :func:`parse_model`).

    Raises:
        UsageError: the file does not exist.
        FormatError: the file is not a valid PMD or PMX file.
    """
    p = require_file(path, what="model file")
    return parse_model(p.read_bytes(), path=str(p))
