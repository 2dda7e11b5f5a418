"""Own (dance, camera, song) pieces → DCM raw layout + splits: layout, audio offsets, no-music flag, bad inputs."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from choreocam.audio.io import load_audio
from choreocam.core.errors import ChoreocamError, FormatError, UsageError
from choreocam.data.dcm_build import read_dcm_splits
from choreocam.pipelines.dcm_assemble import (
    PieceSpec,
    assemble_dcm_raw,
    assemble_files,
    piece_from_folder,
    read_piece_spec,
    retime_audio,
)
from tests.conftest import SAMPLES
from tests.fixtures.render_builders import dance_vmd, front_camera, song

FRAMES = 180  # > one 150-frame DCM window


def _burst_time(path: Path) -> tuple[float, float]:
    """(time of the loud burst in s, duration in s) of a wav written by the assembler."""
    y, sr = load_audio(path, sr=None)
    return float(np.argmax(np.abs(y) > 0.3) / sr), len(y) / sr


@pytest.fixture
def inputs(tmp_path: Path) -> dict[str, Path]:
    d = tmp_path / "in"
    d.mkdir()
    return {"dance_a": dance_vmd(d / "a.vmd", frames=FRAMES), "dance_b": dance_vmd(d / "b.vmd", frames=FRAMES),
            "camera": front_camera(d / "camera.vmd", frames=FRAMES),
            "song": song(d / "song.wav", seconds=8.0, burst_at=0.5)}


def _pieces(inputs: dict[str, Path], offset: float = 30) -> list[PieceSpec]:
    return [PieceSpec("duo", inputs["camera"], (inputs["dance_a"], inputs["dance_b"]), music=inputs["song"],
                      music_offset=offset, category="Japanese"),
            PieceSpec("quiet", inputs["camera"], (inputs["dance_a"],))]


def test_layout_splits_folds_and_manifest(inputs, tmp_path):
    rep = assemble_dcm_raw(_pieces(inputs), tmp_path / "out")
    raw = tmp_path / "out" / "raw"
    assert sorted(p.name for p in raw.iterdir()) == ["amc0", "amc1", "amc2"]  # two dancers + one
    for i in range(3):
        assert {p.name for p in (raw / f"amc{i}").iterdir()} == {f"a{i}.wav", f"c{i}.vmd", f"m{i}.vmd"}
    assert (raw / "amc0" / "c0.vmd").read_bytes() == inputs["camera"].read_bytes()  # byte for byte
    assert (raw / "amc1" / "m1.vmd").read_bytes() == inputs["dance_b"].read_bytes()
    every = read_dcm_splits(rep.splits_dir)
    assert every.lists["Train"] == ["J_0", "J_1", "U_2"] and every.lists["Test"] == []
    assert every.no_music == [2] and every.long2short == {0: [], 1: [], 2: []}
    duo = read_dcm_splits(rep.folds["duo"])  # leave one out: both dancers of a piece held out together
    assert duo.lists["Test"] == ["J_0", "J_1"] and duo.lists["Train"] == ["U_2"]
    assert read_dcm_splits(rep.folds["quiet"]).lists["Test"] == ["U_2"]
    rows = json.loads((tmp_path / "out" / "pieces.json").read_text())["sequences"]
    assert [(r["piece"], r["dancer"], r["has_music"], r["group"]) for r in rows] == [
        ("duo", 0, True, "duo"), ("duo", 1, True, "duo"), ("quiet", 0, False, "quiet")]
    # the silent placeholder covers the dance and camera, so the build's alignment keeps every frame
    y, sr = load_audio(raw / "amc2" / "a2.wav", sr=None)
    assert np.all(y == 0) and len(y) / sr * 30 >= FRAMES + 1
    with pytest.raises(UsageError, match="not empty"):
        assemble_dcm_raw(_pieces(inputs), tmp_path / "out")


@pytest.mark.parametrize("offset, expected", [(30, 1.5), (-9, 0.2), (0, 0.5), (4.5, 0.65)])
def test_audio_offset_known_answer(inputs, tmp_path, offset, expected):
    # the burst is at 0.5 s of the song; the song's t = 0 plays at motion frame `offset` (30 fps)
    assemble_dcm_raw(_pieces(inputs, offset=offset), tmp_path / "out")
    t, dur = _burst_time(tmp_path / "out" / "raw" / "amc0" / "a0.wav")
    assert t == pytest.approx(expected, abs=2e-3)
    assert dur == pytest.approx(8.0 + offset / 30, abs=1e-3)


def test_retime_audio_samples():
    y = np.arange(1, 11, dtype=np.float32)
    assert retime_audio(y, 30.0, 2).tolist() == [0, 0, *range(1, 11)]  # 30 Hz: one sample per frame
    assert retime_audio(y, 30.0, -3).tolist() == list(range(4, 11))
    with pytest.raises(ChoreocamError, match="drops the whole song"):
        retime_audio(y, 30.0, -10)


def test_piece_files_and_folders(inputs, tmp_path):
    spec = tmp_path / "in" / "duo.json"
    spec.write_text(json.dumps({"name": "duo", "camera": "camera.vmd", "dances": ["a.vmd", "b.vmd"],
                                "music": "song.wav", "music_offset": 60, "category": "Korean"}))
    (p,) = read_piece_spec(spec)
    assert p.dances == (inputs["dance_a"], inputs["dance_b"]) and p.music_offset == 60 and p.category == "Korean"
    folder = tmp_path / "folder_piece"
    folder.mkdir()
    for k in ("dance_a", "camera", "song"):
        shutil.copy(inputs[k], folder / inputs[k].name)
    f = piece_from_folder(folder)
    assert (f.name, f.camera.name, [d.name for d in f.dances], f.music.name) == (
        "folder_piece", "camera.vmd", ["a.vmd"], "song.wav")
    (folder / "piece.json").write_text(json.dumps({"music_offset": 12, "group": "g1"}))
    assert piece_from_folder(folder).music_offset == 12 and piece_from_folder(folder).fold == "g1"
    text = assemble_files([spec, folder], tmp_path / "out")
    assert "3 sequences" in text and "0 without music" in text


def test_bad_inputs_name_the_file(inputs, tmp_path):
    cam, dance, music = inputs["camera"], inputs["dance_a"], inputs["song"]
    out = tmp_path / "out"
    with pytest.raises(FormatError, match=rf"{dance.name}: expected a camera VMD \(camera keys\), found"):
        assemble_dcm_raw([PieceSpec("x", dance, (dance,))], out)
    with pytest.raises(FormatError, match=rf"{cam.name}: expected a dance VMD \(bone keys\), found 4 camera keys"):
        assemble_dcm_raw([PieceSpec("x", cam, (cam,))], out)
    with pytest.raises(UsageError, match=r"nope.vmd: file of piece x does not exist"):
        assemble_dcm_raw([PieceSpec("x", cam, (tmp_path / "nope.vmd",))], out)
    with pytest.raises(FormatError, match=rf"{music.name}: music offset -300 frames drops the whole song"):
        assemble_dcm_raw([PieceSpec("x", cam, (dance,), music=music, music_offset=-300)], out)
    not_audio = tmp_path / "in" / "song.ogg"
    not_audio.write_bytes(b"not audio at all")
    with pytest.raises(FormatError, match="song.ogg"):
        assemble_dcm_raw([PieceSpec("x", cam, (dance,), music=not_audio)], out)
    with pytest.raises(UsageError, match="repeated: x"):
        assemble_dcm_raw([PieceSpec("x", cam, (dance,)), PieceSpec("x", cam, (dance,))], out)
    bad = tmp_path / "in" / "bad.json"
    bad.write_text(json.dumps({"name": "x", "camera": "camera.vmd", "dance": "a.vmd", "offset": 3}))
    with pytest.raises(FormatError, match=r"bad.json: unknown fields \['offset'\]"):
        read_piece_spec(bad)
    bad.write_text(json.dumps({"name": "x", "camera": "camera.vmd"}))
    with pytest.raises(FormatError, match="bad.json: 'dance' .* is required"):
        read_piece_spec(bad)
    bad.write_text(json.dumps({"name": "x y", "camera": "camera.vmd", "dance": "a.vmd"}))
    with pytest.raises(FormatError, match="bad.json: piece name 'x y'"):
        read_piece_spec(bad)
    assert not out.exists()  # every input is checked before anything is written


def test_real_animator_pieces(tmp_path):
    """The shared animator pieces (skipped without them): offsets, several dancers, pieces without a song."""
    disco = SAMPLES / "animators" / "chocolate_disco"
    iris, hikari = SAMPLES / "animators" / "iris_out", SAMPLES / "animators" / "montagem_hikari"
    if not all(p.is_dir() for p in (disco, iris, hikari)):
        pytest.skip(f"real animator samples not available under {SAMPLES}")
    pieces = [PieceSpec("disco", disco / "camera.vmd", tuple(disco / f"{n}.vmd" for n in ("miku", "haku", "neru")),
                        music=disco / "disco.ogg", music_offset=60, category="Japanese"),
              piece_from_folder(iris), piece_from_folder(hikari)]
    rep = assemble_dcm_raw(pieces, tmp_path / "out")
    rows = rep.sequences
    assert [r["piece"] for r in rows] == ["disco"] * 3 + ["iris_out", "montagem_hikari"]
    assert [r["has_music"] for r in rows] == [True, True, True, True, False]
    assert rows[0]["frames"] == 6646 and rows[3]["frames"] == 456  # the camera's last key (6645, 455) + 1
    _, dur = _burst_time(rep.raw_dir / "amc0" / "a0.wav")
    assert dur == pytest.approx(226.194 + 2.0, abs=0.01)  # disco: 2 s of lead-in (frame 60) before the song
    assert read_dcm_splits(rep.folds["disco"]).lists["Test"] == ["J_0", "J_1", "J_2"]


def test_build_names_standard_bones_the_model_lacks():
    """Classic's dance bounces on グルーブ, which the 2008 miku_v2.pmd lacks (skipped without the samples)."""
    from choreocam.data.dcm_build import missing_standard_bones
    from choreocam.formats.model import read_model
    from choreocam.formats.vmd import read_vmd
    from tests.conftest import sample_file

    dance = read_vmd(sample_file("animators", "classic_reze", "dance.vmd"))
    lost = missing_standard_bones(dance, read_model(sample_file("mmd", "models", "default", "miku_v2.pmd")))
    assert lost == {"グルーブ": 354, "上半身2": 307}
    from choreocam.convert.mannequin import build_mannequin

    assert missing_standard_bones(dance, build_mannequin()) == {}
