"""Tests of choreocam.pipelines.motion_library (the library build) and choreocam.pipelines.library_dance."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import soundfile

from choreocam.core.errors import ConfigError, UsageError
from choreocam.data.aistpp import write_aistpp_motion, write_aistpp_splits
from choreocam.geometry.smpl import SMPL_PELVIS_REST, smpl_forward_kinematics
from choreocam.pipelines.library_dance import library_genre, song_library_dance
from choreocam.pipelines.motion_library import build_motion_library, library_info, motion_tempo
from choreocam.synth.motion_library import read_motion_library
from tests.synth._library import small_library, source_arrays

TRAIN = ["gPO_sBM_cAll_d10_mPO1_ch01", "gPO_sBM_cAll_d11_mPO3_ch02", "gBR_sBM_cAll_d04_mBR2_ch01"]
TEST = ["gPO_sBM_cAll_d12_mPO2_ch03"]


@pytest.fixture(scope="module")
def aist(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("lib") / "aistpp"
    (root / "motions").mkdir(parents=True)
    for k, name in enumerate(TRAIN + TEST):
        bpm = 80.0 + 10 * int(name.split("_")[4][-1])
        poses, pelvis = source_arrays(bpm, seconds=12.0, arm=0.1 * k, phase=0.1 + 0.05 * k)
        write_aistpp_motion(root / "motions" / f"{name}.pkl", smpl_poses=poses.reshape(-1, 72),
                            smpl_trans=pelvis - SMPL_PELVIS_REST, smpl_scaling=1.0)
    write_aistpp_splits(root, train=TRAIN, test=TEST, ignore=[])
    return root


def test_build_from_aistpp_takes_the_training_split_reproducibly(aist, tmp_path):
    a = build_motion_library(aist, tmp_path / "a.safetensors")
    b = build_motion_library(aist, tmp_path / "b.safetensors")
    assert a.path.read_bytes() == b.path.read_bytes()
    lib = read_motion_library(a.path)
    assert [s.name for s in lib.sequences] == TRAIN  # never the test dance
    assert lib.genres == ("BR", "PO") and lib.meta["split"] == "train"
    assert "CC BY 4.0" in lib.meta["license"]
    assert [s.bpm for s in lib.sequences] == [90.0, 110.0, 100.0]  # the music ids' tempi
    # the floor is at 0: planted ankles at the planted-ankle height
    j = np.asarray(smpl_forward_kinematics(_poses(lib), lib.trans.astype(np.float64)))
    assert abs(np.percentile(j[:, [7, 8], 1].min(axis=1), 5) - 0.09) < 0.01
    assert "3 sequences" in a.summary() and "MB" in a.summary()
    assert "| PO |" in library_info(a.path)
    every = build_motion_library(aist, tmp_path / "all.safetensors", split="all")
    assert len(every.library.sequences) == 4


def _poses(lib) -> np.ndarray:  # noqa: ANN001
    full = np.zeros((lib.poses.shape[0], 24, 3))
    full[:, list(lib.joints)] = lib.poses.astype(np.float64)
    return full


def test_build_from_npz_files_estimates_the_tempo(tmp_path):
    from choreocam.convert.smpl_export import smpl_to_amass_npz

    folder = tmp_path / "mine"
    folder.mkdir()
    for k, bpm in enumerate((100.0, 124.0)):
        poses, pelvis = source_arrays(bpm, seconds=15.0, fps=30.0, arm=0.1 * k)
        smpl_to_amass_npz((poses, pelvis), folder / f"take{k}.npz", fps=30.0)
    res = build_motion_library(folder, tmp_path / "mine.safetensors", genre="waltz")
    assert res.library.genres == ("waltz",)
    assert [round(s.bpm) for s in res.library.sequences] == [100, 124]
    fixed = build_motion_library(folder, tmp_path / "fixed.safetensors", bpm=120.0)
    assert [s.bpm for s in fixed.library.sequences] == [120.0, 120.0]


def test_motion_tempo_known_answer():
    for bpm in (96.0, 128.0):
        poses, pelvis = source_arrays(bpm, seconds=20.0)
        j = np.asarray(smpl_forward_kinematics(poses, pelvis))
        assert motion_tempo(j, 60.0) == pytest.approx(bpm, rel=0.03)


def test_build_bad_input(aist, tmp_path):
    with pytest.raises(UsageError, match="not a folder"):
        build_motion_library(tmp_path / "nope", tmp_path / "x.safetensors")
    with pytest.raises(UsageError, match=r"-o must end in \.safetensors"):
        build_motion_library(aist, tmp_path / "x.npz")
    with pytest.raises(UsageError, match="--split must be one of"):
        build_motion_library(aist, tmp_path / "x.safetensors", split="dev")
    (tmp_path / "empty").mkdir()
    with pytest.raises(UsageError, match="no .npz file"):
        build_motion_library(tmp_path / "empty", tmp_path / "x.safetensors")
    out = tmp_path / "exists.safetensors"
    out.write_bytes(b"x")
    with pytest.raises(UsageError, match="exists"):
        build_motion_library(aist, out)


def test_library_genre():
    lib = small_library()
    assert library_genre("gPO", lib) == "PO"
    assert library_genre("pop", lib) == "PO" and library_genre("Break", lib) == "BR"
    assert library_genre("any", lib) is None
    assert library_genre("auto", lib) is None
    assert library_genre("auto", lib, genre_probs={"pop": 0.7, "house": 0.3}) == "PO"
    assert library_genre("auto", lib, genre_probs={"house": 0.9}) is None  # the library has no HO
    assert library_genre("auto", lib, genre_probs={"latin": 0.9}) is None
    with pytest.raises(ConfigError, match="no genre 'HO'"):
        library_genre("HO", lib)


def test_song_library_dance_and_a_song_without_beats(tmp_path):
    from choreocam.synth.music import generate_song, write_song

    song = tmp_path / "song.wav"
    write_song(generate_song(duration_s=12.0, seed=1, style="pop", bpm=112.0), song)
    lib = small_library()
    dance, _ = song_library_dance(song, library=lib, seed=2, fps=30.0)
    assert dance.n_frames == pytest.approx(12.0 * 30, abs=2)
    silent = tmp_path / "silent.wav"
    soundfile.write(silent, np.zeros(16000 * 3, np.float32), 16000)
    with pytest.raises(ConfigError, match="no beat found"):
        song_library_dance(silent, library=lib)
