"""Tests of choreocam.pipelines.aistpp_standin: stand-in songs for AIST++ motions, on beat with the motion."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import soundfile

from choreocam.audio.aistpp import aistpp_music_bpm
from choreocam.audio.beats import beats
from choreocam.audio.io import load_audio
from choreocam.core.errors import ConfigError, FormatError, UsageError
from choreocam.data.aistpp import (
    STANDIN_FORMAT,
    AistppWindowDataset,
    aistpp_music_path,
    check_aistpp,
    read_standin_marker,
    write_aistpp_motion,
    write_aistpp_splits,
)
from choreocam.pipelines.aistpp_standin import aistpp_sequence_phases, envelope_phase, make_aistpp_standin_music

#: (sequence, first beat in s): the motion's speed falls to zero at phase + k·T exactly
SEQUENCES = {"gBR_sBM_cAll_d04_mBR0_ch01": 0.30, "gBR_sBM_cAll_d05_mBR0_ch02": 0.55,
             "gHO_sBM_cAll_d19_mHO5_ch01": 0.10, "gHO_sBM_cAll_d20_mHO1_ch02": 0.25,
             "gJB_sBM_cAll_d08_mJB5_ch01": 0.20}
SECONDS = 9.0


def _motion(phase: float, bpm: float, seconds: float = SECONDS) -> tuple[np.ndarray, np.ndarray]:
    """Still pose, the root walking along x with speed A·(1 − cos(2π(t − φ)/T)): zero speed at the beats."""
    t = np.arange(int(seconds * 60)) / 60.0
    period = 60.0 / bpm
    x = 0.4 * (t - period / (2 * np.pi) * np.sin(2 * np.pi * (t - phase) / period))
    trans = np.stack([x, np.full_like(t, 0.9), np.zeros_like(t)], axis=1)
    return np.zeros((t.size, 72)), trans


@pytest.fixture(scope="module")
def root(tmp_path_factory: pytest.TempPathFactory) -> Path:
    r = tmp_path_factory.mktemp("standin") / "aistpp"
    (r / "motions").mkdir(parents=True)
    for name, phase in SEQUENCES.items():
        poses, trans = _motion(phase, aistpp_music_bpm(name.split("_")[4]))
        write_aistpp_motion(r / "motions" / f"{name}.pkl", smpl_poses=poses, smpl_trans=trans, smpl_scaling=1.0)
    names = list(SEQUENCES)
    write_aistpp_splits(r, train=names[:3], test=names[3:], ignore=[])
    return r


@pytest.fixture(scope="module")
def standin(root: Path) -> Path:
    make_aistpp_standin_music(root, root / "music", seed=3, sr=16000)
    return root / "music"


def test_envelope_phase_known_answers() -> None:
    fps, bpm = 60.0, 100.0
    period = 0.6
    t = (np.arange(600) + 0.5) / fps
    env = 1.0 - np.cos(2 * np.pi * (t - 0.2) / period)  # zero speed at 0.2 + k·0.6 s
    phase, contrast = envelope_phase(env, fps, bpm)
    assert abs(phase - 0.2) < 0.25 / (4 * fps) and contrast > 0.99
    shifted, _ = envelope_phase(1.0 - np.cos(2 * np.pi * (t - 0.59) / period), fps, bpm)  # near the wrap
    assert abs(shifted - 0.59) < 1 / (4 * fps) + 1e-9
    assert envelope_phase(np.ones(300), fps, bpm)[1] == pytest.approx(0.0)  # no beat structure
    with pytest.raises(ConfigError, match="bpm must be a positive number"):
        envelope_phase(env, fps, 0)
    with pytest.raises(ConfigError, match="fps must be a positive number"):
        envelope_phase(env, -1.0, bpm)
    with pytest.raises(ConfigError, match="envelope must be a finite"):
        envelope_phase(np.array([1.0, np.nan, 2.0]), fps, bpm)


def test_the_phase_of_synthetic_dances_is_their_songs(tmp_path: Path) -> None:
    """choreocam's synthetic AIST++ dances start with their songs, beats at k·T: the phase found is 0 (mod T)."""
    from choreocam.pipelines.synth_smpl import synth_aistpp

    ds = synth_aistpp(tmp_path / "ds", preset="tiny", seed=1, sr=8000)
    errors = []
    for p in aistpp_sequence_phases(ds.root):
        period = 60.0 / p.bpm
        errors.append(abs((p.phase_s + period / 2) % period - period / 2))
    assert np.median(errors) < 0.03 and np.mean(np.array(errors) < 0.05) > 0.7, errors


