from __future__ import annotations

import os
import pickle
import subprocess

import numpy as np
import pytest

from choreocam.core.errors import FormatError, UsageError
from choreocam.formats.safe_pickle import ALLOWED_GLOBALS, safe_pickle_load, safe_pickle_loads


class _RunsCommand:
    """Pickles as a call to os.system: unpickling it with the plain pickle module would run the command."""

    def __init__(self, command: str) -> None:
        self.command = command

    def __reduce__(self):
        return (os.system, (self.command,))


class _Popen:
    def __init__(self, argv: list[str]) -> None:
        self.argv = argv

    def __reduce__(self):
        return (subprocess.Popen, (self.argv,))


class MyArray(np.ndarray):
    """A subclass of an admitted type, defined outside numpy."""


class Plain:
    def __init__(self) -> None:
        self.x = 1


def _stack_global(module: str, name: str) -> bytes:
    """Protocol-4 opcodes pushing the global ``module.name`` (names may be dotted, as pickle allows)."""
    def text(s: str) -> bytes:
        return b"\x8c" + bytes([len(s)]) + s.encode()

    return b"\x80\x04" + text(module) + text(name) + b"\x93"


def _record() -> dict:
    rng = np.random.default_rng(0)
    return {
        "smpl_poses": rng.normal(size=(4, 72)),
        "smpl_trans": rng.normal(size=(4, 3)).astype(np.float32),
        "smpl_scaling": np.array([93.5]),
        "ints": np.arange(6, dtype=np.int16).reshape(2, 3),
        "flags": np.array([True, False]),
        "fortran": np.asfortranarray(rng.normal(size=(3, 2))),
        "structured": np.zeros(2, dtype=[("a", "<f4"), ("b", "<i8")]),
        "smpl_loss": 1.25,
        "scalar": np.float32(2.5),
        "complex": 1 + 2j,
        "nested": [1, (2, "three"), {"four": b"\x00\xff"}],
        "none": None,
    }


@pytest.mark.parametrize("protocol", range(pickle.HIGHEST_PROTOCOL + 1))
def test_round_trips_numpy_arrays_and_containers_in_every_protocol(protocol):
    rec = _record()
    out = safe_pickle_loads(pickle.dumps(rec, protocol=protocol))
    assert set(out) == set(rec)
    for key, value in rec.items():
        if isinstance(value, np.ndarray):
            assert type(out[key]) is np.ndarray and out[key].dtype == value.dtype
            np.testing.assert_array_equal(out[key], value)
        else:
            assert out[key] == value and type(out[key]) is type(value)


def test_an_object_array_of_plain_items_loads():
    arr = np.array([1, "a", (2.0,)], dtype=object)
    out = safe_pickle_loads(pickle.dumps(arr))
    assert out.dtype == object and out.tolist() == [1, "a", (2.0,)]


def test_command_in_reduce_is_refused_and_not_run(tmp_path):
    marker = tmp_path / "pwned"
    data = pickle.dumps({"smpl_poses": _RunsCommand(f"touch {marker}")})
    with pytest.raises(FormatError, match=r"evil\.pkl: refused to unpickle the global (posix|nt|os)\.system"):
        safe_pickle_loads(data, source="evil.pkl")
    assert not marker.exists()
    # the same bytes really would run the command with the plain unpickler: the test can fail
    pickle.loads(data)
    assert marker.exists()


def test_refusal_names_the_file_on_disk(tmp_path):
    marker = tmp_path / "pwned"
    path = tmp_path / "motion.pkl"
    path.write_bytes(pickle.dumps(_Popen(["touch", str(marker)])))
    with pytest.raises(FormatError, match=r"motion\.pkl: refused to unpickle the global subprocess\.Popen"):
        safe_pickle_load(path)
    assert not marker.exists()


