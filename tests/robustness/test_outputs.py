"""Outputs (issue 19 §1.2, 1.3, 1.6, 1.7, 1.10): never replaced without --force, special files and links handled,
the umask's modes, system failures as one line, one rule for output folders."""

from __future__ import annotations

import os
import socket
import stat
import threading
from pathlib import Path

import pytest

from choreocam.cli.main import main
from choreocam.core.errors import UsageError
from choreocam.core.paths import atomic_write_bytes, check_output, check_output_folder
from tests.robustness.conftest import one_line_error, run_cli


def _commands(i, out: Path) -> dict[str, list[str]]:
    """Every command that writes one file, with ``out`` (of the right suffix) as its output."""
    o = str(out)
    return {
        "vmd dump": ["vmd", "dump", str(i.dance), "-o", o + ".json"],
        "vmd build": ["vmd", "build", str(i.json), "-o", o + ".vmd"],
        "camera sample": ["camera", "sample", str(i.camera), "-o", o + ".npz"],
        "motion bake": ["motion", "bake", "--motion", str(i.dance), "-o", o + ".npz"],
        "model mannequin": ["model", "mannequin", "-o", o + ".pmx"],
        "music features": ["music", "features", str(i.song), "-o", o + ".npy"],
        "music beats": ["music", "beats", str(i.song), "-o", o + ".json"],
        "music generate": ["music", "generate", "-o", o + ".wav", "--seconds", "2"],
        "camera generate": ["camera", "generate", "--music", str(i.song), "--motion", str(i.dance), "-o", o + ".vmd"],
        "render": ["render", "--motion", str(i.dance), "-o", o + ".mp4", "--quiet"],
        "storyboard": ["storyboard", "--motion", str(i.dance), "-o", o + ".png"],
    }


def _output_of(args: list[str]) -> Path:
    return Path(args[args.index("-o") + 1])


@pytest.mark.parametrize("command", [
    "vmd dump", "vmd build", "camera sample", "motion bake", "model mannequin", "music features", "music beats",
    "music generate", "camera generate", "render", "storyboard"])
def test_every_command_refuses_an_existing_output_without_force(inputs, tmp_path, capsys, command):
    args = _commands(inputs, tmp_path / "out")[command]
    out = _output_of(args)
    out.write_bytes(b"old")
    assert main(args) == 2
    line = one_line_error(capsys.readouterr().err)
    assert str(out) in line and "already exists; use --force" in line
    assert out.read_bytes() == b"old"
    assert sorted(p.name for p in tmp_path.iterdir()) == [out.name]  # nothing else written, no temporary file


def test_music_generate_refuses_to_clobber_the_json_beside_the_wav(tmp_path, capsys):
    (tmp_path / "g.json").write_text("mine")
    assert main(["music", "generate", "-o", str(tmp_path / "g.wav"), "--seconds", "2"]) == 2
    assert "g.json: already exists" in one_line_error(capsys.readouterr().err)
    assert (tmp_path / "g.json").read_text() == "mine" and not (tmp_path / "g.wav").exists()


@pytest.mark.parametrize("command", ["vmd build", "camera sample", "music beats", "model mannequin"])
def test_force_overwrites_and_keeps_the_files_mode(inputs, tmp_path, command):
    args = _commands(inputs, tmp_path / "out")[command]
    out = _output_of(args)
    out.write_bytes(b"old")
    os.chmod(out, 0o640)
    assert main([*args, "--force"]) == 0
    assert out.read_bytes() != b"old"
    assert stat.S_IMODE(out.stat().st_mode) == 0o640


@pytest.mark.parametrize("umask, mode", [(0o022, 0o644), (0o077, 0o600), (0o002, 0o664)])
def test_new_outputs_get_the_mode_of_a_plain_open(tmp_path, umask, mode):
    old = os.umask(umask)
    try:
        atomic_write_bytes(tmp_path / "a.bin", b"x")
    finally:
        os.umask(old)
    assert stat.S_IMODE((tmp_path / "a.bin").stat().st_mode) == mode


def test_a_film_set_has_one_mode(inputs, tmp_path):
    out = tmp_path / "set"
    old = os.umask(0o022)
    try:
        assert main(["film", str(inputs.song), "--dance", str(inputs.dance), "-o", str(out), "--no-render",
                     "--quiet"]) == 0
    finally:
        os.umask(old)
    modes = {p.name: stat.S_IMODE(p.stat().st_mode) for p in out.iterdir()}
    assert set(modes.values()) == {0o644}, modes
    assert not [p for p in out.iterdir() if p.name.startswith(".")]


def test_dev_null_is_written_through_not_replaced(inputs):
    assert main(["vmd", "build", str(inputs.json), "-o", "/dev/null"]) == 0
    assert stat.S_ISCHR(os.stat("/dev/null").st_mode)


def test_a_fifo_is_written_through(inputs, tmp_path):
    fifo = tmp_path / "pipe.vmd"
    os.mkfifo(fifo)
    got: list[bytes] = []
    reader = threading.Thread(target=lambda: got.append(fifo.read_bytes()))
    reader.start()
    assert main(["vmd", "build", str(inputs.json), "-o", str(fifo)]) == 0
    reader.join(10)
    assert stat.S_ISFIFO(os.stat(fifo).st_mode)
    assert got == [inputs.dance.read_bytes()]


