"""Shared test fixtures: the optional real-sample folder and a seeded random generator."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
#: ``../shared/samples`` beside the repository (or $CHOREOCAM_SAMPLES): licensed files for internal tests only.
SAMPLES = Path(os.environ.get("CHOREOCAM_SAMPLES", ROOT.parent / "shared" / "samples"))


def sample_file(*parts: str) -> Path:
    """Path of a real sample file; skips the calling test cleanly when it is absent."""
    path = SAMPLES.joinpath(*parts)
    if not path.is_file():
        pytest.skip(f"real sample {path} not available")
    return path


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(20261213)


@pytest.fixture(scope="session")
def gl() -> None:
    """An offscreen OpenGL context must be possible: skip without one locally, fail in CI (which installs Mesa)."""
    from choreocam.render.gl import gl_available

    ok, why = gl_available()
    if not ok:
        if os.environ.get("CI"):
            pytest.fail(f"CI must be able to render: {why}")
        pytest.skip(f"no OpenGL here: {why}")


@pytest.fixture(scope="module")
def one_torch_thread():
    """One intra-op torch thread for a module (``pytestmark = pytest.mark.usefixtures("one_torch_thread")``):
    tiny ops and the second core busy make two OpenMP threads slower than one."""
    import torch

    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)