@pytest.mark.parametrize(
    ("raw", "refused"),
    [
        (b"cbuiltins\neval\n(V__import__('os').system('true')\ntR.", "builtins.eval"),
        (b"c__builtin__\neval\n(V1\ntR.", "__builtin__.eval"),
        (b"cbuiltins\nexec\n(Vx=1\ntR.", "builtins.exec"),
        (b"cbuiltins\ngetattr\n(cbuiltins\nobject\nV__subclasses__\ntR.", "builtins.getattr"),
        (b"cbuiltins\n__import__\n(Vos\ntR.", "builtins.__import__"),
        (b"cos\nsystem\n(Vtrue\ntR.", "os.system"),
        (b"cnumpy\nload\n(Vx.npy\ntR.", "numpy.load"),
        (b"ccopyreg\n_reconstructor\n(cbuiltins\nobject\ntR.", "copyreg._reconstructor"),
        # a dotted name that walks from an admitted module to something else
        (_stack_global("numpy", "ndarray.__class__.mro") + b")R.", "numpy.ndarray.__class__.mro"),
        (_stack_global("numpy._core.multiarray", "_reconstruct.__globals__") + b".",
         "numpy._core.multiarray._reconstruct.__globals__"),
    ],
)
def test_other_globals_are_refused(raw, refused):
    with pytest.raises(FormatError, match=f"refused to unpickle the global {refused.replace('.', '[.]')}:"):
        safe_pickle_loads(raw, source="x.pkl")


def test_subclasses_and_plain_objects_are_refused():
    with pytest.raises(FormatError, match=r"refused to unpickle the global .*MyArray"):
        safe_pickle_loads(pickle.dumps(np.zeros(3).view(MyArray)))
    with pytest.raises(FormatError, match=r"refused to unpickle the global .*Plain"):
        safe_pickle_loads(pickle.dumps(Plain()))
    with pytest.raises(FormatError, match=r"numpy\.ma\.core\.MaskedArray|numpy\.ma\.core\._mareconstruct"):
        safe_pickle_loads(pickle.dumps(np.ma.masked_array([1.0, 2.0], mask=[0, 1])))
    with pytest.raises(FormatError, match=r"(builtins|__builtin__)\.set"):
        safe_pickle_loads(pickle.dumps({1, 2}, protocol=2))


def test_admitted_callables_refuse_misuse():
    # _codecs.encode only for latin-1 (protocol 0-2 bytes); rot13/zlib would be arbitrary codec calls
    with pytest.raises(FormatError, match="latin1"):
        safe_pickle_loads(b"c_codecs\nencode\n(Vabc\nVrot13\ntR.")
    # _reconstruct only for numpy.ndarray, even when handed an admitted type
    with pytest.raises(FormatError, match="numpy.ndarray"):
        safe_pickle_loads(b"cnumpy._core.multiarray\n_reconstruct\n(cnumpy\ndtype\n(I0\ntC\x01btR.")
    assert ("numpy", "ndarray") in ALLOWED_GLOBALS and ("builtins", "eval") not in ALLOWED_GLOBALS


def test_persistent_ids_are_refused():
    with pytest.raises(FormatError, match="persistent id"):
        safe_pickle_loads(b"\x80\x02X\x03\x00\x00\x00abcQ.")


def test_corrupt_and_wrong_inputs_raise_format_error(tmp_path):
    good = pickle.dumps(_record(), protocol=4)
    with pytest.raises(FormatError, match=r"cut\.pkl: not a readable data pickle"):
        safe_pickle_loads(good[: len(good) // 2], source="cut.pkl")
    with pytest.raises(FormatError, match="not a readable data pickle"):
        safe_pickle_loads(b"this is not a pickle")
    with pytest.raises(FormatError, match="expected pickle bytes"):
        safe_pickle_loads("text")  # type: ignore[arg-type]
    with pytest.raises(UsageError, match="does not exist"):
        safe_pickle_load(tmp_path / "missing.pkl")
