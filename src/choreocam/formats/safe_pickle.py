"""A restricted unpickler for data pickles (AIST++ motions): numpy arrays and plain containers only.

Python's :mod:`pickle` runs whatever callable a file names, so a downloaded ``.pkl`` can execute a
command on load. This module loads pickles through an :class:`pickle.Unpickler` whose
``find_class`` admits a short allowlist of globals — exactly those needed to rebuild numpy arrays,
numpy scalars and dtypes — and refuses every other global *before* it is looked up, so nothing it
names is ever imported or called. Everything else a data pickle holds (``dict``, ``list``,
``tuple``, ``str``, ``bytes``, ``int``, ``float``, ``bool``, ``None``) is built by pickle opcodes
that call no global. Admitted:

* ``numpy.ndarray``, ``numpy.dtype`` and the array/scalar reconstructors
  ``numpy[._]core.multiarray._reconstruct``, ``numpy[._]core.multiarray.scalar`` and
  ``numpy[._]core.numeric._frombuffer`` (the module is ``numpy.core`` in pickles written by NumPy 1
  and ``numpy._core`` in NumPy 2; both names map to this NumPy's functions, and the deprecated
  ``numpy.core`` alias is never imported);
* ``_codecs.encode`` restricted to the ``latin1`` codec (protocol 0–2 pickles store bytes that
  way), and ``builtins.complex``.

Names are matched exactly as (module, qualified name) pairs: dotted attribute paths, subclasses of
the admitted types defined elsewhere, and any other module are refused. Persistent ids are
refused. After loading, the result is walked and must consist of the admitted types only (an
object-dtype array's elements included).

Errors are :class:`~choreocam.core.errors.FormatError` naming the file and, for a refusal, the
global that was refused.
"""

from __future__ import annotations

import io
import pickle
from pathlib import Path
from typing import Any

import numpy as np

from choreocam.core.errors import FormatError
from choreocam.core.paths import PathLike, require_file

__all__ = ["ALLOWED_GLOBALS", "safe_pickle_load", "safe_pickle_loads"]

_multiarray = np._core.multiarray if hasattr(np, "_core") else np.core.multiarray  # type: ignore[attr-defined]
_numeric = np._core.numeric if hasattr(np, "_core") else np.core.numeric  # type: ignore[attr-defined]


def _latin1_encode(obj: Any, encoding: str = "utf-8", errors: str = "strict") -> bytes:
    """``_codecs.encode`` for the one use data pickles make of it: ``str`` → ``bytes`` in latin-1."""
    if not isinstance(obj, str) or encoding.lower().replace("-", "").replace("_", "") not in ("latin1", "iso88591"):
        raise pickle.UnpicklingError(f"_codecs.encode is admitted only for str in latin1, got encoding {encoding!r}")
    return obj.encode("latin1", errors if errors in ("strict",) else "strict")


def _frombuffer(buf: Any, dtype: Any, shape: Any, order: Any) -> np.ndarray:
    if not isinstance(dtype, np.dtype) or dtype.hasobject:
        raise pickle.UnpicklingError("_frombuffer is admitted only for plain (non-object) dtypes")
    return _numeric._frombuffer(buf, dtype, shape, order)


def _reconstruct(subtype: Any, shape: Any, dtype: Any) -> np.ndarray:
    if subtype is not np.ndarray:
        raise pickle.UnpicklingError(f"array reconstruction is admitted only for numpy.ndarray, got {subtype!r}")
    return _multiarray._reconstruct(subtype, shape, dtype)


def _scalar(dtype: Any, *args: Any) -> Any:
    if not isinstance(dtype, np.dtype) or dtype.hasobject:
        raise pickle.UnpicklingError("numpy scalars are admitted only for plain (non-object) dtypes")
    return _multiarray.scalar(dtype, *args)