def test_a_symlink_is_followed_with_the_rules_of_its_target(inputs, tmp_path, capsys):
    target = tmp_path / "real.vmd"
    link = tmp_path / "link.vmd"
    link.symlink_to(target)  # dangling: the target is created
    assert main(["vmd", "build", str(inputs.json), "-o", str(link)]) == 0
    assert link.is_symlink() and target.read_bytes() == inputs.dance.read_bytes()
    assert main(["vmd", "build", str(inputs.json), "-o", str(link)]) == 2  # the target exists now
    assert "already exists" in one_line_error(capsys.readouterr().err)
    assert main(["vmd", "build", str(inputs.json), "-o", str(link), "--force"]) == 0
    assert link.is_symlink()
    # a link onto an input is refused as the input itself is
    onto = tmp_path / "onto.json"
    onto.symlink_to(inputs.dance)
    assert main(["vmd", "dump", str(inputs.dance), "-o", str(onto), "--force"]) == 2
    assert "overwrite the input" in one_line_error(capsys.readouterr().err)


def test_a_socket_or_folder_is_never_replaced(inputs, tmp_path, capsys):
    sock_path = tmp_path / "s.vmd"
    s = socket.socket(socket.AF_UNIX)
    s.bind(str(sock_path))
    try:
        assert main(["vmd", "build", str(inputs.json), "-o", str(sock_path), "--force"]) == 2
        assert "socket" in one_line_error(capsys.readouterr().err)
        assert stat.S_ISSOCK(os.stat(sock_path).st_mode)
    finally:
        s.close()
    folder = tmp_path / "d.mp4"
    folder.mkdir()
    assert main(["render", "--motion", str(inputs.dance), "-o", str(folder), "--force", "--quiet"]) == 2
    assert "is a folder" in one_line_error(capsys.readouterr().err)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["d.mp4", "s.vmd"] and not list(folder.iterdir())


@pytest.mark.parametrize("where", ["/proc/x.vmd", "/proc/self/x/y.vmd", "/nonexistent-folder/x.vmd"])
def test_unwritable_locations_are_one_line(inputs, capsys, where):
    assert main(["vmd", "build", str(inputs.json), "-o", where]) == 2
    assert where in one_line_error(capsys.readouterr().err) or str(Path(where).parent) in capsys.readouterr().err


def test_a_full_disk_is_one_line_and_leaves_nothing(inputs, tmp_path):
    # RLIMIT_FSIZE: writes past 4 KB fail with EFBIG, as a full disk fails with ENOSPC
    out = tmp_path / "big.vmd"
    r = run_cli(["vmd", "build", str(inputs.json), "-o", str(out)], fsize=4096)
    assert r.returncode == 2
    line = one_line_error(r.stderr)
    assert str(out) in line and "file too large" in line
    assert list(tmp_path.iterdir()) == []


def test_output_folder_rule_is_the_same_everywhere(inputs, tmp_path, capsys):
    """A file's folder must exist (nothing is created); film/demo/eval create their output folder, not parents."""
    missing = tmp_path / "no" / "such"
    assert main(["vmd", "build", str(inputs.json), "-o", str(missing / "a.vmd")]) == 2
    assert main(["render", "--motion", str(inputs.dance), "-o", str(missing / "a.mp4"), "--quiet"]) == 2
    assert main(["film", str(inputs.song), "-o", str(missing), "--no-render", "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err.count("does not exist") == 3 and not (tmp_path / "no").exists()


def test_check_output_and_folder_functions(tmp_path):
    f = tmp_path / "a.txt"
    assert check_output(f) == f
    f.write_text("x")
    with pytest.raises(UsageError, match="already exists; use --force"):
        check_output(f)
    assert check_output(f, force=True) == f
    with pytest.raises(UsageError, match="overwrite the input"):
        check_output(f, force=True, inputs=[f])
    with pytest.raises(UsageError, match="report.json already exists"):
        (tmp_path / "report.json").write_text("{}")
        check_output_folder(tmp_path, names=["report.json", "camera.vmd"])
    with pytest.raises(UsageError, match="is not a folder"):
        check_output_folder(f, names=[])


def test_mannequin_is_written_as_pmx_only(tmp_path, capsys):
    assert main(["model", "mannequin", "-o", str(tmp_path / "m.pmd")]) == 2
    assert "PMX" in one_line_error(capsys.readouterr().err) and not (tmp_path / "m.pmd").exists()


def test_camera_vmd_refused_by_motion_bake(inputs, tmp_path, capsys):
    assert main(["motion", "bake", "--motion", str(inputs.camera), "-o", str(tmp_path / "j.npz")]) == 2
    assert "no bone keys" in one_line_error(capsys.readouterr().err) and not list(tmp_path.iterdir())


def test_dev_stdout_is_written_through_when_piped(inputs):
    r = run_cli(["vmd", "dump", str(inputs.dance), "-o", "/dev/stdout"])
    assert r.returncode == 0, r.stderr
    assert r.stdout.startswith("{") and '"bones"' in r.stdout
