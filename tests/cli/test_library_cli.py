"""``choreocam dance library build/info``, ``dance generate`` without ``--checkpoint`` and ``film --dancer``."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import soundfile

from choreocam.convert.smpl_export import read_amass_npz
from choreocam.formats.vmd import read_vmd
from choreocam.synth.motion_library import write_motion_library
from tests.synth._library import small_library


@pytest.fixture(scope="module")
def files(tmp_path_factory) -> dict[str, Path]:
    from choreocam.synth.music import generate_song, write_song

    d = tmp_path_factory.mktemp("libcli")
    song = d / "song.wav"
    write_song(generate_song(duration_s=10.0, seed=3, style="house", bpm=120.0), song)
    silent = d / "silent.wav"
    soundfile.write(silent, np.zeros(16000 * 4, np.float32), 16000)
    lib = write_motion_library(small_library(), d / "lib.safetensors")
    return {"song": song, "silent": silent, "lib": lib, "dir": d}


def _one_line_error(capsys, *parts: str) -> None:
    err = capsys.readouterr().err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1, err
    for p in parts:
        assert p in err, err


def test_generate_without_a_checkpoint_uses_the_library_dancer(files, tmp_path, capsys):
    from choreocam.cli.main import main

    out = tmp_path / "dance.npz"
    assert main(["dance", "generate", "--music", str(files["song"]), "--library", str(files["lib"]), "-o", str(out),
                 "--genre", "PO", "--seed", "2"]) == 0
    said = capsys.readouterr().out
    assert "library dancer" in said and "genre PO" in said
    seq = read_amass_npz(out)
    assert seq.fps == 30.0 and abs(seq.n_frames - 300) <= 2
    vmd = tmp_path / "dance.vmd"
    assert main(["dance", "generate", "--music", str(files["song"]), "--library", str(files["lib"]), "-o", str(vmd),
                 "--seconds", "5"]) == 0
    assert len(read_vmd(vmd).bones) > 0
    proc = tmp_path / "proc.bvh"
    assert main(["dance", "generate", "--music", str(files["song"]), "--dancer", "procedural", "-o", str(proc),
                 "--genre", "HO"]) == 0
    assert "procedural dancer" in capsys.readouterr().out


def test_the_shipped_library_is_the_default(files, tmp_path, capsys):
    from choreocam.cli.main import main

    out = tmp_path / "d.bvh"
    assert main(["dance", "generate", "--music", str(files["song"]), "-o", str(out), "--seconds", "6"]) == 0
    assert "the shipped AIST++ library" in capsys.readouterr().out
    assert main(["dance", "library", "info"]) == 0
    info = capsys.readouterr().out
    assert "AIST++ (train)" in info and "CC BY 4.0" in info


def test_bad_input_is_one_line(files, tmp_path, capsys):
    from choreocam.cli.main import main

    out = str(tmp_path / "d.npz")
    assert main(["dance", "generate", "--music", str(files["silent"]), "--library", str(files["lib"]), "-o", out]) == 2
    _one_line_error(capsys, "no beat")
    corrupt = tmp_path / "corrupt.safetensors"
    corrupt.write_bytes(b"\x10\x00\x00\x00\x00\x00\x00\x00{not json at all")
    assert main(["dance", "generate", "--music", str(files["song"]), "--library", str(corrupt), "-o", out]) == 2
    _one_line_error(capsys, "corrupt.safetensors", "not a motion library")
    empty = tmp_path / "empty.safetensors"
    empty.write_bytes(b"")
    assert main(["dance", "library", "info", str(empty)]) == 2
    _one_line_error(capsys, "empty.safetensors")
    assert main(["dance", "generate", "--music", str(files["song"]), "--library", str(files["lib"]), "-o", out,
                 "--genre", "KR"]) == 2
    _one_line_error(capsys, "no genre 'KR'")
    assert main(["dance", "generate", "--music", str(files["song"]), "--dancer", "robot", "-o", out]) == 2
    _one_line_error(capsys, "--dancer must be one of library, procedural")
    assert main(["dance", "library", "build", str(tmp_path / "none"), "-o", str(tmp_path / "x.safetensors")]) == 2
    _one_line_error(capsys, "not a folder")


def test_build_then_dance_from_the_command_line(files, tmp_path, capsys):
    from choreocam.cli.main import main
    from choreocam.convert.smpl_export import smpl_to_amass_npz
    from tests.synth._library import source_arrays

    motions = tmp_path / "motions"
    motions.mkdir()
    for k, bpm in enumerate((110.0, 120.0)):
        poses, pelvis = source_arrays(bpm, seconds=12.0, arm=0.1 * k)
        smpl_to_amass_npz((poses, pelvis), motions / f"m{k}.npz", fps=60.0)
    lib = tmp_path / "mine.safetensors"
    assert main(["dance", "library", "build", str(motions), "-o", str(lib), "--genre", "mine"]) == 0
    assert "2 sequences" in capsys.readouterr().out
    out = tmp_path / "d.npz"
    assert main(["dance", "generate", "--music", str(files["song"]), "--library", str(lib), "-o", str(out)]) == 0
    assert "genre mine" in capsys.readouterr().out


def test_film_dances_with_the_library_by_default(files, tmp_path, capsys):
    from choreocam.cli.main import main

    out = tmp_path / "film"
    assert main(["film", str(files["song"]), "-o", str(out), "--no-render", "--library", str(files["lib"]),
                 "--quiet"]) == 0
    said = capsys.readouterr().out
    assert "library dancer" in said
    report = json.loads((out / "report.json").read_text())
    assert report["dance"]["dance"] == "library" and report["dance"]["clips"] >= 1
    assert report["dance"]["library_source"] == "test"
    proc = tmp_path / "proc"
    assert main(["film", str(files["song"]), "-o", str(proc), "--no-render", "--dancer", "procedural",
                 "--quiet"]) == 0
    assert json.loads((proc / "report.json").read_text())["dance"]["dance"] == "procedural"
    assert main(["film", str(files["song"]), "-o", str(tmp_path / "bad"), "--no-render", "--dancer", "robot"]) == 2
    _one_line_error(capsys, "--dancer must be one of")
