"""Genre classifier end to end: clips and spectrograms, song splits, Lightning training, checkpoints, predict, CLI.

A synthetic four-genre dataset (tests/fixtures/genre_builders.py) is built once per module; the tiny
AST learns it through :func:`train_genre_classifier` (the learning check), the ResNet baseline
trains through the same function, and the checkpoint and prediction tests reuse those runs.
"""

from __future__ import annotations

import json
import time
import warnings
from pathlib import Path

import numpy as np
import pytest
import soundfile
import torch

from choreocam.cli import genre as genre_cli
from choreocam.core.errors import ConfigError, FormatError, UsageError
from choreocam.data.genre_dataset import (
    AISTPP_GENRE_MAP,
    AISTPP_GENRE_NAMES,
    ClipSpec,
    GenreClipDataset,
    aistpp_genre,
    ast_log_mel,
    clip_bounds,
    cut_clips,
    genre_frame_vector,
    scan_genre_folders,
    split_songs,
)
from choreocam.models.genre_classifier import DEFAULT_GENRES, GenreClassifier, genre_classifier_preset
from choreocam.training.checkpoint import (
    CONFIG_FILE,
    WEIGHTS_FILE,
    clip_spec_for,
    load_genre_classifier,
    predict_genre,
)
from choreocam.training.engine import GenreTrainResult, train_genre_classifier
from tests.fixtures.genre_builders import GENRES4, build_genre_dataset, synth_genre_song

pytestmark = pytest.mark.usefixtures("one_torch_thread")

VAL_FRACTION = 0.34  # 2 of the 6 songs of every genre


