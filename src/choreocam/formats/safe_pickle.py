"""A restricted unpickler for data pickles (AIST++ motions): numpy arrays and plain containers only.

Python's :mod:`pickle` runs whatever callable a file names, so a downloaded ``.pkl`` can execute a
command on load. This module loads pickles through a restricted unpickler whose ``find_class``
admits a short allowlist of globals — exactly those needed to rebuild numpy arrays, numpy scalars
and dtypes — and refuses every other global *before* it is looked up, so nothing it names is ever
imported or called. Everything else a data pickle holds (``dict``, ``list``, ``tuple``, ``str``,
``bytes``, ``int``, ``float``, ``bool``, ``None``) is built by pickle opcodes that call no global.
Admitted:

* ``numpy.ndarray`` (only as the type handed to ``_reconstruct``; it is never called),
  ``numpy.dtype`` (always building a new dtype, never a shared one) and the array/scalar
  reconstructors ``numpy[._]core.multiarray._reconstruct``, ``numpy[._]core.multiarray.scalar`` and
  ``numpy[._]core.numeric._frombuffer`` (the module is ``numpy.core`` in pickles written by NumPy 1
  and ``numpy._core`` in NumPy 2; both names map to this NumPy's functions, and the deprecated
  ``numpy.core`` alias is never imported);
* ``_codecs.encode`` restricted to the ``latin1`` codec (protocol 0–2 pickles store bytes that
  way), and ``builtins.complex``.

Names are matched exactly as (module, qualified name) pairs: dotted attribute paths, subclasses of
the admitted types defined elsewhere, and any other module are refused. Persistent ids are
refused. The opcodes that call or mutate something (``REDUCE``, ``NEWOBJ``, ``INST``/``OBJ``,
``BUILD``) only act on the admitted callables, on new arrays and on new dtypes.

The work is bounded by the input (a few bytes must not cost gigabytes or hours):

* **allocation**: every array and scalar the reconstructors build is charged against a budget of
  :data:`ALLOC_BYTES_PER_INPUT_BYTE` times the pickle's length plus :data:`ALLOC_SLACK_BYTES`
  *before* it is allocated; an array state must hold exactly the data its shape needs (an array's
  bytes are in the file, so a real pickle never comes close). Length fields are checked against
  what the file holds before anything is allocated for them.
* **the result** is walked once per distinct object (shared references are memoised by ``id``, so
  a DAG of ``n`` lists costs ``n`` steps, not ``2**n``) and must consist of the admitted types only
  (an object-dtype array's elements included), nest at most :data:`MAX_DEPTH` levels, hold no
  reference cycle, and visit at most :data:`NODES_PER_INPUT_BYTE` times the pickle's length plus
  :data:`NODE_SLACK` references.

Errors are :class:`~choreocam.core.errors.FormatError` naming the file and, for a refusal, the
global or the limit that was refused.
"""

from __future__ import annotations

import contextvars
import io
import math
import pickle
from pathlib import Path
from typing import Any

import numpy as np

from choreocam.core.errors import FormatError
from choreocam.core.paths import PathLike, require_file

__all__ = [
    "ALLOC_BYTES_PER_INPUT_BYTE",
    "ALLOC_SLACK_BYTES",
    "ALLOWED_GLOBALS",
    "MAX_DEPTH",
    "NODES_PER_INPUT_BYTE",
    "NODE_SLACK",
    "safe_pickle_load",
    "safe_pickle_loads",
]

#: The reconstructors may allocate this many bytes per byte of pickle ...
ALLOC_BYTES_PER_INPUT_BYTE = 8
#: ... plus this many (a small pickle may still build a few MiB of zeros).
ALLOC_SLACK_BYTES = 8 << 20
#: Deepest nesting of containers in a loaded pickle.
MAX_DEPTH = 100
#: References the result walk may visit per byte of pickle (each costs at least one opcode byte) ...
NODES_PER_INPUT_BYTE = 2
#: ... plus this many.
NODE_SLACK = 1 << 20
_MAX_DIMS = 64  # NumPy's own limit

