from __future__ import annotations

import json

import numpy as np
import pytest

from choreocam.cli.main import main
from choreocam.data.choreospectrum import write_choreospectrum_sequence, write_choreospectrum_split


def _spectrum(root, *, broken: bool = False):
    rng = np.random.default_rng(0)
    for k in range(3):
        write_choreospectrum_sequence(root, f"item{k}", motion_219=rng.normal(size=(200, 219)).astype(np.float32),
                                      features=rng.normal(size=(200, 35)).astype(np.float32))
    if broken:  # features of another length than the motion
        np.save(root / "feature" / "item2.npy", np.zeros((150, 35), np.float32))
    write_choreospectrum_split(root, "train", ["item0", "item1"])
    write_choreospectrum_split(root, "test", ["item2"])


def test_check_a_good_and_a_broken_folder(tmp_path, capsys):
    good, bad = tmp_path / "good", tmp_path / "bad"
    _spectrum(good)
    _spectrum(bad, broken=True)
    assert main(["data", "check", str(good), "--layout", "choreospectrum"]) == 0
    assert "usable" in capsys.readouterr().out
    assert main(["data", "check", str(bad), "--layout", "choreospectrum", "--json"]) == 2
    report = json.loads(capsys.readouterr().out)
    assert report["ok"] is False and any("item2" in e for e in report["errors"])


@pytest.mark.parametrize(("args", "message"), [
    (["data", "check", "{tmp}", "--layout", "bvh"], "--layout must be one of dcm, dcm-raw, aistpp, choreospectrum"),
    (["data", "check", "{tmp}/none", "--layout", "dcm"], "does not exist"),
    (["data", "synth", "--layout", "kinect", "-o", "{tmp}/x"], "--layout must be one of dcm, aistpp, choreospectrum"),
])
def test_usage_errors(tmp_path, capsys, args, message):
    assert main([a.replace("{tmp}", str(tmp_path)) for a in args]) == 2
    assert message in capsys.readouterr().err


def test_check_an_empty_dcm_folder(tmp_path, capsys):
    assert main(["data", "check", str(tmp_path), "--layout", "dcm"]) == 2
    assert "NOT usable" in capsys.readouterr().out


def test_synth_build_and_check_dcm_through_the_command_line(tmp_path, capsys):
    out = tmp_path / "synth"
    assert main(["data", "synth", "--layout", "dcm", "--preset", "tiny", "--quiet", "-o", str(out)]) == 0
    assert "synthetic DCM dataset" in capsys.readouterr().out
    assert main(["data", "check", str(out / "raw"), "--layout", "dcm-raw"]) == 0
    release = tmp_path / "release"
    assert main(["data", "dcm", "build", "--raw", str(out / "raw"), "--model", str(out / "model.pmx"),
                 "--splits", str(out / "split"), "--quiet", "--workers", "1", "-o", str(release)]) == 0
    text = capsys.readouterr().out
    assert "wrote the DCM release" in text
    assert main(["data", "check", str(release), "--layout", "dcm"]) == 0
    assert "usable" in capsys.readouterr().out
    broken = next((release / "Test" / "CameraCentric").glob("*.json"))
    broken.write_text("{not json")
    assert main(["data", "check", str(release), "--layout", "dcm"]) == 2
    assert broken.name in capsys.readouterr().out
