"""Camera control from the command line: shots.json written and read back, --keep/--keep-range, camera regenerate."""

from __future__ import annotations

import json

import numpy as np
import pytest

from choreocam.cli.main import main
from choreocam.convert.mmd_playback import camera_keys
from choreocam.formats.vmd import read_vmd
from choreocam.geometry.interpolation import sample_camera
from choreocam.synth.music import generate_song, write_song
from tests.fixtures.render_builders import dance_vmd

FRAMES = 449  # 15 s of dance


@pytest.fixture(scope="module")
def inputs(tmp_path_factory):
    d = tmp_path_factory.mktemp("control")
    song = d / "song.wav"
    write_song(generate_song(duration_s=15.0, seed=2, style="pop", bpm=120, sr=22050), song)
    dance = dance_vmd(d / "dance.vmd", frames=FRAMES)
    cam = d / "cam.vmd"
    assert main(["camera", "generate", "--music", str(song), "--motion", str(dance), "--seed", "1", "-o",
                 str(cam)]) == 0
    return song, dance, cam


def _run(*args: str) -> int:
    return main([str(a) for a in args])


def _keys(path, a, b) -> bytes:
    c = read_vmd(path).cameras
    return c[(c["frame"] >= a) & (c["frame"] <= b)].tobytes()


def test_camera_generate_writes_a_shot_list_that_reproduces_the_camera(inputs, tmp_path, capsys):
    song, dance, cam = inputs
    shots = cam.with_name("cam.shots.json")
    doc = json.loads(shots.read_text())
    assert doc["format"] == "choreocam-shots" and doc["version"] == 1 and len(doc["shots"]) >= 2
    first = doc["shots"][0]
    assert first["start"] == 0 and {"size", "angle", "roll", "move", "fov", "azimuth", "target"} <= set(first)
    again = tmp_path / "again.vmd"
    assert _run("camera", "generate", "--music", song, "--motion", dance, "--seed", "1", "--shots", shots,
                "-o", again) == 0
    assert again.read_bytes() == cam.read_bytes()
    # one changed line: that shot changes, every other shot's keys stay
    doc["shots"][1]["size"] = "long" if doc["shots"][1]["size"] != "long" else "full"
    doc["shots"][1]["roll"] = 15.0
    edited = tmp_path / "edited.json"
    edited.write_text(json.dumps(doc))
    changed = tmp_path / "changed.vmd"
    assert _run("camera", "generate", "--music", song, "--motion", dance, "--seed", "1", "--shots", edited,
                "-o", changed) == 0
    capsys.readouterr()
    fr = [int(round(s["start"] * 30)) for s in doc["shots"]] + [FRAMES + 1]
    for k in range(len(doc["shots"])):
        same = _keys(changed, fr[k], fr[k + 1] - 1) == _keys(cam, fr[k], fr[k + 1] - 1)
        assert same == (k != 1)


def test_keep_and_keep_range(inputs, tmp_path, capsys):
    song, dance, cam = inputs
    out = tmp_path / "kept.vmd"
    assert _run("camera", "generate", "--music", song, "--motion", dance, "--seed", "5", "--keep", cam,
                "--keep-range", "4-9s", "-o", out) == 0
    assert "kept" in capsys.readouterr().out
    old, new = (sample_camera(camera_keys(read_vmd(p)), fps=30) for p in (cam, out))
    sl = slice(120, 270)
    assert np.abs(new.target[sl] - old.target[sl]).max() < 0.02 and np.abs(new.fov[sl] - old.fov[sl]).max() <= 0.5
    doc = json.loads(out.with_name("kept.shots.json").read_text())
    assert any(s.get("kept") for s in doc["shots"])
    cuts = set(read_vmd(out).cameras["frame"].tolist())
    assert {119, 120, 269, 270} <= cuts  # cut into and out of the kept span
    assert _run("camera", "generate", "--music", song, "--motion", dance, "--keep", cam, "--keep-range", "10-40s",
                "-o", tmp_path / "x.vmd") == 2
    err = capsys.readouterr().err
    assert "ends after the dance's end" in err and err.count("\n") == 1
    assert _run("camera", "generate", "--music", song, "--motion", dance, "--keep-range", "1-2s",
                "-o", tmp_path / "y.vmd") == 2
    assert "--keep-range needs --keep" in capsys.readouterr().err