_multiarray = np._core.multiarray if hasattr(np, "_core") else np.core.multiarray  # type: ignore[attr-defined]
_numeric = np._core.numeric if hasattr(np, "_core") else np.core.numeric  # type: ignore[attr-defined]


class _Refused(pickle.UnpicklingError):
    def __init__(self, module: str, name: str) -> None:
        super().__init__(f"{module}.{name}")
        self.module, self.name = module, name


class _OverLimit(pickle.UnpicklingError):
    """The pickle asks for more than its size allows (allocation budget)."""


class _Budget:
    def __init__(self, input_bytes: int) -> None:
        self.input_bytes = input_bytes
        self.total = ALLOC_BYTES_PER_INPUT_BYTE * input_bytes + ALLOC_SLACK_BYTES
        self.left = self.total

    def charge(self, cost: int, what: str) -> None:
        if cost > self.left:
            raise _OverLimit(
                f"{what} needs {cost} bytes, more than a {self.input_bytes}-byte pickle may build "
                f"({self.total} bytes in all, {self.left} left)"
            )
        self.left -= cost


#: The budget of the load in progress (a context variable, so concurrent loads do not share one).
_BUDGET: contextvars.ContextVar[_Budget | None] = contextvars.ContextVar("safe_pickle_budget", default=None)


def _charge(cost: int, what: str) -> None:
    budget = _BUDGET.get()
    if budget is None:  # called outside a load: nothing to bound against, so build nothing large
        budget = _Budget(0)
    budget.charge(cost, what)


def _shape_of(shape: Any) -> tuple[int, ...]:
    dims = (shape,) if type(shape) is int else shape
    if type(dims) not in (tuple, list) or len(dims) > _MAX_DIMS or any(type(d) is not int or d < 0 for d in dims):
        raise pickle.UnpicklingError(f"array shape must be up to {_MAX_DIMS} non-negative ints, got {shape!r:.80}")
    return tuple(dims)


def _charge_array(shape: tuple[int, ...], dtype: np.dtype) -> int:
    """Charge an array of ``shape`` and ``dtype`` (its bytes, at least one per element); returns the count."""
    count = math.prod(shape)
    _charge(max(count * dtype.itemsize, count), f"an array of shape {shape!r:.80} and dtype {dtype}")
    return count


def _as_dtype(dtype: Any) -> np.dtype:
    if isinstance(dtype, np.dtype):
        return dtype
    if type(dtype) not in (str, bytes):
        raise pickle.UnpicklingError(f"expected a numpy dtype, got {type(dtype).__name__}")
    return np.dtype(dtype)


def _check_object_dtype(dtype: np.dtype) -> None:
    if dtype.hasobject and dtype != np.dtype(object):
        raise pickle.UnpicklingError(f"object arrays are admitted only with the plain object dtype, got {dtype}")


def _latin1_encode(obj: Any, encoding: str = "utf-8", errors: str = "strict") -> bytes:
    """``_codecs.encode`` for the one use data pickles make of it: ``str`` → ``bytes`` in latin-1."""
    if (not isinstance(obj, str) or not isinstance(encoding, str)
            or encoding.lower().replace("-", "").replace("_", "") not in ("latin1", "iso88591")):
        raise pickle.UnpicklingError(f"_codecs.encode is admitted only for str in latin1, got encoding {encoding!r}")
    return obj.encode("latin1", "strict")


def _dtype(obj: Any, align: Any = False, copy: Any = True) -> np.dtype:
    """``numpy.dtype`` as pickles call it, always making a new dtype (its ``BUILD`` must not alter a shared one)."""
    if type(obj) not in (str, bytes):
        raise pickle.UnpicklingError(f"numpy.dtype is admitted only for a type code, got {type(obj).__name__}")
    return np.dtype(obj, bool(align), True)


