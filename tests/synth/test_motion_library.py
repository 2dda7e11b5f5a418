"""Tests of choreocam.synth.motion_library: beat resampling, bars and graph, the file, the shipped library."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from choreocam.core.errors import ConfigError, FormatError, UsageError
from choreocam.synth.motion_library import (
    BAR_BEATS,
    bundled_library_path,
    foot_contacts,
    load_bundled_library,
    read_motion_library,
    resample_to_beats,
    write_motion_library,
)
from tests.synth._library import small_library, source


def test_resample_to_beats_puts_a_sample_on_every_beat():
    fps, bpm, phase = 60.0, 100.0, 0.45
    t = np.arange(600) / fps
    poses = np.zeros((600, 24, 3))
    poses[:, 3, 0] = 0.1 + 0.3 * t  # a known, smooth angle
    trans = np.stack([t, 0.9 + 0 * t, -t], axis=1)
    p, tr, times = resample_to_beats(poses, trans, fps=fps, bpm=bpm, phase_s=phase + 3 * 0.6, samples_per_beat=8)
    assert times[0] == pytest.approx(phase)  # the first beat at or after 0, whatever multiple of the period is given
    assert np.allclose(np.diff(times), 0.6 / 8)
    assert np.allclose(p[:, 3, 0], 0.1 + 0.3 * times, atol=1e-6)
    assert np.allclose(tr[:, 0], times, atol=1e-9)
    assert times[-1] <= t[-1] + 1e-9 and times[-1] + 0.6 / 8 > t[-1]


def test_resample_rejects_bad_input():
    with pytest.raises(ConfigError, match="shorter than one beat"):
        resample_to_beats(np.zeros((30, 24, 3)), np.zeros((30, 3)), fps=60, bpm=60, phase_s=0, samples_per_beat=8)
    with pytest.raises(ConfigError, match=r"poses must be \(F, 24, 3\)"):
        resample_to_beats(np.zeros((30, 23, 3)), np.zeros((30, 3)), fps=60, bpm=60, phase_s=0, samples_per_beat=8)
    with pytest.raises(ConfigError, match="bpm must be a positive number"):
        resample_to_beats(np.zeros((90, 24, 3)), np.zeros((90, 3)), fps=60, bpm=0, phase_s=0, samples_per_beat=8)


def test_foot_contacts_known_answer():
    j = np.zeros((10, 24, 3))
    j[:, [7, 8], 1] = 0.09
    j[:, [10, 11], 1] = 0.02
    j[5:, 8, 0] = np.arange(5) * 0.1  # the right ankle slides at 6 m/s from frame 5
    bits = foot_contacts(j, fps=60)
    assert (bits[:4] == 15).all()
    assert (bits[6:] & 2 == 0).all() and (bits[6:] & 1 == 1).all()


def test_bars_graph_and_round_trip(tmp_path):
    lib = small_library()
    bar = BAR_BEATS * lib.samples_per_beat
    assert lib.genres == ("BR", "PO")
    assert (lib.bar_sample[1:] >= lib.bar_sample[:-1]).all()
    succ = lib.bar_successor
    ok = succ >= 0
    assert (lib.bar_sample[succ[ok]] == lib.bar_sample[ok] + bar).all()
    # graph: same genre, never the natural successor or the bar itself, sorted by cost
    for b in range(lib.n_bars):
        nxt = lib.graph_next[b][lib.graph_next[b] >= 0]
        assert (lib.bar_genre[nxt] == lib.bar_genre[b]).all()
        assert b not in nxt and succ[b] not in nxt
        cost = lib.graph_cost[b][: nxt.size].astype(float)
        assert (np.diff(cost) >= 0).all()
    assert 0 < lib.meta["joint_error_float16_mm"] < 1.0
    # still joints (hands, wrists, ...) are not stored; the moving ones are
    assert 16 in lib.joints and 23 not in lib.joints
    path = write_motion_library(lib, tmp_path / "lib.safetensors")
    back = read_motion_library(path)
    assert back.joints == lib.joints and back.genres == lib.genres
    for name in ("poses", "trans", "contacts", "bar_sample", "graph_next", "graph_cost", "bar_end_feature"):
        assert np.array_equal(getattr(back, name), getattr(lib, name)), name
    assert [s.name for s in back.sequences] == ["s0", "s1", "s2"]
    again = write_motion_library(small_library(), tmp_path / "again.safetensors")
    assert again.read_bytes() == path.read_bytes()  # same input, same bytes


def test_assemble_rejects_bad_sources():
    from choreocam.synth.motion_library import assemble_library

    with pytest.raises(ConfigError, match="at least one motion"):
        assemble_library([], samples_per_beat=8)
    a = source("a", "PO", 100.0, seconds=20.0)
    with pytest.raises(ConfigError, match="two motions are named 'a'"):
        assemble_library([a, a], samples_per_beat=8)
    short = source("short", "PO", 100.0, seconds=2.0)
    with pytest.raises(ConfigError, match="shorter than one bar"):
        assemble_library([short], samples_per_beat=8)


def _rewrite(tmp_path: Path, src: Path, *, meta=None, drop=None, change=None) -> Path:
    from safetensors import safe_open
    from safetensors.numpy import save

    with safe_open(str(src), framework="numpy") as fh:
        doc = json.loads(fh.metadata()["choreocam_library"])
        arrays = {k: fh.get_tensor(k) for k in fh.keys()}  # noqa: SIM118
    doc.update(meta or {})
    for k in drop or ():
        arrays.pop(k)
    arrays.update(change or {})
    out = tmp_path / "edited.safetensors"
    out.write_bytes(save(arrays, metadata={"choreocam_library": json.dumps(doc)}))
    return out


def test_bad_library_files_give_one_line_errors(tmp_path):
    good = write_motion_library(small_library(), tmp_path / "good.safetensors")
    empty = tmp_path / "empty.safetensors"
    empty.write_bytes(b"")
    with pytest.raises(FormatError, match=r"empty\.safetensors: not a motion library"):
        read_motion_library(empty)
    corrupt = tmp_path / "corrupt.safetensors"
    corrupt.write_bytes(good.read_bytes()[:2000])
    with pytest.raises(FormatError, match="not a motion library"):
        read_motion_library(corrupt)
    with pytest.raises(UsageError, match="motion library"):
        read_motion_library(tmp_path / "missing.safetensors")
    with pytest.raises(FormatError, match="for the skeleton 'mmd'; the dancer needs 'smpl24'"):
        read_motion_library(_rewrite(tmp_path, good, meta={"skeleton": "mmd"}))
    with pytest.raises(FormatError, match="version 99"):
        read_motion_library(_rewrite(tmp_path, good, meta={"version": 99}))
    with pytest.raises(FormatError, match="array 'graph_next' is missing"):
        read_motion_library(_rewrite(tmp_path, good, drop=["graph_next"]))
    lib = read_motion_library(good)
    bad_bar = lib.bar_sample.copy()
    bad_bar[-1] = lib.poses.shape[0]
    with pytest.raises(FormatError, match="bar_sample: a bar reaches outside its sequence"):
        read_motion_library(_rewrite(tmp_path, good, change={"bar_sample": bad_bar}))
    with pytest.raises(FormatError, match="poses.*float16"):
        read_motion_library(_rewrite(tmp_path, good, change={"poses": lib.poses.astype(np.float32)}))
    with pytest.raises(ConfigError, match="no genre 'KR'; it has BR PO"):
        lib.genre_index("KR")


def test_the_shipped_library():
    path = bundled_library_path()
    assert path.is_file() and path.stat().st_size <= 25_000_000
    lib = load_bundled_library()
    assert lib.meta["source"] == "AIST++" and lib.meta["split"] == "train"
    assert "CC BY 4.0" in lib.meta["license"] and "Google LLC" in lib.meta["license"]
    assert set(lib.genres) == {"BR", "PO", "LO", "MH", "LH", "HO", "WA", "KR", "JS", "JB"}
    assert lib.n_bars > 4000 and len(lib.sequences) > 900
    notice = (path.parent / "NOTICE").read_text()
    assert "CC BY 4.0" in notice and "Google LLC" in notice and "AIST Dance Video Database" in notice
    assert load_bundled_library() is lib  # cached


@pytest.mark.data
def test_the_shipped_library_is_the_real_training_split_only():
    """$CHOREOCAM_AISTPP: every sequence of the shipped library is in crossmodal_train (not on the ignore list),
    none is a test or validation dance (the evaluation set), and its motion matches the real file."""
    import os

    from choreocam.data.aistpp import aistpp_sequences, read_aistpp_motion
    from choreocam.pipelines.evaluate import derived_val_names

    folder = os.environ.get("CHOREOCAM_AISTPP")
    if not folder:
        pytest.skip("set CHOREOCAM_AISTPP to the AIST++ annotation folder")
    lib = load_bundled_library()
    names = [s.name for s in lib.sequences]
    train = set(aistpp_sequences(folder, "train"))
    test = aistpp_sequences(folder, "test")
    held_out = set(test) | set(derived_val_names(test))
    if Path(folder, "splits", "crossmodal_val.txt").is_file():
        held_out |= set(aistpp_sequences(folder, "val"))
    assert set(names) <= train and not set(names) & held_out
    assert len(names) >= 0.95 * len(train)
    s = lib.sequences[0]
    m = read_aistpp_motion(Path(folder, "motions", f"{s.name}.pkl"))
    assert s.length == pytest.approx(m.n_frames / 60 * s.bpm / 60 * lib.samples_per_beat, abs=lib.samples_per_beat + 1)
