"""``train dance-vae`` / ``train dance`` and ``dance generate`` as plain functions (tiny presets, a few steps,
a tiny synthetic ChoreoSpectrum3D folder of two genres)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from choreocam.convert.smpl_export import read_amass_npz
from choreocam.core.errors import ChoreocamError, ConfigError, UsageError
from choreocam.data.choreospectrum import write_choreospectrum_sequence, write_choreospectrum_split
from choreocam.data.representations import encode_enchantdance219
from choreocam.formats.vmd import read_vmd
from choreocam.synth.music import generate_song, write_song
from choreocam.training.dance_run import dance_generate, load_dance_model, train_dance
from choreocam.training.dance_tasks import DanceLatentModel

KW = dict(layout="synthetic", music_features="fact35", devices=1, precision="32", max_steps=2, max_minutes=None,
          batch_size=2, resume=False, dry_run=False, seed=0)


@pytest.fixture(scope="module")
def data(tmp_path_factory) -> Path:
    """A folder in the layout `choreocam data synth --layout choreospectrum` writes (synthetic names, 35-d
    features), built directly with smooth motion and random features (the writer itself is tested elsewhere)."""
    root = tmp_path_factory.mktemp("cs3d")
    g = np.random.default_rng(1)
    splits = {"train": [], "test": []}
    for i, genre in enumerate(["HO", "BR", "HO", "BR", "PO"]):
        t = np.arange(200)[:, None, None] / 20.0
        poses = 0.3 * np.sin(2 * t + g.uniform(0, 6, (1, 24, 3)))
        trans = np.concatenate([0.2 * np.sin(t[:, 0]), 0.9 + 0 * t[:, 0], 0.1 * np.cos(t[:, 0])], axis=1)
        name = f"g{genre}_song{i:03d}_clip00"
        write_choreospectrum_sequence(root, name, motion_219=encode_enchantdance219(poses, trans).astype(np.float32),
                                      features=g.normal(size=(200, 35)).astype(np.float32))
        splits["test" if i == 4 else "train"].append(name)
    for split, names in splits.items():
        write_choreospectrum_split(root, split, names)
    return root


@pytest.fixture(scope="module")
def song(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("song") / "song.wav"
    write_song(generate_song(style="pop", bpm=120, duration_s=6.0, seed=2), path)
    return path


def test_dry_runs_print_parameters_and_flops():
    text = train_dance("dance", None, Path("unused"), preset="tiny", **{**KW, "dry_run": True})
    assert "Dance VAE" in text and "latent denoiser" in text and "GFLOP per 240-frame window" in text
    text = train_dance("dance-vae", None, Path("unused"), preset="paper", **{**KW, "dry_run": True,
                                                                            "layout": "choreospectrum"})
    assert "18,009,563 parameters" in text and "200-frame window" in text
    text = train_dance("dance", None, Path("unused"), preset="edge", **{**KW, "dry_run": True, "layout": "aistpp"})
    assert "EDGE denoiser" in text and "150-frame window" in text


def test_two_stages_then_generate_each_format(tmp_path, data, song):
    run = tmp_path / "run"
    text = train_dance("dance", data, run, preset="tiny", **KW)
    assert "Dance VAE: trained 2 steps" in text and "latent diffusion: trained 2 steps" in text
    loaded = load_dance_model(run)
    assert isinstance(loaded.model, DanceLatentModel) and loaded.fps == 20 and loaded.window == 200
    assert loaded.music_features == "fact35"
    with pytest.warns(UserWarning, match="unconditional"):
        out = dance_generate(song, run, tmp_path / "dance.npz", seconds=4.0, steps=3, seed=1)
    assert "4.0 s of dance at 20 fps" in out
    npz = read_amass_npz(tmp_path / "dance.npz")
    assert npz.rotations.shape == (80, 24, 3, 3)
    from choreocam.cli.main import main

    assert main(["dance", "generate", "--music", str(song), "--checkpoint", str(run), "--genre", "house",
                 "--seconds", "2", "--steps", "2", "-o", str(tmp_path / "dance.vmd")]) == 0
    assert len(read_vmd(tmp_path / "dance.vmd").bones) > 0
    # film --dance-model: the run's dance, generated for the whole song, starting at the music offset
    import json

    assert main(["film", str(song), "-o", str(tmp_path / "film"), "--dance-model", str(run), "--genre", "pop",
                 "--music-offset", "15", "--no-render", "--quiet"]) == 0
    report = json.loads((tmp_path / "film" / "report.json").read_text())
    assert report["dance"]["dance"] == "model" and "EnchantDance" in report["dance"]["summary"]
    film_dance = read_vmd(tmp_path / "film" / "dance.vmd")
    assert film_dance.bones["frame"].min() == 15 and film_dance.bones["frame"].max() >= 15 + 6 * 30 - 8
    # the same run again: the diffusion stage exists, so a second `train dance` refuses to overwrite it
    with pytest.raises(UsageError, match="not empty"):
        train_dance("dance", data, run, preset="tiny", **KW)
    # resume continues the diffusion stage on top of the trained VAE
    text = train_dance("dance", data, run, preset="tiny", **{**KW, "resume": True, "max_steps": 3})
    assert "latent diffusion: trained 1 steps (now at step 3)" in text and "Dance VAE" not in text


def test_a_local_latent_and_prediction_from_the_command_line(tmp_path, data, song):
    run = tmp_path / "run"
    text = train_dance("dance", data, run, preset="tiny", latent_tokens=8, latent_layout="local", prediction="x0",
                       **KW)
    assert "latent diffusion: trained 2 steps" in text
    loaded = load_dance_model(run)
    vae, den = loaded.model.vae.config, loaded.model.denoiser.config
    assert (vae.n_latent_tokens, vae.latent_layout) == (8, "local") and den.n_latent_tokens == 8
    assert den.prediction == "x0"
    with pytest.warns(UserWarning, match="unconditional"):
        assert "2.0 s of dance" in dance_generate(song, run, tmp_path / "d.npz", seconds=2.0, steps=2, seed=0)
    assert den.latent_frames == loaded.window == 200  # each latent token at its segment's music position
    assert den.latent_music  # with its segment's mean music token
    text = train_dance("dance", None, Path("unused"), preset="tiny", latent_tokens=8, latent_layout="local",
                       **{**KW, "dry_run": True})  # FLOPs on the meta device, with the local masks
    assert "Dance VAE" in text and "latent denoiser" in text
    with pytest.raises(UsageError, match="holds a trained Dance VAE, whose latent is fixed"):
        train_dance("dance", data, tmp_path / "run", preset="tiny", latent_tokens=4, **{**KW, "resume": True})
    with pytest.raises(UsageError, match="--latent-layout must be global or local"):
        train_dance("dance-vae", data, tmp_path / "r2", preset="tiny", latent_layout="temporal", **KW)
    with pytest.raises(UsageError, match="--latent-tokens must be a positive integer"):
        train_dance("dance-vae", data, tmp_path / "r2", preset="tiny", latent_tokens=0, **KW)
    with pytest.raises(UsageError, match="EDGE has no latent"):
        train_dance("dance", data, tmp_path / "r2", preset="edge-tiny", latent_layout="local", **KW)
    with pytest.raises(UsageError, match="--prediction must be eps, v or x0"):
        train_dance("dance", data, tmp_path / "r2", preset="tiny", prediction="score", **KW)
    with pytest.raises(UsageError, match="EDGE always predicts x0"):
        train_dance("dance", data, tmp_path / "r2", preset="edge-tiny", prediction="v", **KW)
    with pytest.raises(UsageError, match="applies to the diffusion stage"):
        train_dance("dance-vae", data, tmp_path / "r2", preset="tiny", prediction="v", **KW)
    from choreocam.cli.main import main

    assert main(["train", "dance", "--dry-run", "--preset", "tiny", "--prediction", "v", "-o",
                 str(tmp_path / "r3")]) == 0


@pytest.mark.slow
def test_vae_only_run_then_diffusion_on_top(tmp_path, data):
    run = tmp_path / "run"
    assert "Dance VAE: trained 2 steps" in train_dance("dance-vae", data, run, preset="tiny", **KW)
    with pytest.raises(UsageError, match="holds only a trained Dance VAE"):
        load_dance_model(run)
    text = train_dance("dance", data, run, preset="tiny", **KW)
    assert "Dance VAE" not in text.split("\n", 1)[1] and "latent diffusion: trained 2 steps" in text
    loaded = load_dance_model(run)
    assert loaded.step == 2
    den = loaded.model.denoiser  # the music is standardised with the training set's statistics (N(0, 1) here)
    assert den.config.music_norm and den.music_stats_set
    assert float(den.music_mean.abs().max()) < 0.25 and 0.75 < float(den.music_std.min()) <= float(
        den.music_std.max()) < 1.25


def test_bad_inputs(tmp_path, data, song):
    with pytest.raises(UsageError, match="--preset must be one of"):
        train_dance("dance", data, tmp_path / "r", preset="huge", **KW)
    with pytest.raises(UsageError, match="EDGE has no VAE stage"):
        train_dance("dance-vae", data, tmp_path / "r", preset="edge", **KW)
    with pytest.raises(UsageError, match="use --layout aistpp"):
        train_dance("dance", data, tmp_path / "r", preset="edge-tiny", **KW)
    with pytest.raises(UsageError, match="--layout must be one of"):
        train_dance("dance", data, tmp_path / "r", preset="tiny", **{**KW, "layout": "bvh"})
    with pytest.raises(UsageError, match="music features are 35-d, not bailando438"):
        train_dance("dance", data, tmp_path / "r", preset="tiny", **{**KW, "music_features": "bailando438"})
    with pytest.raises(UsageError, match="neither a synthetic AIST"):
        train_dance("dance", tmp_path, tmp_path / "r", preset="tiny", **KW)
    with pytest.raises(UsageError, match="--max-steps or --max-minutes"):
        train_dance("dance", data, tmp_path / "r", preset="tiny", **{**KW, "max_steps": None})
    with pytest.raises(UsageError, match="-o must end in"):
        dance_generate(song, tmp_path, tmp_path / "dance.fbx")
    with pytest.raises(UsageError, match="does not exist"):
        dance_generate(song, tmp_path / "nothing", tmp_path / "dance.bvh")
    with pytest.raises(ConfigError, match=r"--seconds must be in \(0, 36000\] seconds"):
        dance_generate(song, tmp_path, tmp_path / "dance.bvh", seconds=-1.0)


def test_main_turns_errors_into_one_line(tmp_path, song, capsys):
    from choreocam.cli.main import main

    assert main(["dance", "generate", "--music", str(song), "--checkpoint", str(tmp_path / "nothing"),
                 "-o", str(tmp_path / "d.bvh")]) == 2
    err = capsys.readouterr().err
    assert "does not exist" in err and "Traceback" not in err and len(err.strip().splitlines()) == 1
    assert main(["train", "dance", "--dry-run", "--preset", "tiny", "-o", str(tmp_path / "r")]) == 0
    assert "latent denoiser" in capsys.readouterr().out


def test_the_vae_trains_on_an_aistpp_folder_without_music(tmp_path):
    """AIST++ annotations come without the AIST Dance DB songs: the VAE stage needs the motion only."""
    import shutil

    from tests.data.test_aistpp import _write

    root = tmp_path / "aistpp"
    _write(root, np.random.default_rng(0))
    shutil.rmtree(root / "music")
    kw = {**KW, "layout": "aistpp", "batch_size": 2}
    with pytest.warns(UserWarning, match="no music folder .* the VAE trains on the motion alone"):
        text = train_dance("dance-vae", root, tmp_path / "run", preset="tiny", **kw)
    assert "Dance VAE: trained 2 steps" in text
    with pytest.raises(ChoreocamError, match=r"mBR0\.wav: music file of .* does not exist"):
        train_dance("dance", root, tmp_path / "run2", preset="tiny", **kw)  # the diffusion stage needs the songs
