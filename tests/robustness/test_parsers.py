"""Hostile and careless inputs to the parsers (issue 19): bounded pickles, texture bombs, bad weights, messages.

Each test reproduces a defect first seen by feeding a crafted or wrong file to a reader: the work
must stay proportional to the input and every refusal must be one line naming the file.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import pickle
import signal
import struct
import subprocess
import sys
import time
import tracemalloc
import warnings
import zlib
from pathlib import Path

import numpy as np
import pytest

from choreocam.core.errors import ChoreocamError, FormatError
from choreocam.formats import safe_pickle
from choreocam.formats.safe_pickle import safe_pickle_load, safe_pickle_loads

_multiarray = np._core.multiarray


@contextlib.contextmanager
def _deadline(seconds: float):
    """Fail instead of hanging: SIGALRM raises in the test after ``seconds``."""
    def expire(*_):
        raise TimeoutError(f"still running after {seconds} s")

    old = signal.signal(signal.SIGALRM, expire)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)


class _Call:
    """Pickles as ``func(*args)`` (then ``__setstate__(state)`` when a state is given)."""

    def __init__(self, func, args, state=None) -> None:
        self.func, self.args, self.state = func, args, state

    def __reduce__(self):
        return (self.func, self.args) if self.state is None else (self.func, self.args, self.state)


def _raw_ops(obj) -> bytes:
    """Protocol-2 opcodes pushing ``obj`` (without the PROTO header and the STOP)."""
    return pickle.dumps(obj, protocol=2)[2:-1]


# -- 1. the restricted unpickler is bounded by its input -----------------------------------------------
def test_a_60_level_shared_reference_dag_loads_within_a_second(tmp_path):
    a: list = []
    for _ in range(60):
        a = [a, a]
    path = tmp_path / "dag.pkl"
    path.write_bytes(pickle.dumps(a, protocol=4))
    assert path.stat().st_size < 500  # 2**60 paths through a few hundred bytes
    with _deadline(10):
        t0 = time.perf_counter()
        out = safe_pickle_load(path)
        elapsed = time.perf_counter() - t0
    assert elapsed < 1.0
    assert out[0] is out[1]  # shared references stay shared


def test_a_dag_deeper_than_the_cap_is_refused_quickly():
    a: list = []
    for _ in range(150):
        a = [a, a]
    with _deadline(10), pytest.raises(FormatError, match=r"dag\.pkl: pickle nests deeper than 100 levels"):
        safe_pickle_loads(pickle.dumps(a, protocol=4), source="dag.pkl")


@pytest.mark.parametrize("depth", [101, 5000, 50_000])
def test_a_deep_nest_is_refused(depth):
    raw = b"\x80\x02" + b"]" * depth + b"a" * (depth - 1) + b"."  # EMPTY_LIST * depth, APPEND each into the last
    assert len(pickle.loads(raw)) == 1  # a real nest of lists
    with _deadline(10), pytest.raises(FormatError, match=r"nest\.pkl: pickle nests deeper than 100 levels"):
        safe_pickle_loads(raw, source="nest.pkl")


def test_a_reference_cycle_is_refused():
    a: list = []
    a.append(a)
    with _deadline(10), pytest.raises(FormatError, match=r"cycle\.pkl: pickle holds a reference cycle"):
        safe_pickle_loads(pickle.dumps(a), source="cycle.pkl")


def test_the_node_count_is_capped(monkeypatch):
    monkeypatch.setattr(safe_pickle, "NODES_PER_INPUT_BYTE", 0)
    monkeypatch.setattr(safe_pickle, "NODE_SLACK", 50)
    assert safe_pickle_loads(pickle.dumps(list(range(40)))) == list(range(40))
    with pytest.raises(FormatError, match=r"many\.pkl: pickle holds more than 50 references"):
        safe_pickle_loads(pickle.dumps(list(range(60))), source="many.pkl")


@pytest.mark.parametrize(
    ("call", "what"),
    [
        # 64 MiB of float64 from a ~100-byte pickle: the plain unpickler would allocate it
        (_Call(_multiarray._reconstruct, (np.ndarray, (8 << 20,), b"d")), "needs 67108864 bytes"),
        (_Call(_multiarray._reconstruct, (np.ndarray, (1 << 60,), b"b")), r"needs \d+ bytes"),
        (_Call(_multiarray._reconstruct, (np.ndarray, (1 << 27,), b"O")), "needs 1073741824 bytes"),
        # a scalar of a 100 MB void dtype would be a 100 MB zero-filled allocation
        (_Call(_multiarray.scalar, (np.dtype("V100000000"),)), "needs 100000000 bytes"),
        # a state with a huge shape
        (_Call(_multiarray._reconstruct, (np.ndarray, (0,), b"b"),
               (1, (1 << 40,), np.dtype("f8"), False, b"")), r"needs \d+ bytes"),
    ],
)
def test_huge_reconstructions_are_refused_before_allocating(call, what):
    data = pickle.dumps(call, protocol=4)
    assert len(data) < 300
    tracemalloc.start()
    try:
        with _deadline(10), pytest.raises(FormatError, match=rf"big\.pkl: refused to unpickle: .*{what}"):
            safe_pickle_loads(data, source="big.pkl")
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert peak < 4 << 20


def test_a_huge_bytearray_length_is_refused_without_allocating():
    raw = b"\x80\x05\x96" + (1 << 40).to_bytes(8, "little") + b"."
    tracemalloc.start()
    try:
        with pytest.raises(FormatError, match=r"x\.pkl: .*runs past the end of the pickle"):
            safe_pickle_loads(raw, source="x.pkl")
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert peak < 1 << 20


def test_the_array_constructor_itself_is_never_called():
    # numpy.ndarray is admitted as _reconstruct's argument; called directly it would allocate its shape
    for data in (pickle.dumps(_Call(np.ndarray, ((1 << 40,), "b")), protocol=2),
                 b"\x80\x02cnumpy\nndarray\n" + _raw_ops(((1 << 40,),)) + b"\x81."):  # NEWOBJ
        with pytest.raises(FormatError, match=r"refused"):
            safe_pickle_loads(data)


def test_an_object_array_state_must_hold_exactly_its_items():
    # numpy's __setstate__ reads past a short list: the process crashed (run in a child to contain it)
    data = pickle.dumps(_Call(_multiarray._reconstruct, (np.ndarray, (0,), b"b"),
                              (1, (5,), np.dtype(object), False, [1, 2])), protocol=2)
    code = ("import sys; from choreocam.formats.safe_pickle import safe_pickle_loads\n"
            "from choreocam.core.errors import FormatError\n"
            "try:\n    safe_pickle_loads(sys.stdin.buffer.read(), source='obj.pkl')\n"
            "except FormatError as e:\n    print(e)\n")
    done = subprocess.run([sys.executable, "-c", code], input=data, capture_output=True, timeout=60)
    assert done.returncode == 0, done.stderr.decode()[-500:]
    assert "obj.pkl: not a readable data pickle" in done.stdout.decode()
    assert "list of 5 items" in done.stdout.decode()


def test_build_cannot_alter_the_admitted_functions():
    before = safe_pickle._latin1_encode.__defaults__
    raw = b"\x80\x02c_codecs\nencode\n" + _raw_ops((None, {"__defaults__": ("rot13", "strict")})) + b"b."
    with pytest.raises(FormatError, match="setting the state of a builtins.function refused"):
        safe_pickle_loads(raw)
    assert safe_pickle._latin1_encode.__defaults__ == before


@pytest.mark.parametrize("protocol", range(pickle.HIGHEST_PROTOCOL + 1))
def test_aist_like_pickles_of_every_protocol_still_load(protocol, tmp_path):
    rng = np.random.default_rng(protocol)
    rec = {"smpl_poses": rng.normal(size=(600, 72)), "smpl_trans": rng.normal(size=(600, 3)).astype(np.float32),
           "smpl_scaling": np.array([93.7]), "smpl_loss": 0.5}
    path = tmp_path / "gBR_sBM_cAll_d04_mBR0_ch01.pkl"
    path.write_bytes(pickle.dumps(rec, protocol=protocol))
    out = safe_pickle_load(path)
    for key in ("smpl_poses", "smpl_trans", "smpl_scaling"):
        assert type(out[key]) is np.ndarray and out[key].dtype == rec[key].dtype
        np.testing.assert_array_equal(out[key], rec[key])
    assert out["smpl_loss"] == 0.5


# -- 2. texture decompression bombs -----------------------------------------------------------------
def _png_chunk(kind: bytes, body: bytes) -> bytes:
    return struct.pack(">I", len(body)) + kind + body + struct.pack(">I", zlib.crc32(kind + body))


def _png_header_only(path: Path, width: int, height: int) -> Path:
    """A 1-bit greyscale PNG declaring ``width`` x ``height`` whose pixel data is a stub (decoding it fails)."""
    ihdr = struct.pack(">IIBBBBB", width, height, 1, 0, 0, 0, 0)
    path.write_bytes(b"\x89PNG\r\n\x1a\n" + _png_chunk(b"IHDR", ihdr)
                     + _png_chunk(b"IDAT", zlib.compress(b"\x00" * 64)) + _png_chunk(b"IEND", b""))
    return path


def _model_with_texture(name: str):
    from choreocam.convert.mannequin import build_mannequin

    model = build_mannequin()
    model.textures = [name]
    mats = [dataclasses.replace(m) for m in model.materials]
    top = next(i for i, m in enumerate(mats) if m.name_en == "top")
    mats[top].texture = 0
    model.materials = mats
    return model, top


@pytest.mark.parametrize(("width", "height"), [(20000, 20000), (9000, 9000), (20000, 16)])
def test_a_texture_bomb_is_refused_from_its_header(tmp_path, width, height):
    from choreocam.render.assets import load_texture

    path = _png_header_only(tmp_path / "bomb.png", width, height)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # as under python -W error: no Pillow warning may escape
        with pytest.raises(FormatError, match=rf"bomb\.png: texture of {width}x{height} pixels is too large"):
            load_texture(path)


def test_a_model_beside_a_texture_bomb_renders_in_the_material_colour_with_one_warning(tmp_path):
    from choreocam.render.assets import MeshAsset
    from tests.render.helpers import base_colour

    _png_header_only(tmp_path / "big.png", 20000, 20000)
    model, top = _model_with_texture("big.png")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        asset = MeshAsset.from_model(model, texture_dir=tmp_path)
    assert len(caught) == 1, [str(w.message) for w in caught]
    message = str(caught[0].message)
    assert "\n" not in message and "big.png" in message and "20000x20000 pixels" in message
    drawn = {m.name: m for m in asset.materials}[model.materials[top].name]
    assert drawn.texture is None
    np.testing.assert_allclose(drawn.colour[:3], base_colour(model.materials[top]), atol=1e-6)  # the flat colour


def test_the_model_still_renders_beside_a_texture_bomb(gl, tmp_path):
    from choreocam.convert.mmd_playback import bake_motion
    from choreocam.formats.vmd import VmdMotion
    from choreocam.render.assets import MeshAsset, skin_matrices
    from choreocam.render.gl import Renderer
    from choreocam.render.views import ViewSpec, look_at_pose, perspective, view_matrix
    from tests.render.helpers import base_colour, matches, patch, pixel_of

    _png_header_only(tmp_path / "big.png", 20000, 20000)
    model, top = _model_with_texture("big.png")
    with pytest.warns(UserWarning, match=r"big\.png \(20000x20000 pixels"):
        asset = MeshAsset.from_model(model, texture_dir=tmp_path)
    baked = bake_motion(model, VmdMotion.new(), n_frames=1)
    index = {n: i for i, n in enumerate(baked.bone_names)}
    pose = look_at_pose(np.array([0.0, 11.0, 45.0]), np.array([0.0, 10.0, 0.0]))
    with Renderer(320, 180, asset) as r:
        frame = r.render(skin_matrices(baked.world[0], asset.rest),
                         [ViewSpec(view=view_matrix(pose), projection=perspective(30.0, 320 / 180))]).copy()
    chest = (baked.positions[0][index["上半身2"]] + baked.positions[0][index["首"]]) / 2
    assert matches(patch(frame, pixel_of(chest, pose, 30.0, 320, 180)), base_colour(model.materials[top]))


# -- 3. bad local weights for genre train --pretrained ------------------------------------------------
@pytest.fixture(scope="module")
def tiny_ast():
    pytest.importorskip("transformers")
    from choreocam.models.genre_classifier import genre_classifier_preset

    return genre_classifier_preset("tiny", backbone="ast")


def _weights_dir(root: Path, name: str, cfg, weights: dict[str, bytes] | None = None) -> Path:
    d = root / name
    d.mkdir()
    cfg.ast_config().to_json_file(str(d / "config.json"))
    for file, data in (weights or {}).items():
        (d / file).write_bytes(data)
    return d


def _bad_weight_dirs(root: Path, cfg) -> dict[str, tuple[Path, str]]:
    import torch
    from safetensors.torch import save

    st = save({"embeddings.cls_token": torch.zeros(1, 1, cfg.hidden_size)})
    torch.save({"a": torch.zeros(64)}, root / "x.bin")
    pt = (root / "x.bin").read_bytes()
    out: dict[str, tuple[Path, str]] = {}
    empty = root / "empty"
    empty.mkdir()
    out["empty"] = (empty, "not a saved AST: no config.json; expected a folder written by save_pretrained")
    garbage = root / "garbage_config"
    garbage.mkdir()
    (garbage / "config.json").write_text("{not json")
    out["garbage_config"] = (garbage, r"not a saved AST: config\.json is not readable JSON")
    listed = root / "list_config"
    listed.mkdir()
    (listed / "config.json").write_text("[1, 2]")
    out["list_config"] = (listed, r"not a saved AST: config\.json holds a list, expected a JSON object")
    other = root / "other_model"
    other.mkdir()
    (other / "config.json").write_text(json.dumps({"model_type": "bert"}))
    out["other_model"] = (other, "model_type is 'bert', not an Audio Spectrogram Transformer")
    out["no_weights"] = (_weights_dir(root, "no_weights", cfg),
                         r"cannot load AST weights: no model\.safetensors or pytorch_model\.bin")
    out["garbage_safetensors"] = (_weights_dir(root, "garbage_safetensors", cfg, {"model.safetensors": b"junk" * 9}),
                                  r"cannot load AST weights: model\.safetensors is not a safetensors file")
    out["truncated_safetensors"] = (_weights_dir(root, "truncated_safetensors", cfg,
                                                 {"model.safetensors": st[: len(st) - 10]}),
                                    r"cannot load AST weights: model\.safetensors is truncated")
    out["garbage_bin"] = (_weights_dir(root, "garbage_bin", cfg, {"pytorch_model.bin": b"junk" * 9}),
                          r"cannot load AST weights: pytorch_model\.bin is not a PyTorch checkpoint")
    out["truncated_bin"] = (_weights_dir(root, "truncated_bin", cfg, {"pytorch_model.bin": pt[: len(pt) // 2]}),
                            r"cannot load AST weights: pytorch_model\.bin is not a PyTorch checkpoint")
    out["wrong_tensors"] = (_weights_dir(root, "wrong_tensors", cfg, {"model.safetensors": st}),
                            "AST weights are incomplete")
    return out


def test_bad_pretrained_weights_are_one_line_errors_naming_the_folder(tiny_ast, tmp_path):
    from choreocam.models.genre_classifier import build_genre_classifier

    for name, (folder, expected) in _bad_weight_dirs(tmp_path, tiny_ast).items():
        with pytest.raises(ChoreocamError, match=expected) as info:
            build_genre_classifier(tiny_ast, pretrained_dir=folder)
        message = str(info.value)
        assert str(folder) in message and "\n" not in message and len(message) < 400, (name, message)


def test_good_pretrained_weights_still_load(tiny_ast, tmp_path):
    import torch
    from transformers import ASTModel

    from choreocam.models.genre_classifier import build_genre_classifier, check_pretrained_dir

    ast = ASTModel(tiny_ast.ast_config())
    ast.save_pretrained(tmp_path / "st")
    check_pretrained_dir(tiny_ast, tmp_path / "st")
    model = build_genre_classifier(tiny_ast, pretrained_dir=tmp_path / "st")
    torch.testing.assert_close(model.backbone.state_dict()["embeddings.cls_token"], ast.embeddings.cls_token.data)
    (tmp_path / "bin").mkdir()
    ast.config.to_json_file(str(tmp_path / "bin" / "config.json"))
    torch.save(ast.state_dict(), tmp_path / "bin" / "pytorch_model.bin")
    check_pretrained_dir(tiny_ast, tmp_path / "bin")  # a torch.save zip passes the check


def test_genre_train_refuses_bad_weights_before_decoding_any_song(tiny_ast, tmp_path, capsys):
    from choreocam.cli.main import main

    data = tmp_path / "data"
    (data / "pop").mkdir(parents=True)
    (data / "pop" / "song.wav").write_bytes(b"RIFF garbage, decoding it would fail with another message")
    bad = _weights_dir(tmp_path, "weights", tiny_ast, {"model.safetensors": b"\x00" * 40})
    run = tmp_path / "run"
    assert main(["genre", "train", str(data), "-o", str(run), "--preset", "tiny", "--epochs", "1",
                 "--accelerator", "cpu", "--pretrained", str(bad)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and str(bad) in err and "song.wav" not in err
    assert not run.exists()


# -- 4. signature messages --------------------------------------------------------------------------
_BVH = b"HIERARCHY\nROOT Hips\n{\n\tOFFSET 0 0 0\n\tCHANNELS 3 Xposition Yposition Zposition\n}\nMOTION\nFrames: 0\n"


def test_an_empty_model_file_says_so_in_a_sentence(tmp_path):
    from choreocam.formats.model import read_model

    path = tmp_path / "m.pmx"
    path.write_bytes(b"")
    with pytest.raises(FormatError) as info:
        read_model(path)
    expected = f"{path}: the file is empty, expected a PMD or PMX model (starting with b'Pmd' or b'PMX ')"
    assert str(info.value) == expected


def test_a_bvh_read_as_vmd_says_what_it_looks_like_without_dumping_bytes(tmp_path):
    from choreocam.formats.vmd import read_vmd

    path = tmp_path / "dance.vmd"
    path.write_bytes(_BVH)
    with pytest.raises(FormatError) as info:
        read_vmd(path)
    message = str(info.value)
    assert message.startswith(f"{path}: header at byte 0: signature b'HIERARCHY' is not a VMD signature")
    assert message.endswith("; the file looks like a BVH file")
    assert "OFFSET" not in message and "\\n" not in message and "\\t" not in message and message.isprintable()


@pytest.mark.parametrize(
    ("data", "looks"),
    [
        (_BVH, "a BVH file"),
        (b"\x89PNG\r\n\x1a\n" + bytes(64), "a PNG image"),
        (b"RIFF\x24\x00\x00\x00WAVEfmt " + bytes(40), "a WAV file"),
        (b'{"format": "choreocam-vmd-json", "bones": []}', "a JSON file"),
        (b"Pmd" + bytes(60), "a PMD model"),
        (bytes(range(256)), None),
    ],
)
def test_signature_errors_are_short_and_printable(data, looks):
    from choreocam.formats.model import parse_model
    from choreocam.formats.vmd import parse_vmd

    parsers = [parse_vmd] + ([] if looks in ("a PMD model",) else [parse_model])
    for parse in parsers:
        with pytest.raises(FormatError) as info:
            parse(data, path="in.bin")
        message = str(info.value)
        assert message.isprintable() and len(message) < 260, message
        if looks is None:
            assert "looks like" not in message
        else:
            assert message.endswith(f"the file looks like {looks}"), message


def test_a_short_non_vmd_file_is_named_for_what_it_is_not_for_its_length():
    from choreocam.formats.vmd import parse_vmd

    with pytest.raises(FormatError, match=r"x\.vmd: header at byte 0: signature b'HIERARCHY' is not a VMD signature"):
        parse_vmd(b"HIERARCHY\n", path="x.vmd")
    with pytest.raises(FormatError, match=r"signature needs 30 bytes"):  # a cut VMD is still reported as cut
        parse_vmd(b"Vocaloid Motion Da", path="x.vmd")


# -- 5. camera metrics are importable from choreocam.evaluation ---------------------------------------
_CAMERA_METRICS = ("camera_visibility", "camera_kinetic_features", "camera_shot_features", "dancer_missing_rate",
                   "limbs_capture_difference")


def test_camera_metrics_are_re_exported_by_the_evaluation_package():
    import choreocam.evaluation as evaluation
    from choreocam.evaluation import (  # noqa: F401 - the import is the test
        camera_features,
        camera_kinetic_features,
        camera_shot_features,
        camera_visibility,
        dancer_missing_rate,
        limbs_capture_difference,
    )

    for name in _CAMERA_METRICS:
        assert name in evaluation.__all__ and name in dir(evaluation)
        assert getattr(evaluation, name) is getattr(camera_features, name)
