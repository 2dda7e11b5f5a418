from __future__ import annotations

import numpy as np
import pytest
import torch

from choreocam.core.errors import ConfigError, FormatError
from choreocam.data.normalize import (
    SMALL_RANGE,
    MinMaxNormalizer,
    ZScoreNormalizer,
    load_normalizers,
    save_normalizers,
)


def test_minmax_maps_training_range_to_minus_one_one_and_clips(rng):
    x = rng.normal(size=(50, 4)).astype(np.float32) * [1, 10, 100, 0.1]
    n = MinMaxNormalizer.fit(x)
    y = n.transform(x)
    assert np.allclose(y.min(axis=0), -1, atol=1e-6) and np.allclose(y.max(axis=0), 1, atol=1e-6)
    far = np.array([[1e3, -1e3, 1e4, -1e4]], np.float32)
    assert set(np.abs(n.transform(far)).ravel().tolist()) == {1.0}  # clipped outside the training range
    back = n.inverse(y)
    assert np.allclose(back, x, rtol=1e-5, atol=1e-4)
    assert np.array_equal(n.inverse(np.array([[5.0, -5.0, 5.0, -5.0]], np.float32)), n.inverse(
        np.array([[1.0, -1.0, 1.0, -1.0]], np.float32)))  # the inverse clips first


def test_minmax_formula_small_range_and_no_in_place():
    x = np.array([[2.0, 3.0], [4.0, 3.0 + SMALL_RANGE / 4]], np.float32)
    n = MinMaxNormalizer.fit(x)
    assert n.scale.tolist() == [1.0, 2.0]  # 2 / (4 − 2); a range < 10·eps counts as 1 → 2 / 1
    assert n.offset.tolist() == [np.float32(-1 - 2 * 1.0), np.float32(-1 - 3 * 2.0)]
    before = x.copy()
    n.transform(x)
    assert np.array_equal(x, before)


def test_torch_and_numpy_agree():
    x = np.linspace(-3, 7, 40, dtype=np.float32).reshape(10, 4)
    n = MinMaxNormalizer.fit(x)
    t = n.transform(torch.from_numpy(x))
    assert isinstance(t, torch.Tensor) and torch.equal(t, torch.from_numpy(n.transform(x)))


@pytest.mark.parametrize("ext", [".json", ".safetensors"])
def test_save_load_exact(tmp_path, rng, ext):
    a = MinMaxNormalizer.fit(rng.normal(size=(30, 3)).astype(np.float32) * 1e-3 + 1 / 3)
    b = ZScoreNormalizer.fit(rng.normal(size=(30, 2)))
    path = save_normalizers({"pose": a, "music": b}, tmp_path / f"n{ext}")
    got = load_normalizers(path)
    assert got["pose"] == a and got["music"] == b
    assert np.array_equal(got["pose"].scale, a.scale) and np.array_equal(got["pose"].offset, a.offset)
    assert not list(tmp_path.glob("*.pkl"))


def test_zscore_round_trip(rng):
    x = rng.normal(3, 2, size=(100, 3))
    x[:, 2] = 5.0
    n = ZScoreNormalizer.fit(x)
    y = n.transform(x)
    assert np.allclose(y[:, :2].mean(0), 0, atol=1e-5) and np.allclose(y[:, 2], 0)
    assert np.allclose(n.inverse(y), x, atol=1e-5)


def test_bad_inputs(tmp_path):
    with pytest.raises(ConfigError, match="zero frames"):
        MinMaxNormalizer.fit(np.zeros((0, 3)))
    with pytest.raises(ConfigError, match=r"expected shape \(\.\.\., 2\)"):
        MinMaxNormalizer.fit(np.zeros((4, 2))).transform(np.zeros((4, 3)))
    with pytest.raises(ConfigError, match="safetensors or .json"):
        save_normalizers({"a": MinMaxNormalizer.fit(np.zeros((2, 1)))}, tmp_path / "n.pkl")
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    with pytest.raises(FormatError, match="bad.json"):
        load_normalizers(bad)
    bad.write_text('{"format": "something"}')
    with pytest.raises(FormatError, match="not a choreocam normaliser"):
        load_normalizers(bad)
    st = tmp_path / "bad.safetensors"
    st.write_bytes(b"garbage")
    with pytest.raises(FormatError, match="bad.safetensors: unreadable"):
        load_normalizers(st)