_ARRAY_GLOBALS: dict[str, Any] = {"_reconstruct": _reconstruct, "scalar": _scalar}
#: Every (module, name) a data pickle may reference, mapped to what it loads as.
ALLOWED_GLOBALS: dict[tuple[str, str], Any] = {
    ("numpy", "ndarray"): np.ndarray,
    ("numpy", "dtype"): np.dtype,
    ("_codecs", "encode"): _latin1_encode,
    ("builtins", "complex"): complex,
    ("__builtin__", "complex"): complex,
    **{(f"numpy.{core}.multiarray", name): fn for core in ("core", "_core") for name, fn in _ARRAY_GLOBALS.items()},
    **{(f"numpy.{core}.numeric", "_frombuffer"): _frombuffer for core in ("core", "_core")},
}
_LEAF_TYPES = (str, bytes, bytearray, int, float, complex, bool, type(None), np.generic, np.dtype)


class _RestrictedUnpickler(pickle.Unpickler):
    def __init__(self, file: Any, *, source: str) -> None:
        super().__init__(file, encoding="latin1")  # latin1: NumPy's advice for Python 2 array pickles
        self._source = source

    def find_class(self, module: str, name: str) -> Any:
        try:
            return ALLOWED_GLOBALS[(module, name)]
        except (KeyError, TypeError):
            raise _Refused(module, name) from None

    def persistent_load(self, pid: Any) -> Any:
        raise pickle.UnpicklingError(f"persistent id {pid!r} refused")


class _Refused(pickle.UnpicklingError):
    def __init__(self, module: str, name: str) -> None:
        super().__init__(f"{module}.{name}")
        self.module, self.name = module, name


def _check_tree(obj: Any, source: str, depth: int = 0) -> None:
    if depth > 100:
        raise FormatError(f"{source}: pickle nests deeper than 100 levels")
    if isinstance(obj, _LEAF_TYPES):
        return
    if type(obj) is np.ndarray:
        if obj.dtype.hasobject:
            for item in obj.reshape(-1).tolist():
                _check_tree(item, source, depth + 1)
        return
    if type(obj) in (list, tuple):
        for item in obj:
            _check_tree(item, source, depth + 1)
        return
    if type(obj) is dict:
        for key, value in obj.items():
            _check_tree(key, source, depth + 1)
            _check_tree(value, source, depth + 1)
        return
    raise FormatError(f"{source}: pickle holds a {type(obj).__module__}.{type(obj).__qualname__}, which is not "
                      "a numpy array, number, string, bytes, list, tuple or dict")


def safe_pickle_loads(data: bytes, *, source: str = "<bytes>") -> Any:
    """Unpickle ``data`` admitting only numpy arrays/scalars/dtypes, numbers, strings, bytes, lists, tuples, dicts.

    Args:
        data: the pickle bytes.
        source: how to name the data in error messages (a file path).

    Returns:
        The unpickled object.

    Raises:
        FormatError: the pickle names a global outside :data:`ALLOWED_GLOBALS` (the message names
            ``source`` and the refused ``module.name``; nothing was executed), or it is truncated
            or corrupt, or it holds any other type.
    """
    if not isinstance(data, (bytes, bytearray, memoryview)):
        raise FormatError(f"{source}: expected pickle bytes, got {type(data).__name__}")
    try:
        obj = _RestrictedUnpickler(io.BytesIO(bytes(data)), source=source).load()
    except _Refused as err:
        raise FormatError(
            f"{source}: refused to unpickle the global {err.module}.{err.name}: only numpy arrays, numbers, "
            "strings, bytes, lists, tuples and dicts are allowed (nothing was executed)"
        ) from None
    except RecursionError:
        raise FormatError(f"{source}: pickle nests too deeply") from None
    except Exception as err:  # noqa: BLE001 - any failure of a corrupt pickle is a format problem
        raise FormatError(f"{source}: not a readable data pickle ({type(err).__name__}: {err})") from None
    _check_tree(obj, source)
    return obj


def safe_pickle_load(path: PathLike) -> Any:
    """Read a pickle file with :func:`safe_pickle_loads` (the file is named in every error).

    Raises:
        UsageError: the file does not exist.
        FormatError: see :func:`safe_pickle_loads`.
    """
    p = require_file(path, what="pickle file")
    return safe_pickle_loads(Path(p).read_bytes(), source=str(p))