def _frombuffer(buf: Any, dtype: Any, shape: Any, order: Any, axis_order: Any = None) -> np.ndarray:
    if not isinstance(dtype, np.dtype) or dtype.hasobject:
        raise pickle.UnpicklingError("_frombuffer is admitted only for plain (non-object) dtypes")
    dims = _shape_of(shape)
    if order not in ("C", "F", "K") or (axis_order is not None and sorted(_shape_of(axis_order)) != [
            *range(len(dims))]):
        raise pickle.UnpicklingError(f"_frombuffer: bad order {order!r:.20} or axis order {axis_order!r:.80}")
    _charge_array(dims, dtype)
    return _numeric._frombuffer(buf, dtype, dims, order, axis_order)


def _reconstruct(subtype: Any, shape: Any, dtype: Any) -> np.ndarray:
    if subtype is not np.ndarray:
        raise pickle.UnpicklingError(f"array reconstruction is admitted only for numpy.ndarray, got {subtype!r:.80}")
    dims, dt = _shape_of(shape), _as_dtype(dtype)
    _check_object_dtype(dt)
    _charge_array(dims, dt)
    return _multiarray._reconstruct(np.ndarray, dims, dt)


def _scalar(dtype: Any, *args: Any) -> Any:
    if not isinstance(dtype, np.dtype) or dtype.hasobject:
        raise pickle.UnpicklingError("numpy scalars are admitted only for plain (non-object) dtypes")
    if len(args) > 1 or (args and type(args[0]) not in (bytes, str)):
        raise pickle.UnpicklingError("numpy scalars are admitted only from their bytes")
    _charge(max(dtype.itemsize, 1), f"a numpy scalar of dtype {dtype}")
    return _multiarray.scalar(dtype, *args)


_ARRAY_GLOBALS: dict[str, Any] = {"_reconstruct": _reconstruct, "scalar": _scalar}
#: Every (module, name) a data pickle may reference, mapped to what it loads as.
ALLOWED_GLOBALS: dict[tuple[str, str], Any] = {
    ("numpy", "ndarray"): np.ndarray,
    ("numpy", "dtype"): _dtype,
    ("_codecs", "encode"): _latin1_encode,
    ("builtins", "complex"): complex,
    ("__builtin__", "complex"): complex,
    **{(f"numpy.{core}.multiarray", name): fn for core in ("core", "_core") for name, fn in _ARRAY_GLOBALS.items()},
    **{(f"numpy.{core}.numeric", "_frombuffer"): _frombuffer for core in ("core", "_core")},
}
#: What REDUCE, INST and OBJ may call (``numpy.ndarray`` is only ever an argument of ``_reconstruct``).
_CALLABLE = (_dtype, _latin1_encode, complex, _reconstruct, _scalar, _frombuffer)
_LEAF_TYPES = (str, bytes, bytearray, int, float, complex, bool, type(None), np.generic, np.dtype)


def _admitted_callable(func: Any) -> bool:
    return any(func is c for c in _CALLABLE)


def _what(obj: Any) -> str:
    return f"{type(obj).__module__}.{type(obj).__qualname__}"


def _array_state(inst: np.ndarray, state: Any) -> None:
    """Check an ndarray ``__setstate__`` argument and charge the array it builds."""
    if type(state) is not tuple or len(state) not in (4, 5):
        raise pickle.UnpicklingError("an array state must be a tuple (version, shape, dtype, fortran, data)")
    if len(state) == 5 and (type(state[0]) is not int or state[0] != 1):
        raise pickle.UnpicklingError(f"array state version {state[0]!r:.20} is not 1")
    shape, dtype, fortran, data = state[-4:]
    dims = _shape_of(shape)
    if not isinstance(dtype, np.dtype) or type(fortran) not in (bool, int):
        raise pickle.UnpicklingError("an array state must name a numpy dtype and a fortran flag")
    _check_object_dtype(dtype)
    count = _charge_array(dims, dtype)
    if dtype.hasobject:
        if type(data) is not list or len(data) != count:
            raise pickle.UnpicklingError(f"an object array of shape {dims} needs a list of {count} items")
    elif type(data) not in (bytes, bytearray, str) or len(data) != count * dtype.itemsize:
        raise pickle.UnpicklingError(
            f"an array of shape {dims} and dtype {dtype} needs {count * dtype.itemsize} data bytes"
        )


