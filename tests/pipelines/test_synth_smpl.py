"""Tests of choreocam.pipelines.synth_smpl: synthetic AIST++ and ChoreoSpectrum3D datasets read back by the loaders."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import soundfile

from choreocam.audio.aistpp import aistpp_music_bpm, parse_aistpp_name
from choreocam.core.errors import ConfigError
from choreocam.data.aistpp import (
    AistppWindowDataset,
    aistpp_sequences,
    aistpp_window_count,
    check_aistpp,
    read_aistpp_motion,
)
from choreocam.data.choreospectrum import (
    ChoreoSpectrumDataset,
    check_choreospectrum,
    choreospectrum_sequences,
    read_choreospectrum_sequence,
)
from choreocam.data.representations import decode_enchantdance219
from choreocam.geometry.smpl import smpl_forward_kinematics
from choreocam.pipelines.synth_smpl import AISTPP_TEST_MUSIC, synth_aistpp, synth_choreospectrum, synth_genre_of


@pytest.fixture(scope="module")
def aistpp(tmp_path_factory: pytest.TempPathFactory):
    root = tmp_path_factory.mktemp("aistpp") / "ds"
    return synth_aistpp(root, preset="tiny", seed=7, genres=["BR", "gHO"], sr=16000)


@pytest.fixture(scope="module")
def choreo(tmp_path_factory: pytest.TempPathFactory):
    root = tmp_path_factory.mktemp("cs") / "ds"
    return synth_choreospectrum(root, preset="tiny", seed=7, genres=["KR", "JB"], sr=8000)


def test_aistpp_layout_names_and_splits(aistpp) -> None:
    root = aistpp.root
    assert (root / "ignore_list.txt").is_file()
    for split in ("train", "val", "test"):
        assert (root / "splits" / f"crossmodal_{split}.txt").is_file()
    assert aistpp.splits["val"] and aistpp.splits["test"]
    music = {sp: {parse_aistpp_name(n).music_id for n in aistpp.splits[sp]} for sp in aistpp.splits}
    assert music["test"] == music["val"] == {"mBR0", "mHO5"} == {f"m{g}{AISTPP_TEST_MUSIC[g]}" for g in ("BR", "HO")}
    assert not music["train"] & music["test"]
    assert all(n.endswith("_ch02") for n in aistpp.splits["test"])
    assert all(n.endswith("_ch01") for n in aistpp.splits["val"])
    names = [n for sp in aistpp.splits.values() for n in sp]
    assert len(names) == len(set(names)) == len(list((root / "motions").glob("*.pkl")))
    for n in names:
        assert parse_aistpp_name(n).genre == aistpp.genres[n]
    # the ignore list names one train sequence, and the reader drops it
    assert len(aistpp.ignored) == 1 and aistpp.ignored[0] in aistpp.splits["train"]
    train = aistpp_sequences(root, "train")
    assert aistpp.ignored[0] not in train and len(train) == len(aistpp.splits["train"]) - 1
    assert aistpp_sequences(root, "test") == list(aistpp.splits["test"])


def test_aistpp_motions_read_back_in_metres_on_the_floor(aistpp) -> None:
    for name in aistpp.splits["test"] + aistpp.splits["val"]:
        m = read_aistpp_motion(aistpp.root / "motions" / f"{name}.pkl")
        assert m.n_frames == aistpp.frames[name] >= 6 * 60
        assert 80.0 <= m.scaling <= 100.0 and np.abs(m.trans).max() > 10.0  # stored in scaled units
        joints = smpl_forward_kinematics(m.poses, m.trans, scaling=m.scaling)
        assert np.isfinite(joints).all()
        assert -0.01 < joints[..., 1].min() < 0.1 and 1.3 < joints[:, 15, 1].max() < 1.9  # floor and head height


def test_aistpp_music_files_match_ids_tempo_and_length(aistpp) -> None:
    for music_id, (style, bpm, seconds) in aistpp.music.items():
        wav = aistpp.root / "music" / f"{music_id}.wav"
        info = soundfile.info(str(wav))
        assert info.samplerate == 16000 and abs(info.duration - seconds) < 1e-3
        assert bpm == aistpp_music_bpm(music_id)
        assert style == ("house" if music_id.startswith("mHO") else "hiphop")
    for name, frames in aistpp.frames.items():
        assert frames / 60.0 <= aistpp.music[parse_aistpp_name(name).music_id][2] + 1e-9


def test_aistpp_checker_and_window_dataset_accept_it(aistpp) -> None:
    report = check_aistpp(aistpp.root)
    assert report.ok, report.errors
    ds = AistppWindowDataset(aistpp.root, split="test", protocol="enchantdance")
    expected = sum(aistpp_window_count(aistpp.frames[n], protocol="enchantdance",
                                       audio_seconds=aistpp.music[parse_aistpp_name(n).music_id][2])
                   for n in aistpp.splits["test"])
    assert len(ds) == expected > 0


def test_aistpp_is_deterministic(tmp_path: Path) -> None:
    a = synth_aistpp(tmp_path / "a", seed=3, genres=["PO"], sr=8000)
    b = synth_aistpp(tmp_path / "b", seed=3, genres=["PO"], sr=8000)
    c = synth_aistpp(tmp_path / "c", seed=4, genres=["PO"], sr=8000)
    files = sorted(p.relative_to(a.root) for p in a.root.rglob("*") if p.is_file())
    assert files == sorted(p.relative_to(b.root) for p in b.root.rglob("*") if p.is_file())
    for f in files:
        assert (a.root / f).read_bytes() == (b.root / f).read_bytes(), f
    name = a.splits["test"][0]
    assert (a.root / "motions" / f"{name}.pkl").read_bytes() != (c.root / "motions" / f"{name}.pkl").read_bytes()


def test_aistpp_minutes_scales_the_train_set(tmp_path: Path) -> None:
    r = synth_aistpp(tmp_path / "m", minutes=1.0, seed=0, genres=["LO"], sr=8000)
    assert 45.0 < r.motion_seconds < 80.0, r.motion_seconds
    assert len(r.splits["train"]) >= 6


def test_music_style_sets_every_songs_style_and_keeps_the_tempos(tmp_path: Path) -> None:
    r = synth_aistpp(tmp_path / "a", seed=3, genres=["HO", "KR"], sr=8000, music_style="funk")
    assert {style for style, _, _ in r.music.values()} == {"funk"}
    assert all(bpm == aistpp_music_bpm(mid) for mid, (_, bpm, _) in r.music.items())
    c = synth_choreospectrum(tmp_path / "c", seed=3, genres=["JB"], sr=8000, music_style="edm")
    assert {style for style, _, _ in c.music.values()} == {"edm"}
    own = synth_choreospectrum(tmp_path / "d", seed=3, genres=["JB"], sr=8000)
    assert {style for style, _, _ in own.music.values()} == {"ballad"}


def test_choreospectrum_layout_reads_back(choreo) -> None:
    root = choreo.root
    assert choreospectrum_sequences(root, "train") == list(choreo.splits["train"])
    assert choreospectrum_sequences(root, "test") == list(choreo.splits["test"])
    assert not {n.rsplit("_", 1)[0] for n in choreo.splits["train"]} & {n.rsplit("_", 1)[0] for n in
                                                                        choreo.splits["test"]}
    for name in choreo.splits["train"] + choreo.splits["test"]:
        motion, feats = read_choreospectrum_sequence(root, name)
        assert motion.shape == (200, 219) and feats.shape == (200, 35)
        frames = decode_enchantdance219(motion)
        rot = np.asarray(frames.rotations, dtype=np.float64)
        np.testing.assert_allclose(rot @ np.swapaxes(rot, -1, -2), np.broadcast_to(np.eye(3), rot.shape), atol=1e-5)
        joints = smpl_forward_kinematics(rot, np.asarray(frames.translation), rotation_format="matrix")
        assert joints[..., 1].min() > -0.01
        assert synth_genre_of(name) in (7, 9) and name.startswith(("gKR_", "gJB_"))
    assert check_choreospectrum(root).ok
    ds = ChoreoSpectrumDataset(root, split="train", genre_of=synth_genre_of)
    assert len(ds) == len(choreo.splits["train"])


def test_choreospectrum_features_beat_column_follows_the_tempo(tmp_path: Path) -> None:
    r = synth_choreospectrum(tmp_path / "b", seed=1, genres=["HO"], feature_kind="bailando438", sr=8000)
    name = r.splits["train"][0]
    _, feats = read_choreospectrum_sequence(r.root, name)
    assert feats.shape == (200, 438)
    beats = np.nonzero(feats[:, 53])[0]
    bpm = r.music[name.rsplit("_", 1)[0]][1]
    assert len(beats) >= 5
    period = 20 * 60 / bpm  # frames per beat; librosa's tracker may lock onto half the tempo
    assert min(abs(np.median(np.diff(beats)) - k * period) for k in (1, 2)) <= 1.5


@pytest.mark.parametrize(("call", "kwargs", "match"), [
    (synth_aistpp, {"preset": "huge"}, "preset 'huge' is unknown"),
    (synth_aistpp, {"genres": ["XX"]}, "unknown genre 'XX'"),
    (synth_aistpp, {"genres": []}, "genres is empty"),
    (synth_aistpp, {"minutes": -1}, "minutes = -1"),
    (synth_aistpp, {"seed": -1}, "seed = -1"),
    (synth_choreospectrum, {"feature_kind": "jukebox"}, "feature_kind 'jukebox'"),
    (synth_choreospectrum, {"minutes": 0}, "minutes = 0"),
    (synth_aistpp, {"music_style": "polka"}, "music_style: unknown style 'polka'"),
    (synth_choreospectrum, {"music_style": "polka"}, "music_style: unknown style 'polka'"),
])
def test_bad_inputs_raise_config_error(tmp_path: Path, call, kwargs: dict, match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        call(tmp_path / "x", **kwargs)


def test_refuses_a_non_empty_folder_and_bad_names(tmp_path: Path) -> None:
    (tmp_path / "full").mkdir()
    (tmp_path / "full" / "keep.txt").write_text("x")
    with pytest.raises(ConfigError, match="is not empty"):
        synth_aistpp(tmp_path / "full", genres=["BR"])
    assert (tmp_path / "full" / "keep.txt").read_text() == "x"
    with pytest.raises(ConfigError, match="not a synthetic dataset name"):
        synth_genre_of("BR_song000_clip00")
