"""Render tests need an offscreen OpenGL context: they skip without one, but fail in CI (which installs Mesa)."""

from __future__ import annotations

import os

import pytest


@pytest.fixture(scope="session")
def gl() -> None:
    from choreocam.render.gl import gl_available

    ok, why = gl_available()
    if not ok:
        if os.environ.get("CI"):
            pytest.fail(f"CI must be able to render: {why}")
        pytest.skip(f"no OpenGL here: {why}")