def test_sequence_phases_find_the_motions_beats(root: Path) -> None:
    phases = {p.name: p for p in aistpp_sequence_phases(root)}
    assert set(phases) == set(SEQUENCES)
    for name, expected in SEQUENCES.items():
        p = phases[name]
        period = 60.0 / p.bpm
        err = (p.phase_s - expected + period / 2) % period - period / 2
        assert abs(err) < 1.5 / 60, (name, p.phase_s, expected)  # within the detector's frame rounding
        assert p.contrast > 0.3 and p.music_id == name.split("_")[4] and p.seconds == pytest.approx(SECONDS)


def test_standin_songs_are_on_the_motions_beats(root: Path, standin: Path) -> None:
    wavs = sorted(p.stem for p in standin.glob("*.wav"))
    assert wavs == sorted(SEQUENCES)
    for name, phase in SEQUENCES.items():
        wav = standin / f"{name}.wav"
        info = soundfile.info(str(wav))
        assert info.channels == 1 and info.samplerate == 16000
        assert SECONDS <= info.duration < SECONDS + 0.01
        y, sr = load_audio(wav, sr=None)
        bpm = aistpp_music_bpm(name.split("_")[4])
        found = np.asarray(beats(y, sr=sr, fps=60.0, start_bpm=bpm).beat_frames) / 60.0
        period = 60.0 / bpm
        z = np.exp(2j * np.pi * found / period).mean()
        got = (np.angle(z) % (2 * np.pi)) / (2 * np.pi) * period
        assert abs((got - phase + period / 2) % period - period / 2) < 0.05, (name, got, phase)
        assert abs(z) > 0.9
    marker = read_standin_marker(standin)
    assert marker["format"] == STANDIN_FORMAT and marker["seed"] == 3 and "not the AIST Dance DB" in marker["note"]
    assert sorted(s["name"] for s in marker["sequences"]) == sorted(SEQUENCES)
    assert marker["songs"]["mJB5"]["style"] == "ballad" and marker["songs"]["mHO5"]["bpm"] == 135.0


def test_sequences_of_one_song_hear_the_same_song(root: Path, standin: Path) -> None:
    a, _ = load_audio(standin / "gBR_sBM_cAll_d04_mBR0_ch01.wav", sr=None)
    b, _ = load_audio(standin / "gBR_sBM_cAll_d05_mBR0_ch02.wav", sr=None)
    # a starts (T − φ_a) s into the song, b (T − φ_b) s: b is φ_b − φ_a (≈ 0.25 s) behind, b[k + lag] == a[k]
    phase = {s["name"]: s["phase_s"] for s in read_standin_marker(standin)["sequences"]}
    period = 60.0 / 80.0
    start = {n: int(round(((period - p) % period) * 16000)) for n, p in phase.items()}
    lag = start["gBR_sBM_cAll_d04_mBR0_ch01"] - start["gBR_sBM_cAll_d05_mBR0_ch02"]
    n = 16000 * 4
    assert np.corrcoef(a[:n], b[lag:lag + n])[0, 1] > 0.99


def test_readers_take_a_sequences_own_wav(root: Path, standin: Path, tmp_path: Path) -> None:
    name = "gBR_sBM_cAll_d04_mBR0_ch01"
    assert aistpp_music_path(name, standin) == standin / f"{name}.wav"
    assert aistpp_music_path(name, tmp_path) == tmp_path / "mBR0.wav"  # the AIST Dance DB layout
    report = check_aistpp(root)
    assert report.ok and report.counts["music"] == "stand-in (procedural songs)"
    assert any("stand-in songs" in w for w in report.warnings)
    ds = AistppWindowDataset(root, split="train", protocol="enchantdance", music_kind="fact35")
    assert len(ds) > 0 and ds[0].music.shape == (240, 35)


