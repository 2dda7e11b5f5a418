"""Known answers for the DCM build's steps (alignment, cutter, camera-centric maths, split files)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from choreocam.core.errors import FormatError, UsageError
from choreocam.data.dcm_build import (
    DcmSplits,
    PieceName,
    align_length,
    build_dcm,
    camera_centric_arrays,
    random_long2short,
    read_dcm_splits,
    write_dcm_splits,
)


def test_piece_names():
    p = PieceName.parse("C_66_6")
    assert (p.category, p.seq, p.piece) == ("C", 66, 6) and str(p) == "C_66_6"
    assert (p.audio_file, p.camera_file, p.motion_file, p.mask_file) == ("a66_6_C.wav", "c66_6.json",
                                                                         "m66_6_gt.json", "bm66_6.json")
    u = PieceName.parse("K_28")
    assert u.piece is None and u.audio_file == "a28_K.wav" and u.camera_file == "c28.json"
    with pytest.raises(FormatError, match="'c_1' is not a DCM piece name"):
        PieceName.parse("c_1")


def test_alignment_rule():
    # audio 10 s at 44.1 kHz = 300 frames, motion 320 frames, camera keys 0, 120, 299, 310: K = 299 → L = 300
    assert align_length(441000, 44100, 320, np.array([310, 0, 120, 299])) == 300
    # motion shorter: L = min = 250, largest key < 250 is 120 → 121
    assert align_length(441000, 44100, 250, np.array([0, 120, 299])) == 121
    with pytest.raises(FormatError, match="no camera key before frame 5"):
        align_length(441000, 44100, 5, np.array([10, 20]))


def test_random_cutter_pieces_between_keys():
    keys = np.arange(0, 4000, 37)
    pieces = random_long2short(keys, np.random.default_rng(0))
    assert pieces[0][0] == 0 and pieces[-1][1] == keys[-1]
    for (_a, b), (c, _) in zip(pieces[:-1], pieces[1:], strict=True):
        assert b == c  # consecutive pieces share their boundary key
    for a, b in pieces:
        assert b in keys and 510 <= b - a <= 1050
    assert random_long2short([0, 500, 1000], np.random.default_rng(0)) == []  # ≤ 35 s: uncut


def test_camera_centric_known_answer():
    # rx = 0, ry = 90°, rz = 0, d = −10, interest (1, 2, 3) LH
    out = camera_centric_arrays(np.array([-10.0]), np.array([[1.0, 2.0, 3.0]]), np.array([[0.0, np.pi / 2, 0.0]]),
                                np.array([30.0]))
    assert np.allclose(out["camera_x"], [[0, 0, -1]], atol=1e-12)
    assert np.allclose(out["camera_z"], [[-1, 0, 0]], atol=1e-12)
    assert np.allclose(out["camera_eye"], [[1 + 10, 2, -3]], atol=1e-12)  # R·(0, 0, |d|) + (px, py, −pz)
    # the spec's explicit formula with roll and pitch (Saba order)
    a, b, c = 0.3, -0.4, 0.5  # ry, rx, rz
    o = camera_centric_arrays(np.array([0.0]), np.zeros((1, 3)), np.array([[b, a, c]]), np.array([30.0]))
    x = [np.cos(a) * np.cos(c), -np.sin(c), -np.sin(a) * np.cos(c)]
    rez = [-np.cos(a) * np.sin(c) * np.sin(b) + np.sin(a) * np.cos(b), -np.cos(c) * np.sin(b),
           np.sin(a) * np.sin(c) * np.sin(b) + np.cos(a) * np.cos(b)]
    assert np.allclose(o["camera_x"][0], x) and np.allclose(o["camera_z"][0], -np.asarray(rez))


def _splits():
    return DcmSplits(music_categories={"Chinese": [0], "Korean": [1]}, long2short={0: [(0, 600), (600, 1200)], 1: []},
                     lists={"Train": ["C_0_0", "K_1"], "Validation": [], "Test": ["C_0_1"]})


def test_split_files_round_trip_and_errors(tmp_path):
    write_dcm_splits(_splits(), tmp_path)
    back = read_dcm_splits(tmp_path)
    assert back.long2short == _splits().long2short and back.lists == _splits().lists
    assert back.category_of() == {0: "C", 1: "K"}
    assert [str(p) for p in back.piece_names(0)] == ["C_0_0", "C_0_1"]
    (tmp_path / "long2short.json").write_text("{broken")
    with pytest.raises(FormatError, match="long2short.json: not valid JSON"):
        read_dcm_splits(tmp_path)
    (tmp_path / "long2short.json").write_text(json.dumps({"0": [[5, 2]]}))
    with pytest.raises(FormatError, match=r"long2short.json: sequence 0: piece \[5, 2\]"):
        read_dcm_splits(tmp_path)
    (tmp_path / "test.json").unlink()
    (tmp_path / "long2short.json").write_text("{}")
    with pytest.raises(FormatError, match="test.json: file is missing"):
        read_dcm_splits(tmp_path)


def test_build_refuses_bad_folders(tmp_path):
    write_dcm_splits(_splits(), tmp_path / "split")
    with pytest.raises(UsageError, match="raw DCM folder does not exist"):
        build_dcm(tmp_path / "nope", model=tmp_path / "m.pmx", splits_dir=tmp_path / "split", out_dir=tmp_path / "o")
    (tmp_path / "raw").mkdir()
    with pytest.raises(UsageError, match="no amc"):
        build_dcm(tmp_path / "raw", model=tmp_path / "m.pmx", splits_dir=tmp_path / "split", out_dir=tmp_path / "o")