def test_camera_regenerate_changes_nothing_outside_its_span(inputs, tmp_path, capsys):
    song, dance, cam = inputs
    out = tmp_path / "re.vmd"
    assert _run("camera", "regenerate", cam, "--from", "5s", "--to", "10s", "--seed", "3", "--music", song,
                "--motion", dance, "-o", out) == 0
    assert "directed anew" in capsys.readouterr().out
    src = read_vmd(cam).cameras
    after = src[src["frame"] >= 300]
    first_after = int(after["frame"].min())  # its segment may start at 300 now: its curve is re-eased
    kept_old = src[(src["frame"] <= 149) | (src["frame"] >= 300)]
    new = read_vmd(out).cameras
    assert len(kept_old) > 5
    for rec in kept_old:
        same = new[new["frame"] == rec["frame"]]
        if int(rec["frame"]) == first_after and first_after != 300:
            for f in ("target", "rotation", "distance", "fov"):
                assert any(np.array_equal(r[f], rec[f]) for r in same)
        else:
            assert any(r.tobytes() == rec.tobytes() for r in same)
    assert _keys(out, 150, 298) != _keys(cam, 150, 298)
    assert _run("camera", "regenerate", cam, "--from", "5s", "--to", "30s", "--music", song, "--motion", dance,
                "-o", tmp_path / "z.vmd") == 2
    assert "ends after the dance's end" in capsys.readouterr().err
    assert _run("camera", "regenerate", cam, "--from", "5s", "--to", "8s", "--music", song, "--motion", dance,
                "-o", cam, "--force") == 2
    assert "input" in capsys.readouterr().err


def test_bad_shots_files_are_one_line_errors(inputs, tmp_path, capsys):
    song, dance, _ = inputs
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"format": "choreocam-shots", "version": 1,
                               "shots": [{"start": 0, "end": 4}, {"start": 3, "end": 6}]}))
    assert _run("camera", "generate", "--music", song, "--motion", dance, "--shots", bad,
                "-o", tmp_path / "b.vmd") == 2
    err = capsys.readouterr().err
    assert "overlaps the shot at 0–4 s" in err and "bad.json" in err and err.count("\n") == 1
    bad.write_text(json.dumps({"format": "choreocam-shots", "version": 7, "shots": []}))
    assert _run("camera", "generate", "--music", song, "--motion", dance, "--shots", bad,
                "-o", tmp_path / "b.vmd") == 2
    assert "version 7 is not supported" in capsys.readouterr().err
    bad.write_text("{not json")
    assert _run("camera", "generate", "--music", song, "--motion", dance, "--shots", bad,
                "-o", tmp_path / "b.vmd") == 2
    assert "not a JSON shots file" in capsys.readouterr().err


def test_film_keeps_a_span_and_writes_its_shot_list(inputs, tmp_path, capsys):
    song, dance, cam = inputs
    out = tmp_path / "film"
    assert _run("film", song, "--dance", dance, "--keep", cam, "--keep-range", "2-6s", "--no-render", "--quiet",
                "-o", out) == 0
    capsys.readouterr()
    report = json.loads((out / "report.json").read_text())
    assert report["camera"]["kept"]["spans_frames"] == [[60, 179]] and report["camera"]["kept"]["keys_copied"] >= 1
    doc = json.loads((out / "shots.json").read_text())
    assert doc["camera"] == "camera.vmd" and any(s.get("kept") for s in doc["shots"])
    assert _keys(out / "camera.vmd", 61, 178) == _keys(cam, 61, 178)
    assert _run("film", song, "--dance", dance, "--shots", out / "shots.json", "--no-render", "--quiet", "--force",
                "-o", out) == 2  # the shot list is an input: never overwritten
    assert "input" in capsys.readouterr().err