class _RestrictedUnpickler(pickle._Unpickler):  # the Python unpickler: its opcodes can be checked one by one
    dispatch = dict(pickle._Unpickler.dispatch)

    def __init__(self, data: bytes) -> None:
        super().__init__(io.BytesIO(data), encoding="latin1")  # latin1: NumPy's advice for Python 2 array pickles
        self._size = len(data)

    def find_class(self, module: str, name: str) -> Any:
        try:
            return ALLOWED_GLOBALS[(module, name)]
        except (KeyError, TypeError):
            raise _Refused(str(module), str(name)) from None

    def persistent_load(self, pid: Any) -> Any:
        raise pickle.UnpicklingError(f"persistent id {pid!r:.80} refused")

    def load_reduce(self) -> None:
        args = self.stack.pop()
        func = self.stack[-1]
        if not _admitted_callable(func) or type(args) is not tuple:
            raise pickle.UnpicklingError(f"REDUCE of a {_what(func)} refused")
        self.stack[-1] = func(*args)

    def load_newobj(self) -> None:
        args = self.stack.pop()
        cls = self.stack.pop()
        if cls is not complex or type(args) is not tuple:
            raise pickle.UnpicklingError(f"NEWOBJ of a {_what(cls)} refused")
        self.append(complex.__new__(complex, *args))

    def load_newobj_ex(self) -> None:
        raise pickle.UnpicklingError("NEWOBJ_EX refused")

    def _instantiate(self, klass: Any, args: list[Any]) -> None:  # INST and OBJ
        if not _admitted_callable(klass):
            raise pickle.UnpicklingError(f"instantiating a {_what(klass)} refused")
        self.append(klass(*args))

    def load_build(self) -> None:
        state = self.stack.pop()
        inst = self.stack[-1]
        if type(inst) is np.ndarray:
            _array_state(inst, state)
        elif not isinstance(inst, np.dtype) or type(state) is not tuple:
            raise pickle.UnpicklingError(f"setting the state of a {_what(inst)} refused")
        inst.__setstate__(state)

    def load_bytearray8(self) -> None:
        (n,) = self._unpack_u64()
        data = self.read(n) if n <= self._size else b""
        if len(data) != n:
            raise pickle.UnpicklingError(f"BYTEARRAY8 of {n} bytes runs past the end of the pickle")
        self.append(bytearray(data))

    def _unpack_u64(self) -> tuple[int]:
        raw = self.read(8)
        if len(raw) != 8:
            raise pickle.UnpicklingError("pickle truncated in a length field")
        return (int.from_bytes(raw, "little"),)

    dispatch[pickle.REDUCE[0]] = load_reduce
    dispatch[pickle.NEWOBJ[0]] = load_newobj
    dispatch[pickle.NEWOBJ_EX[0]] = load_newobj_ex
    dispatch[pickle.BUILD[0]] = load_build
    dispatch[pickle.BYTEARRAY8[0]] = load_bytearray8


