from __future__ import annotations

import json

import numpy as np
import pytest

from choreocam.cli.main import main
from choreocam.convert.bvh_export import bvh_joint_positions
from choreocam.convert.mannequin import build_mannequin, write_mannequin
from choreocam.convert.mmd_playback import bake_motion, sample_camera_track
from choreocam.core.errors import ConfigError, UsageError
from choreocam.formats.bvh import read_bvh
from choreocam.formats.vmd import read_vmd
from choreocam.pipelines.film import FILM_OUTPUTS, FilmOptions, analyse_song, demo, film, phrase_sections
from choreocam.synth.music import generate_song, write_song
from tests.fixtures.render_builders import dance_vmd, front_camera
from tests.render.video_probe import video_info

SMALL = {"width": 160, "height": 90}


@pytest.fixture(scope="module")
def song(tmp_path_factory):
    path = tmp_path_factory.mktemp("song") / "song.wav"
    write_song(generate_song(duration_s=10.0, seed=3, style="pop", bpm=120, sr=22050), path)
    return path


@pytest.mark.usefixtures("gl")
def test_demo_writes_every_file(tmp_path):
    result = demo(tmp_path / "out", seconds=8.0, options=FilmOptions(seed=1, **SMALL))
    names = {p.name for p in (tmp_path / "out").iterdir()}
    assert names == {"song.wav", *FILM_OUTPUTS}
    report = json.loads((tmp_path / "out" / "report.json").read_text())
    assert report == json.loads(json.dumps(result.report))
    cam = report["camera"]
    assert cam["n_shots"] >= 2 and cam["dancer_missing_rate"] < 0.01
    assert set(report["timings_seconds"]) >= {"music", "dance", "playback", "director", "export", "preview"}
    assert report["generated_song"]["style"] == "pop"
    frames, seconds, meta = video_info(tmp_path / "out" / "preview.mp4")
    n = report["dance"]["frames"]
    assert abs(frames - n) <= 1 and meta["size"] == (320, 90) and meta["audio_codec"] == "aac"
    # the camera replays; the cuts of the report are the VMD's cuts
    motion = read_vmd(tmp_path / "out" / "camera.vmd")
    assert sample_camera_track(motion).pose.eye.shape[0] >= n - 1
    starts = np.unique(motion.cameras["frame"])
    assert all(c in starts and c - 1 in starts for c in cam["cut_frames"])
    with pytest.raises(UsageError, match="already exist; use --force"):
        demo(tmp_path / "out", seconds=8.0, options=FilmOptions(seed=1, render=False))
    demo(tmp_path / "out", seconds=8.0, options=FilmOptions(seed=1, render=False, force=True))


def test_film_a_given_dance_on_a_given_model(tmp_path, song):
    dance = dance_vmd(tmp_path / "d.vmd", frames=240)
    model = tmp_path / "m.pmx"
    write_mannequin(model)
    res = film(song, tmp_path / "out", dance=dance, model=model, options=FilmOptions(music_offset=15, render=False))
    out = tmp_path / "out"
    assert (out / "dance.vmd").read_bytes() == dance.read_bytes()
    assert not (out / "model.pmx").exists() and not (out / "preview.mp4").exists()
    assert res.report["song"]["music_offset_frames"] == 15 and res.report["dance"]["frames"] == 241
    bvh = read_bvh(out / "dance.bvh")
    baked = bake_motion(build_mannequin(), read_vmd(dance), n_frames=241)
    index = {j.name: k for k, j in enumerate(bvh.joints)}
    pos = bvh_joint_positions(bvh)[:, [index[n] for n in baked.bone_names]] / 0.08
    np.testing.assert_allclose(pos, baked.positions, atol=2e-3)


def test_the_music_offset_moves_the_beats(song):
    plain = analyse_song(song)
    late = analyse_song(song, offset=40)
    assert late.n_frames == plain.n_frames + 40
    np.testing.assert_array_equal(late.beats.beat_frames, plain.beats.beat_frames + 40)
    assert late.phrase_frames[0] == 0 and 40 in late.phrase_frames
    sections = phrase_sections(late)
    assert sections[0][0] == 0 and sections[-1][1] == pytest.approx((late.n_frames - 1) / 30)
    assert all(0 <= e <= 1 for _, _, e in sections)


def test_film_errors(tmp_path, song):
    cam = front_camera(tmp_path / "c.vmd")
    with pytest.raises(ConfigError, match="not a dance motion"):
        film(song, tmp_path / "o", dance=cam, options=FilmOptions(render=False))
    with pytest.raises(UsageError, match="song does not exist"):
        film(tmp_path / "none.wav", tmp_path / "o")
    with pytest.raises(ConfigError, match="music offset must be a whole number"):
        FilmOptions(music_offset=1.5)
    out = tmp_path / "o3"
    out.mkdir()
    own = dance_vmd(out / "dance.vmd", frames=60)
    with pytest.raises(UsageError, match="dance.vmd: output would overwrite the input file"):
        film(song, out, dance=own, options=FilmOptions(render=False, force=True))
    assert own.is_file()


def test_camera_generate_command(tmp_path, song, capsys):
    dance = dance_vmd(tmp_path / "d.vmd", frames=240)
    out = tmp_path / "cam.vmd"
    assert main(["camera", "generate", "--music", str(song), "--motion", str(dance), "-o", str(out)]) == 0
    assert "camera keys" in capsys.readouterr().out
    motion = read_vmd(out)
    assert motion.is_camera_file() and np.all(motion.cameras["fov"] == np.round(motion.cameras["fov"]))
    assert main(["camera", "generate", "--music", str(song), "--motion", str(dance), "--director", "learned",
                 "-o", str(out)]) == 2
    assert "must be one of classic" in capsys.readouterr().err


def test_film_command_no_render(tmp_path, song, capsys):
    out = tmp_path / "f"
    assert main(["film", str(song), "--no-render", "--quiet", "--seed", "2", "-o", str(out)]) == 0
    text = capsys.readouterr().out
    assert "wrote camera.vmd" in text and "shots" in text
    assert main(["film", str(song), "--no-render", "--quiet", "-o", str(out)]) == 2
    assert "already exist" in capsys.readouterr().err


def test_director_knobs_from_the_command_line():
    from choreocam.cli.film import director_config

    cfg = director_config(seed=4, shots_per_minute=30, intensity=0.0, shot_mix="full=2, medium=1")
    assert cfg.seed == 4 and cfg.mean_shot_seconds == 2.0 and cfg.motion_intensity == 0.0
    assert cfg.size_mix == (0.0, 2.0, 1.0, 0.0, 0.0) and cfg.min_shot_seconds <= 1.0
    with pytest.raises(UsageError, match="unknown shot size 'wide'"):
        director_config(seed=0, shot_mix="wide=1")
    with pytest.raises(UsageError, match="--shots-per-minute must be in 1..60"):
        director_config(seed=0, shots_per_minute=100)


def test_camera_knobs_change_the_cut_rate(tmp_path, song, capsys):
    dance = dance_vmd(tmp_path / "d.vmd", frames=290)
    rates = []
    for spm in ("8", "30"):
        out = tmp_path / f"cam{spm}.vmd"
        assert main(["camera", "generate", "--music", str(song), "--motion", str(dance), "--shots-per-minute", spm,
                     "--intensity", "0", "-o", str(out)]) == 0
        from choreocam.formats.vmd import camera_cuts

        rates.append(len(camera_cuts(read_vmd(out).cameras)))
    capsys.readouterr()
    assert rates[1] > rates[0]