@pytest.fixture(scope="module")
def data_dir(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("genres") / "data"
    build_genre_dataset(root, songs_per_genre=6, seconds=6.0, seed=0)
    return root


@pytest.fixture(scope="module")
def ast_run(data_dir, tmp_path_factory) -> tuple[GenreTrainResult, float]:
    cfg = genre_classifier_preset("tiny", backbone="ast")
    t0 = time.perf_counter()
    result = train_genre_classifier(
        cfg, data_dir=data_dir, run_dir=tmp_path_factory.mktemp("ast") / "run", epochs=12, batch_size=8,
        seed=0, accelerator="cpu", devices=1, val_fraction=VAL_FRACTION,
    )
    return result, time.perf_counter() - t0


# -- clips and spectrograms -------------------------------------------------------------------------
def test_clip_bounds_keep_a_long_remainder_and_drop_a_short_one():
    assert clip_bounds(10, clip_samples=4) == [(0, 4), (4, 8), (8, 10)]  # remainder of half a clip: kept
    assert clip_bounds(9, clip_samples=4) == [(0, 4), (4, 8)]
    assert clip_bounds(3, clip_samples=4) == [(0, 3)]  # a song shorter than a clip still gives one
    assert clip_bounds(0, clip_samples=4) == []
    assert clip_bounds(9, clip_samples=4, min_last_clip=0.0) == [(0, 4), (4, 8), (8, 9)]


def test_cut_clips_are_non_overlapping_views():
    spec = ClipSpec(clip_seconds=1.0, n_frames=100)
    y = np.arange(16000 * 3 + 9000, dtype=np.float32)
    clips = cut_clips(y, spec=spec)
    assert [len(c) for c in clips] == [16000, 16000, 16000, 9000]
    assert np.array_equal(np.concatenate(clips), y)


def test_log_mel_equals_transformers_ast_feature_extractor(rng):
    from transformers import ASTFeatureExtractor

    spec = ClipSpec(clip_seconds=2.0, n_frames=200)
    t = np.arange(32000) / 16000
    full = (0.3 * np.sin(2 * np.pi * 440 * t) + 0.05 * rng.standard_normal(t.size)).astype(np.float32)
    short = full[:20000]  # a last partial clip: fewer frames, padded
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        fe = ASTFeatureExtractor(max_length=200)
    ref = fe([full, short], sampling_rate=16000, return_tensors="np")["input_values"]
    ours = ast_log_mel([full, short], spec=spec)
    assert ours.shape == (2, 200, 128) and ours.dtype == np.float32
    np.testing.assert_allclose(ours, ref, atol=1e-4)
    pad = -spec.fbank_mean / (2 * spec.fbank_std)
    assert np.allclose(ours[1, 1 + (20000 - 400) // 160:], pad)


def test_log_mel_refuses_a_clip_shorter_than_one_frame():
    with pytest.raises(ConfigError, match="clip 1 must be 1-D with >= 400 samples"):
        ast_log_mel([np.zeros(400, np.float32), np.zeros(399, np.float32)], spec=ClipSpec())


# -- songs and splits -------------------------------------------------------------------------------
def test_scan_finds_every_song_with_folder_labels(data_dir):
    songs = scan_genre_folders(data_dir, genres=DEFAULT_GENRES)
    assert len(songs) == 24
    for s in songs:
        assert s.path.parent.name == s.genre == DEFAULT_GENRES[s.label]


def test_split_is_by_song_per_genre_and_deterministic(data_dir):
    songs = scan_genre_folders(data_dir, genres=DEFAULT_GENRES)
    train, val = split_songs(songs, val_fraction=VAL_FRACTION, seed=3)
    assert {s.path for s in train}.isdisjoint({s.path for s in val})
    assert len(train) + len(val) == len(songs)
    assert sorted(s.genre for s in val) == sorted(list(GENRES4) * 2)
    again = split_songs(songs, val_fraction=VAL_FRACTION, seed=3)
    assert again == (train, val)
    other = split_songs(songs, val_fraction=VAL_FRACTION, seed=4)
    assert other != (train, val)
    # A genre with a single song stays in train; val_fraction 0 gives no validation.
    one = [s for s in songs if s.genre == "pop"][:1] + [s for s in songs if s.genre == "house"]
    tr, va = split_songs(one, val_fraction=0.5, seed=0)
    assert [s.genre for s in va] == ["house"] * 3 and sum(s.genre == "pop" for s in tr) == 1
    assert split_songs(songs, val_fraction=0.0, seed=0)[1] == []
    with pytest.raises(ConfigError, match=r"val_fraction must be in \[0, 1\)"):
        split_songs(songs, val_fraction=1.0, seed=0)


def test_dataset_clips_carry_their_song(data_dir):
    cfg = genre_classifier_preset("tiny")
    songs = scan_genre_folders(data_dir, genres=cfg.genres)[:4]
    ds = GenreClipDataset(songs, spec=clip_spec_for(cfg))
    assert len(ds) == 12  # 6-s songs, 2-s clips
    assert ds.features.shape == (12, cfg.n_frames, cfg.n_mels)
    assert ds.song_index.tolist() == [0, 0, 0, 1, 1, 1, 2, 2, 2, 3, 3, 3]
    spec, label = ds[4]
    assert spec.shape == (cfg.n_frames, cfg.n_mels) and int(label) == songs[1].label


def test_bad_dataset_folders_raise(tmp_path):
    with pytest.raises(UsageError, match="dataset folder does not exist"):
        scan_genre_folders(tmp_path / "nope", genres=DEFAULT_GENRES)
    (tmp_path / "pop").mkdir()
    (tmp_path / "pop" / "notes.txt").write_text("not audio")
    with pytest.warns(UserWarning, match="holds no audio files"):
        with pytest.raises(UsageError, match="no audio files found"):
            scan_genre_folders(tmp_path, genres=DEFAULT_GENRES)
    (tmp_path / "HipHop").mkdir()
    with pytest.raises(UsageError, match="folder 'HipHop' is not a configured genre; expected folders named pop"):
        scan_genre_folders(tmp_path, genres=DEFAULT_GENRES)


# -- training ---------------------------------------------------------------------------------------
def test_tiny_ast_learns_the_synthetic_genres(ast_run):
    result, seconds = ast_run
    assert len(result.history) == 12
    assert [h.epoch for h in result.history] == list(range(1, 13))
    final = result.history[-1]
    assert final.val_accuracy is not None and final.val_accuracy > 0.9, result.history
    assert final.train_loss < result.history[0].train_loss
    assert {p for p in result.train_songs}.isdisjoint(result.val_songs)
    print(f"learning check: val accuracy {final.val_accuracy:.3f} after {seconds:.1f} s")


def test_checkpoint_is_self_describing(ast_run, data_dir):
    result, _ = ast_run
    assert sorted(p.name for p in result.run_dir.iterdir()) == [CONFIG_FILE, WEIGHTS_FILE]
    doc = json.loads((result.run_dir / CONFIG_FILE).read_text())
    assert doc["format"] == "choreocam.genre_classifier" and doc["format_version"] == 1
    assert doc["labels"] == list(DEFAULT_GENRES)
    assert doc["config"] == result.model.config.to_dict()
    tr = doc["training"]
    assert tr["epochs"] == 12 and tr["lr"] == 1e-4 and tr["seed"] == 0 and tr["optimizer"] == "Adam"
    assert tr["final_val_accuracy"] == result.history[-1].val_accuracy
    assert len(tr["history"]) == 12
    assert sorted(tr["val_song_files"]) == sorted(str(p.relative_to(data_dir)) for p in result.val_songs)
    assert tr["train_songs"] == 16 and tr["val_songs"] == 8


def test_checkpoint_round_trip_gives_identical_logits(ast_run):
    result, _ = ast_run
    loaded = load_genre_classifier(result.run_dir)
    assert isinstance(loaded, GenreClassifier) and not loaded.training
    assert loaded.config == result.model.config
    x = torch.randn(3, loaded.config.n_frames, loaded.config.n_mels, generator=torch.Generator().manual_seed(0))
    with torch.no_grad():
        assert torch.equal(loaded(x), result.model.eval()(x))


def test_predict_genre_on_new_songs(ast_run):
    result, _ = ast_run
    model = load_genre_classifier(result.run_dir)
    rng = np.random.default_rng(99)
    for k, genre in enumerate(GENRES4):
        y = synth_genre_song(k, seconds=5.0, sr=22050, rng=rng)  # 2.5 clips, another sample rate
        probs = predict_genre(model, y, 22050)
        assert list(probs) == list(DEFAULT_GENRES)
        assert sum(probs.values()) == pytest.approx(1.0, abs=1e-9)
        assert all(0.0 <= p <= 1.0 for p in probs.values())
        assert max(probs, key=probs.get) == genre, probs
    stereo = np.stack([y, y])
    assert predict_genre(model, stereo, 22050) == pytest.approx(predict_genre(model, y, 22050))
    with pytest.raises(ConfigError, match="shorter than one 25-ms frame"):
        predict_genre(model, np.zeros(100, np.float32), 16000)
    with pytest.raises(ConfigError, match="NaN or infinity"):
        predict_genre(model, np.full(16000, np.nan, np.float32), 16000)


def test_resnet_baseline_trains_through_the_same_function(data_dir, tmp_path):
    cfg = genre_classifier_preset("tiny", backbone="resnet")
    result = train_genre_classifier(
        cfg, data_dir=data_dir, run_dir=tmp_path / "run", epochs=8, batch_size=8, lr=1e-3, seed=0,
        accelerator="cpu", devices=1, val_fraction=VAL_FRACTION,
    )
    assert len(result.history) == 8
    assert result.history[-1].val_accuracy > 0.9, result.history
    loaded = load_genre_classifier(result.run_dir)
    assert loaded.config.backbone == "resnet"
    x = torch.randn(2, cfg.n_frames, cfg.n_mels, generator=torch.Generator().manual_seed(1))
    with torch.no_grad():
        assert torch.equal(loaded(x), result.model(x))  # BatchNorm running statistics travel too


def test_training_without_validation_songs(data_dir, tmp_path):
    result = train_genre_classifier(
        genre_classifier_preset("tiny"), data_dir=data_dir, run_dir=tmp_path / "run", epochs=1, batch_size=16,
        seed=0, accelerator="cpu", devices=1, val_fraction=0.0,
    )
    assert result.val_songs == [] and result.history[0].val_accuracy is None


def test_bad_training_inputs_raise(data_dir, tmp_path):
    cfg = genre_classifier_preset("tiny")
    kw = {"epochs": 1, "batch_size": 4, "seed": 0, "accelerator": "cpu"}
    with pytest.raises(UsageError, match="dataset folder does not exist"):
        train_genre_classifier(cfg, data_dir=tmp_path / "nope", run_dir=tmp_path / "run", **kw)
    busy = tmp_path / "busy"
    busy.mkdir()
    (busy / "old.txt").write_text("x")
    with pytest.raises(UsageError, match="run directory is not empty"):
        train_genre_classifier(cfg, data_dir=data_dir, run_dir=busy, **kw)
    with pytest.raises(UsageError, match="must not lie inside the dataset folder"):
        train_genre_classifier(cfg, data_dir=data_dir, run_dir=data_dir / "runs" / "a", **kw)
    with pytest.raises(ConfigError, match="epochs must be an integer >= 1"):
        train_genre_classifier(cfg, data_dir=data_dir, run_dir=tmp_path / "run", **{**kw, "epochs": 0})
    with pytest.raises(ConfigError, match="lr must be > 0"):
        train_genre_classifier(cfg, data_dir=data_dir, run_dir=tmp_path / "run", lr=0.0, **kw)
    narrow = genre_classifier_preset("tiny", genres=("pop", "ballet", "latin"))
    with pytest.raises(UsageError, match="folder 'house' is not a configured genre"):
        train_genre_classifier(narrow, data_dir=data_dir, run_dir=tmp_path / "run", **kw)
    assert not (tmp_path / "run").exists()  # nothing written before the inputs were checked


# -- checkpoint validation --------------------------------------------------------------------------
@pytest.fixture
def saved_copy(ast_run, tmp_path) -> Path:
    result, _ = ast_run
    dest = tmp_path / "copy"
    dest.mkdir()
    for name in (CONFIG_FILE, WEIGHTS_FILE):
        (dest / name).write_bytes((result.run_dir / name).read_bytes())
    return dest


def test_damaged_checkpoints_raise(saved_copy, tmp_path):
    with pytest.raises(UsageError, match="checkpoint folder does not exist"):
        load_genre_classifier(tmp_path / "missing")
    with pytest.raises(UsageError, match="no config.json"):
        load_genre_classifier(tmp_path)
    weights = saved_copy / WEIGHTS_FILE
    blob = weights.read_bytes()
    weights.write_bytes(blob[:-10] + b"0123456789")
    with pytest.raises(FormatError, match="checksum does not match"):
        load_genre_classifier(saved_copy)
    weights.unlink()
    with pytest.raises(UsageError, match="weights model.safetensors are missing"):
        load_genre_classifier(saved_copy)
    weights.write_bytes(blob)
    cfg_path = saved_copy / CONFIG_FILE
    doc = json.loads(cfg_path.read_text())
    cfg_path.write_text(json.dumps({**doc, "format_version": 2}))
    with pytest.raises(FormatError, match="format_version 2 is not supported"):
        load_genre_classifier(saved_copy)
    cfg_path.write_text(json.dumps({**doc, "labels": ["a", "b", "c", "d"]}))
    with pytest.raises(FormatError, match="differ from the config's genres"):
        load_genre_classifier(saved_copy)
    cfg_path.write_text(json.dumps({**doc, "config": {**doc["config"], "hidden_size": 32}, "weights": {}}))
    with pytest.raises(FormatError, match="weights do not fit the config"):
        load_genre_classifier(saved_copy)
    cfg_path.write_text("{not json")
    with pytest.raises(FormatError, match="not valid JSON"):
        load_genre_classifier(saved_copy)
    cfg_path.write_text(json.dumps({"format": "something.else"}))
    with pytest.raises(FormatError, match="not a genre classifier checkpoint"):
        load_genre_classifier(saved_copy)


# -- genre conditioning and the AIST++ map ----------------------------------------------------------
def test_genre_frame_vector():
    probs = {"pop": 0.1, "ballet": 0.6, "latin": 0.2, "house": 0.1}
    hot = genre_frame_vector(probs, 5)
    assert hot.shape == (5, 4) and hot.dtype == np.float32 and hot.flags.c_contiguous
    assert np.array_equal(hot, np.tile(np.array([0, 1, 0, 0], np.float32), (5, 1)))
    soft = genre_frame_vector(probs, 3, one_hot=False, genres=("house", "pop", "latin", "ballet"))
    np.testing.assert_allclose(soft, np.tile(np.array([0.1, 0.1, 0.2, 0.6], np.float32), (3, 1)))
    assert genre_frame_vector(probs, 0).shape == (0, 4)
    with pytest.raises(ConfigError, match="have no probability"):
        genre_frame_vector(probs, 3, genres=("pop", "tango"))
    with pytest.raises(ConfigError, match="n_frames must be an integer >= 0"):
        genre_frame_vector(probs, -1)


def test_aistpp_genre_map_covers_all_ten_codes():
    codes = {"BR", "PO", "LO", "MH", "LH", "HO", "WA", "KR", "JS", "JB"}
    assert set(AISTPP_GENRE_MAP) == codes == set(AISTPP_GENRE_NAMES)
    assert set(AISTPP_GENRE_MAP.values()) <= set(DEFAULT_GENRES)
    assert AISTPP_GENRE_MAP["HO"] == "house"
    assert all(AISTPP_GENRE_MAP[c] == "pop" for c in ("BR", "PO", "LO", "MH", "LH", "JS"))  # the paper's list
    assert aistpp_genre("mHO5") == "house"
    assert aistpp_genre("gBR_sBM_cAll_d04_mBR0_ch01") == "pop"
    assert aistpp_genre("music/mJB3.wav") == "pop"
    with pytest.raises(ConfigError, match="not an AIST\\+\\+ genre code"):
        aistpp_genre("mXX0")


# -- command line functions -------------------------------------------------------------------------
def test_cli_train_and_predict(data_dir, ast_run, tmp_path):
    text = genre_cli.train(data_dir, tmp_path / "run", backbone="ast", preset="tiny", epochs=1, batch_size=16, seed=0,
                           accelerator="cpu")
    assert "epoch 1: train loss" in text and "config.json" in text
    song = tmp_path / "song.wav"
    soundfile.write(str(song), synth_genre_song(3, seconds=4.0, sr=16000, rng=np.random.default_rng(5)), 16000)
    probs = json.loads(genre_cli.predict(song, ast_run[0].run_dir))
    assert list(probs) == list(DEFAULT_GENRES) and max(probs, key=probs.get) == "house"
    assert sum(probs.values()) == pytest.approx(1.0)


def test_cli_bad_inputs_raise_one_line_errors(data_dir, ast_run, tmp_path):
    with pytest.raises(UsageError, match="dataset folder does not exist") as err:
        genre_cli.train(tmp_path / "nope", tmp_path / "run", backbone="ast", preset="tiny", epochs=1, batch_size=4,
                        seed=0)
    assert "\n" not in str(err.value)
    with pytest.raises(ConfigError, match="unknown genre classifier preset 'huge'"):
        genre_cli.train(data_dir, tmp_path / "run", backbone="ast", preset="huge", epochs=1, batch_size=4, seed=0)
    with pytest.raises(ConfigError, match="backbone must be 'ast' or 'resnet'"):
        genre_cli.train(data_dir, tmp_path / "run", backbone="cnn", preset="tiny", epochs=1, batch_size=4, seed=0)
    with pytest.raises(UsageError, match="audio file does not exist"):
        genre_cli.predict(tmp_path / "missing.wav", ast_run[0].run_dir)
    with pytest.raises(UsageError, match="not a genre classifier checkpoint"):
        genre_cli.predict(tmp_path / "missing.wav", tmp_path)


def test_only_the_engine_imports_lightning():
    import ast as pyast

    src = Path(__file__).resolve().parents[2] / "src" / "choreocam"
    importers = set()
    for path in src.rglob("*.py"):
        for node in pyast.walk(pyast.parse(path.read_text(encoding="utf-8"))):
            names = [a.name for a in node.names] if isinstance(node, pyast.Import) else (
                [node.module or ""] if isinstance(node, pyast.ImportFrom) else []
            )
            if any(n.split(".")[0] in ("lightning", "pytorch_lightning") for n in names):
                importers.add(path.relative_to(src).as_posix())
    assert importers == {"training/engine.py"}
