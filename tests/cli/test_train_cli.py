from __future__ import annotations

import pytest

from choreocam.cli.main import main
from choreocam.formats.vmd import read_vmd
from tests.fixtures.render_builders import dance_vmd


def test_dry_run_prints_the_reference_size(tmp_path, capsys):
    assert main(["train", "camera", "--dry-run", "--music-features", "jukebox", "-o", str(tmp_path / "r")]) == 0
    out = capsys.readouterr().out
    assert "55,269,384 parameters" in out and "11.97 GFLOP" in out


@pytest.mark.parametrize(("args", "message"), [
    (["--preset", "big"], "--preset must be one of paper, tiny, lstm, fact-ar"),
    (["--precision", "8"], "--precision must be one of 32, bf16, 16"),
    (["--preset", "tiny"], "give --max-steps or --max-minutes"),
])
def test_train_usage_errors(tmp_path, capsys, args, message):
    assert main(["train", "camera", "--data", str(tmp_path), "-o", str(tmp_path / "r"), *args]) == 2
    assert message in capsys.readouterr().err


@pytest.mark.slow
def test_train_then_generate_a_learned_camera(tmp_path, capsys):
    from choreocam.pipelines.synth_dcm import synth_dcm
    from choreocam.synth.music import generate_song, write_song

    report = synth_dcm(tmp_path / "dcm", preset="tiny", seed=0)
    run = tmp_path / "run"
    assert main(["train", "camera", "--data", str(report.release_dir), "--preset", "tiny", "--max-steps", "3",
                 "--batch-size", "4", "-o", str(run)]) == 0
    assert "trained 3 steps" in capsys.readouterr().out
    preview = run / "previews" / "step-00000003"  # the EMA model films the first validation piece
    assert read_vmd(preview / "camera.vmd").is_camera_file() and (preview / "storyboard.png").stat().st_size > 0
    assert list((run / "tensorboard").glob("events.out.tfevents.*"))
    assert main(["train", "camera", "--data", str(report.release_dir), "--preset", "tiny", "--max-steps", "5",
                 "--batch-size", "4", "--resume", "-o", str(run)]) == 0
    assert "now at step 5" in capsys.readouterr().out
    song = tmp_path / "song.wav"
    write_song(generate_song(duration_s=8.0, seed=1, sr=22050), song)
    dance = dance_vmd(tmp_path / "d.vmd", frames=230)
    out = tmp_path / "cam.vmd"
    assert main(["camera", "generate", "--music", str(song), "--motion", str(dance), "--checkpoint", str(run),
                 "--steps", "3", "-o", str(out)]) == 0
    assert "learned camera" in capsys.readouterr().out
    motion = read_vmd(out)
    last_key = int(read_vmd(dance).bones["frame"].max())
    assert motion.is_camera_file() and int(motion.cameras["frame"].max()) == last_key
    film_dir = tmp_path / "film"
    assert main(["film", str(song), "--dance", str(dance), "--camera", "model", "--camera-checkpoint", str(run),
                 "--steps", "2", "--no-render", "--quiet", "-o", str(film_dir)]) == 0
    capsys.readouterr()
    import json

    report = json.loads((film_dir / "report.json").read_text())
    assert report["camera"]["director"].startswith("model") and (film_dir / "camera.vmd").is_file()
    assert main(["film", str(song), "--camera", "model", "--no-render", "--quiet", "-o", str(tmp_path / "x")]) == 2
    assert "--camera-checkpoint" in capsys.readouterr().err


@pytest.mark.parametrize(("preset", "params"), [("lstm", "16,408,584"), ("fact-ar", "34,293,768")])
def test_dry_run_of_the_baselines(tmp_path, capsys, preset, params):
    assert main(["train", "camera", "--dry-run", "--preset", preset, "-o", str(tmp_path / "r")]) == 0
    out = capsys.readouterr().out
    assert f"{params} parameters" in out and "GFLOP per 150-frame window" in out


@pytest.mark.slow
@pytest.mark.parametrize("preset", ["lstm-tiny", "fact-ar-tiny"])
def test_train_a_baseline_then_generate_and_evaluate(tmp_path, capsys, preset):
    from choreocam.pipelines.synth_dcm import synth_dcm
    from choreocam.synth.music import generate_song, write_song

    report = synth_dcm(tmp_path / "dcm", preset="tiny", seed=0)
    run = tmp_path / "run"
    assert main(["train", "camera", "--data", str(report.release_dir), "--preset", preset, "--max-steps", "2",
                 "--batch-size", "4", "-o", str(run)]) == 0
    assert "trained 2 steps" in capsys.readouterr().out
    assert (run / "previews" / "step-00000002" / "camera.vmd").is_file()
    song = tmp_path / "song.wav"
    write_song(generate_song(duration_s=6.0, seed=1, sr=22050), song)
    dance = dance_vmd(tmp_path / "d.vmd", frames=170)
    out = tmp_path / "cam.vmd"
    assert main(["camera", "generate", "--music", str(song), "--motion", str(dance), "--checkpoint", str(run),
                 "-o", str(out)]) == 0
    capsys.readouterr()
    assert read_vmd(out).is_camera_file()
    assert main(["eval", "camera", "--gt", str(report.release_dir / "Test"), "--checkpoint", str(run),
                 "--no-plots", "-o", str(tmp_path / "eval")]) == 0
    text = capsys.readouterr().out
    assert "Ground Truth" in text and "step 2" in text and (tmp_path / "eval" / "metrics.json").is_file()
