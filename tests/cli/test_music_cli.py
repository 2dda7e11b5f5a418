from __future__ import annotations

import json

import numpy as np
import pytest

from choreocam.cli.main import main
from tests.fixtures.audio_builders import click_track, write_audio


@pytest.fixture(scope="module")
def song(tmp_path_factory):
    sr = 22050
    path = tmp_path_factory.mktemp("music") / "clicks.wav"
    return write_audio(path, click_track(120.0, sr=sr, duration=6.0), sr=sr)


@pytest.mark.parametrize("args", [["music", "--help"], ["music", "features", "--help"], ["music", "beats", "--help"]])
def test_help(args, capsys):
    assert main(args) == 0
    assert "Usage" in capsys.readouterr().out


@pytest.mark.parametrize(("kind", "dims"), [("fact35", 35), ("bailando438", 438)])
def test_features_one_row_per_motion_frame(song, tmp_path, kind, dims):
    out = tmp_path / "f.npy"
    assert main(["music", "features", str(song), "--kind", kind, "-o", str(out)]) == 0
    feats = np.load(out, allow_pickle=False)
    assert feats.shape == (180, dims) and feats.dtype == np.float32  # 6 s at 30 fps


def test_beats_json_to_stdout_and_file(song, tmp_path, capsys):
    assert main(["music", "beats", str(song), "--fps", "60"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["fps"] == 60 and abs(doc["tempo"] - 120.0) < 2.4
    assert all(abs(b - round(b / 30) * 30) <= 1 for b in doc["beats"])  # clicks every 0.5 s = 30 frames
    out = tmp_path / "b.json"
    assert main(["music", "beats", str(song), "-o", str(out)]) == 0
    assert json.loads(out.read_text())["fps"] == 30


def test_bad_kind_and_bad_output(song, tmp_path, capsys):
    assert main(["music", "features", str(song), "--kind", "mel", "-o", str(tmp_path / "f.npy")]) == 2
    assert "fact35" in capsys.readouterr().err
    assert main(["music", "features", str(song), "-o", str(tmp_path / "f.txt")]) == 2
    assert ".npy" in capsys.readouterr().err
    assert not (tmp_path / "f.txt").exists()


def test_missing_song(tmp_path, capsys):
    assert main(["music", "beats", str(tmp_path / "none.mp3")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "does not exist" in err


def test_music_generate_writes_the_song_and_its_ground_truth(tmp_path, capsys):
    import json

    import soundfile

    out = tmp_path / "g.wav"
    assert main(["music", "generate", "-o", str(out), "--seconds", "6", "--style", "house", "--seed", "1"]) == 0
    assert "house" in capsys.readouterr().out
    meta = json.loads(out.with_suffix(".json").read_text())
    info = soundfile.info(str(out))
    assert info.duration == pytest.approx(6.0, abs=1e-3) and meta["style"] == "house" and meta["beat_times"]
    assert main(["music", "generate", "-o", str(out), "--style", "polka", "--force"]) == 2
    assert "polka" in capsys.readouterr().err