def test_bad_inputs(root: Path, standin: Path, tmp_path: Path) -> None:
    with pytest.raises(UsageError, match="exist"):
        make_aistpp_standin_music(root, standin)  # the files exist, no force
    with pytest.raises(UsageError, match="is the motions folder"):
        make_aistpp_standin_music(root, root / "motions", force=True)
    with pytest.raises(UsageError, match="no motions/ folder"):
        make_aistpp_standin_music(tmp_path, tmp_path / "music")
    with pytest.raises(ConfigError, match="seed must be"):
        make_aistpp_standin_music(root, tmp_path / "m", seed=-1)
    with pytest.raises(ConfigError, match="sr must be"):
        make_aistpp_standin_music(root, tmp_path / "m", sr=100)
    (tmp_path / "bad").mkdir()
    (tmp_path / "bad" / "standin.json").write_text(json.dumps({"format": "other"}))
    with pytest.raises(FormatError, match="not a stand-in music marker"):
        read_standin_marker(tmp_path / "bad")
    assert read_standin_marker(tmp_path) is None


def test_the_command_line(root: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from choreocam.cli.main import main

    out = tmp_path / "music"
    assert main(["data", "standin-music", str(root), "-o", str(out), "--quiet"]) == 0
    text = capsys.readouterr().out
    assert "wrote 5 stand-in songs (procedural, 4 music ids" in text and "label what you train" in text
    assert len(list(out.glob("*.wav"))) == 5
    assert main(["data", "standin-music", str(root), "-o", str(out), "--quiet"]) == 2  # exists, no --force
    assert "--force" in capsys.readouterr().err
    assert main(["data", "standin-music", str(tmp_path / "none"), "-o", str(tmp_path / "m2"), "--quiet"]) == 2
    assert "no motions/ folder" in capsys.readouterr().err


@pytest.mark.data
def test_real_dances_hit_their_standin_songs_beats(tmp_path: Path) -> None:
    """$CHOREOCAM_AISTPP: the 20 crossmodal test dances get stand-in songs whose tracked beats the real dances hit
    (BAS) far better than another dance's song's (measured: 0.435 against 0.216)."""
    import os

    from choreocam.data.aistpp import aistpp_sequences, read_aistpp_motion
    from choreocam.evaluation.beat_align import beat_align_score
    from choreocam.geometry.smpl import smpl_forward_kinematics

    folder = os.environ.get("CHOREOCAM_AISTPP")
    if not folder:
        pytest.skip("set CHOREOCAM_AISTPP to the AIST++ annotation folder")
    names = aistpp_sequences(folder, "test")
    sub = tmp_path / "aistpp"
    (sub / "motions").mkdir(parents=True)
    for n in names:
        (sub / "motions" / f"{n}.pkl").symlink_to(Path(folder, "motions", f"{n}.pkl").resolve())
    write_aistpp_splits(sub, train=names, test=names)
    make_aistpp_standin_music(sub, sub / "music", sr=16000)
    joints, found = {}, {}
    for n in names:
        m = read_aistpp_motion(sub / "motions" / f"{n}.pkl")
        joints[n] = np.asarray(smpl_forward_kinematics(m.poses, m.translation, add_pelvis_rest=True))
        y, sr = load_audio(sub / "music" / f"{n}.wav", sr=None)
        found[n] = np.asarray(beats(y, sr=sr, fps=60.0, start_bpm=aistpp_music_bpm(n.split("_")[4])).beat_frames)
    own = np.mean([beat_align_score(joints[n], found[n]) for n in names])
    other = np.mean([beat_align_score(joints[n], found[names[(k + 10) % 20]]) for k, n in enumerate(names)])
    assert own > other + 0.1, (own, other)


def test_a_run_trained_on_standin_music_says_so(root: Path, standin: Path, tmp_path: Path) -> None:
    from choreocam.training.dance_run import describe_dance, load_dance_model, train_dance

    with pytest.warns(UserWarning, match="stand-in songs"):
        train_dance("dance", root, tmp_path / "run", layout="aistpp", preset="tiny", max_steps=1, batch_size=2)
    loaded = load_dance_model(tmp_path / "run")
    assert loaded.music == "stand-in"

    class _Dance:
        n_frames, fps, genre, starts, window, overlap_error = 240, 60.0, None, [0], 240, 0.0

    assert "trained on STAND-IN music" in describe_dance(_Dance(), loaded, 4, 0)
