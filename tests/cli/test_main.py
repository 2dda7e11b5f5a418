from __future__ import annotations

import json
import subprocess
import sys

import pytest

from choreocam.cli.main import main
from choreocam.formats.vmd import parse_vmd, vmd_to_bytes, write_vmd
from tests.conftest import sample_file
from tests.fixtures.vmd_builders import known_vmd_bytes, random_motion


@pytest.fixture
def vmd_file(tmp_path):
    p = tmp_path / "known.vmd"
    p.write_bytes(known_vmd_bytes())
    return p


def _one_error_line(err: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert "Traceback" not in err
    return lines[0]


@pytest.mark.parametrize("args", [["--help"], ["inspect", "--help"], ["vmd", "--help"], ["vmd", "dump", "--help"],
                                  ["vmd", "build", "--help"]])
def test_help_for_every_command(args, capsys):
    assert main(args) == 0
    assert "Usage" in capsys.readouterr().out


def test_version(capsys):
    assert main(["--version"]) == 0
    assert capsys.readouterr().out.startswith("choreocam 0.")


def test_inspect_vmd(vmd_file, capsys):
    assert main(["inspect", str(vmd_file)]) == 0
    out = capsys.readouterr().out
    assert "VMD version 2, model '初音ミク'" in out
    assert "bone keys:   1 on 1 bones" in out
    assert "camera keys: 2, view angle 30–45°, 1 cuts" in out and "1 orthographic" in out
    assert "IK/visibility keys: 1" in out and "frames 0–12" in out


def test_inspect_real_camera(capsys):
    path = sample_file("mmd", "wavefile", "wavefile_camera.vmd")
    assert main(["inspect", str(path)]) == 0
    out = capsys.readouterr().out
    assert "camera keys: 70, view angle 20–37°, 29 cuts" in out
    assert "frames 0–2816 (93.87 s at 30 fps" in out


def test_inspect_missing_file_is_one_line_and_exit_2(tmp_path, capsys):
    assert main(["inspect", str(tmp_path / "none.vmd")]) == 2
    line = _one_error_line(capsys.readouterr().err)
    assert line.startswith("choreocam: error:") and "none.vmd" in line and "does not exist" in line


def test_inspect_corrupt_file_is_one_line_and_exit_2(tmp_path, capsys):
    p = tmp_path / "corrupt.vmd"
    p.write_bytes(known_vmd_bytes()[:100])
    assert main(["inspect", str(p)]) == 2
    line = _one_error_line(capsys.readouterr().err)
    assert "corrupt.vmd: bones section at byte 50: bone key count 1 needs at least 111 bytes" in line


def test_inspect_unknown_extension(tmp_path, capsys):
    p = tmp_path / "notes.txt"
    p.write_text("hello")
    assert main(["inspect", str(p)]) == 2
    assert "expected .vmd, .pmd, .pmx or .bvh" in _one_error_line(capsys.readouterr().err)


def test_usage_errors_exit_2_without_traceback(capsys):
    assert main(["inspect"]) == 2
    assert "Missing argument" in _one_error_line(capsys.readouterr().err)
    assert main(["no-such-command"]) == 2
    assert "No such command" in _one_error_line(capsys.readouterr().err)


def test_dump_to_stdout_and_file_then_build_is_exact(vmd_file, tmp_path, capsys):
    assert main(["vmd", "dump", str(vmd_file)]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["cameras"][1]["fov"] == 45
    out_json = tmp_path / "k.json"
    out_vmd = tmp_path / "k.vmd"
    assert main(["vmd", "dump", str(vmd_file), "-o", str(out_json)]) == 0
    assert main(["vmd", "build", str(out_json), "-o", str(out_vmd)]) == 0
    assert out_vmd.read_bytes() == vmd_file.read_bytes()


def test_build_bad_json_leaves_no_output(tmp_path, capsys):
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"signature": "Vocaloid Motion Data 0002", "model_name": "", "bones": [{"name": "x"}]}))
    out = tmp_path / "out.vmd"
    assert main(["vmd", "build", str(bad), "-o", str(out)]) == 2
    assert "bones[0]: missing field 'frame'" in _one_error_line(capsys.readouterr().err)
    assert not out.exists() and sorted(p.name for p in tmp_path.iterdir()) == ["bad.json"]


def test_build_never_overwrites_its_input(tmp_path, rng, capsys):
    src = tmp_path / "m.json"
    assert main(["vmd", "dump", str(_write(tmp_path, rng)), "-o", str(src)]) == 0
    before = src.read_bytes()
    assert main(["vmd", "build", str(src), "-o", str(src)]) == 2
    assert "would overwrite the input" in _one_error_line(capsys.readouterr().err)
    assert src.read_bytes() == before


def test_build_replaces_an_existing_output_atomically(tmp_path, rng):
    vmd = _write(tmp_path, rng)
    js = tmp_path / "m.json"
    assert main(["vmd", "dump", str(vmd), "-o", str(js)]) == 0
    target = tmp_path / "old.vmd"
    target.write_bytes(b"old")
    assert main(["vmd", "build", str(js), "-o", str(target)]) == 2  # refused without --force
    assert target.read_bytes() == b"old"
    assert main(["vmd", "build", str(js), "-o", str(target), "--force"]) == 0
    assert target.read_bytes() == vmd.read_bytes()


def test_warning_is_one_line(tmp_path, capsys):
    doc = json.loads(_dump_known())
    doc["bones"][0]["name"] = "左足ＩＫ親左足ＩＫ親"  # 20 bytes: truncated with a warning
    src = tmp_path / "long.json"
    src.write_text(json.dumps(doc, ensure_ascii=False), encoding="utf-8")
    assert main(["vmd", "build", str(src), "-o", str(tmp_path / "long.vmd")]) == 0
    err = capsys.readouterr().err.strip()
    assert err.startswith("choreocam: warning:") and len(err.splitlines()) == 1
    assert parse_vmd((tmp_path / "long.vmd").read_bytes()).bone_names() == ["左足ＩＫ親左足"]


def test_console_script_runs_as_a_module(vmd_file):
    proc = subprocess.run([sys.executable, "-m", "choreocam.cli.main", "inspect", str(vmd_file)],
                          capture_output=True, text=True, check=False)
    assert proc.returncode == 0 and "VMD version 2" in proc.stdout


def _write(tmp_path, rng):
    p = tmp_path / "rand.vmd"
    write_vmd(random_motion(rng), p)
    return p


def _dump_known() -> str:
    from choreocam.formats.vmd_json import vmd_to_json_text

    return vmd_to_json_text(parse_vmd(vmd_to_bytes(parse_vmd(known_vmd_bytes()))))


def test_a_signal_swallowed_inside_a_c_callback_is_delivered_again():
    """SIGTERM arriving while numba's compiler runs a ctypes callback is "ignored" there by Python: main's
    unraisable hook sends it again, so the command still stops (and prints no traceback)."""
    import signal
    import time
    import types

    from choreocam.cli.main import _redeliver_lost_signals, _Terminated

    got = []
    old = signal.signal(signal.SIGTERM, lambda s, f: got.append(s))
    try:
        _redeliver_lost_signals(types.SimpleNamespace(exc_type=_Terminated, exc_value=_Terminated(),
                                                      exc_traceback=None, err_msg=None, object=None))
        deadline = time.time() + 2.0
        while not got and time.time() < deadline:
            time.sleep(0.01)
    finally:
        signal.signal(signal.SIGTERM, old)
    assert got == [signal.SIGTERM]
