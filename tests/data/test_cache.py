from __future__ import annotations

import numpy as np
import pytest

from choreocam.core.errors import ConfigError
from choreocam.data.cache import ArrayCache, cached_baked_motion, cached_music_features, file_digest
from tests.fixtures.audio_builders import click_track, write_audio
from tests.fixtures.render_builders import dance_vmd


def _counter():
    calls = []

    def compute():
        calls.append(1)
        return {"x": np.arange(4.0) * len(calls)}

    return calls, compute


def test_hits_and_recomputation_on_changed_inputs_or_config(tmp_path):
    src = tmp_path / "in.bin"
    src.write_bytes(b"abc")
    cache = ArrayCache(tmp_path / "cache")
    calls, compute = _counter()
    a = cache.get_or_compute("thing", [src], {"k": 1}, compute)
    b = cache.get_or_compute("thing", [src], {"k": 1}, compute)
    assert len(calls) == 1 and np.array_equal(a["x"], b["x"]) and cache.hits == 1
    cache.get_or_compute("thing", [src], {"k": 2}, compute)
    assert len(calls) == 2
    src.write_bytes(b"abd")  # same size, new content
    cache.get_or_compute("thing", [src], {"k": 1}, compute)
    assert len(calls) == 3
    moved = tmp_path / "moved.bin"
    src.rename(moved)
    cache.get_or_compute("thing", [moved], {"k": 1}, compute)  # the key is the content, not the name
    assert len(calls) == 3


def test_an_interrupted_computation_leaves_no_entry(tmp_path):
    src = tmp_path / "in.bin"
    src.write_bytes(b"abc")
    cache = ArrayCache(tmp_path / "cache")

    def boom():
        raise RuntimeError("interrupted")

    with pytest.raises(RuntimeError):
        cache.get_or_compute("thing", [src], {}, boom)
    assert not list((tmp_path / "cache").rglob("*.npz")) and not list((tmp_path / "cache").rglob("*.part*"))


def test_a_corrupt_entry_is_recomputed(tmp_path):
    src = tmp_path / "in.bin"
    src.write_bytes(b"abc")
    cache = ArrayCache(tmp_path / "cache")
    calls, compute = _counter()
    cache.get_or_compute("thing", [src], {}, compute)
    entry = next((tmp_path / "cache").rglob("*.npz"))
    entry.write_bytes(entry.read_bytes()[:20])
    with pytest.warns(UserWarning, match="unreadable cache entry"):
        out = cache.get_or_compute("thing", [src], {}, compute)
    assert len(calls) == 2 and out["x"].tolist() == [0, 2, 4, 6]
    assert cache.get_or_compute("thing", [src], {}, compute)["x"].tolist() == [0, 2, 4, 6]


def test_objects_are_never_cached_or_unpickled(tmp_path):
    src = tmp_path / "in.bin"
    src.write_bytes(b"abc")
    cache = ArrayCache(tmp_path / "cache")
    with pytest.raises(ConfigError, match="holds Python objects"):
        cache.get_or_compute("thing", [src], {}, lambda: {"o": np.array([{"a": 1}], dtype=object)})
    key = cache.key("thing", [src], {})
    path = cache.path("thing", key)
    path.parent.mkdir(parents=True)
    np.savez(path, o=np.array([{"a": 1}], dtype=object))
    with pytest.warns(UserWarning, match="unreadable cache entry"):
        out = cache.get_or_compute("thing", [src], {}, lambda: {"x": np.zeros(1)})
    assert "x" in out


def test_bad_kinds_and_configs(tmp_path):
    cache = ArrayCache(tmp_path)
    with pytest.raises(ConfigError, match="plain name"):
        cache.key("a/b", [], {})
    with pytest.raises(ConfigError, match="JSON-able"):
        cache.key("k", [], {"x": object()})
    assert cache.key("k", [], {"a": 1, "b": 2}) == cache.key("k", [], {"b": 2, "a": 1})


def test_music_features_and_baked_motion_through_the_cache(tmp_path):
    song = write_audio(tmp_path / "s.wav", click_track(120, sr=22050, duration=3.0), sr=22050)
    cache = ArrayCache(tmp_path / "cache")
    f1 = cached_music_features(song, cache=cache)
    f2 = cached_music_features(song, cache=cache)
    assert cache.misses == 1 and cache.hits == 1 and np.array_equal(f1, f2) and f1.shape[1] == 35
    np.testing.assert_array_equal(f1, cached_music_features(song))
    dance = dance_vmd(tmp_path / "d.vmd", frames=30)
    b1 = cached_baked_motion(dance, cache=cache)
    b2 = cached_baked_motion(dance, cache=cache)
    assert cache.hits == 2 and b1["dcm_positions"].shape == (31, 60, 3)
    np.testing.assert_array_equal(b1["world"], b2["world"])
    assert len(file_digest(dance)) == 64