class _Walk:
    """Checks the loaded object once per distinct container: types, depth, cycles, and the total work."""

    def __init__(self, source: str, max_nodes: int) -> None:
        self.source, self.max_nodes, self.nodes = source, max_nodes, 0
        self.heights: dict[int, int] = {}
        self.open: set[int] = set()

    def height(self, obj: Any, depth: int) -> int:
        """Levels of containers at and below ``obj`` (0 for a leaf); ``obj`` is reached at ``depth``."""
        self.nodes += 1
        if self.nodes > self.max_nodes:
            raise FormatError(f"{self.source}: pickle holds more than {self.max_nodes} references, more than "
                              "its size allows")
        if type(obj) is np.ndarray and not obj.dtype.hasobject:
            return 0
        if isinstance(obj, _LEAF_TYPES):
            return 0
        key = id(obj)
        h = self.heights.get(key)
        if h is None:
            if key in self.open:
                raise FormatError(f"{self.source}: pickle holds a reference cycle (a container inside itself)")
            if depth >= MAX_DEPTH:
                raise FormatError(f"{self.source}: pickle nests deeper than {MAX_DEPTH} levels")
            self.open.add(key)
            h = 1
            for child in self._children(obj):
                h = max(h, 1 + self.height(child, depth + 1))
            self.open.discard(key)
            self.heights[key] = h
        if depth + h > MAX_DEPTH:
            raise FormatError(f"{self.source}: pickle nests deeper than {MAX_DEPTH} levels")
        return h

    def _children(self, obj: Any) -> Any:
        if type(obj) in (list, tuple):
            return obj
        if type(obj) is dict:
            return (x for item in obj.items() for x in item)
        if type(obj) is np.ndarray:  # an object array
            return obj.flat
        raise FormatError(f"{self.source}: pickle holds a {_what(obj)}, which is not a numpy array, number, "
                          "string, bytes, list, tuple or dict")


def safe_pickle_loads(data: bytes, *, source: str = "<bytes>") -> Any:
    """Unpickle ``data`` admitting only numpy arrays/scalars/dtypes, numbers, strings, bytes, lists, tuples, dicts.

    The work is bounded by ``len(data)`` (see the module documentation): what would exceed the
    bounds is refused before it is allocated or walked.

    Args:
        data: the pickle bytes.
        source: how to name the data in error messages (a file path).

    Returns:
        The unpickled object.

    Raises:
        FormatError: the pickle names a global outside :data:`ALLOWED_GLOBALS` (the message names
            ``source`` and the refused ``module.name``; nothing was executed), asks for more memory,
            nesting or references than its size allows, or it is truncated or corrupt, or it holds
            any other type.
    """
    if not isinstance(data, (bytes, bytearray, memoryview)):
        raise FormatError(f"{source}: expected pickle bytes, got {type(data).__name__}")
    raw = bytes(data)
    token = _BUDGET.set(_Budget(len(raw)))
    try:
        obj = _RestrictedUnpickler(raw).load()
    except _Refused as err:
        raise FormatError(
            f"{source}: refused to unpickle the global {err.module:.200}.{err.name:.200}: only numpy arrays, "
            "numbers, strings, bytes, lists, tuples and dicts are allowed (nothing was executed)"
        ) from None
    except _OverLimit as err:
        raise FormatError(f"{source}: refused to unpickle: {err}") from None
    except MemoryError:
        raise FormatError(f"{source}: not a readable data pickle (out of memory while loading it)") from None
    except RecursionError:
        raise FormatError(f"{source}: pickle nests too deeply") from None
    except Exception as err:  # noqa: BLE001 - any failure of a corrupt pickle is a format problem
        message = " ".join(str(err).split())[:200]
        raise FormatError(f"{source}: not a readable data pickle ({type(err).__name__}: {message})") from None
    finally:
        _BUDGET.reset(token)
    _Walk(source, NODES_PER_INPUT_BYTE * len(raw) + NODE_SLACK).height(obj, 0)
    return obj


def safe_pickle_load(path: PathLike) -> Any:
    """Read a pickle file with :func:`safe_pickle_loads` (the file is named in every error).

    Raises:
        UsageError: the file does not exist.
        FormatError: see :func:`safe_pickle_loads`.
    """
    p = require_file(path, what="pickle file")
    return safe_pickle_loads(Path(p).read_bytes(), source=str(p))
