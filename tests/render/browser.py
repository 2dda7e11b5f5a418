"""Headless Chromium for the browser player's tests and benchmark: Debian's ``chromium`` driven by Playwright.

No browser is downloaded: Playwright launches the system binary. Outside CI a missing Chromium or Playwright
skips the caller; in CI (``CI`` set, where ``.ci/run`` installs both) it fails.
"""

from __future__ import annotations

import os
import shutil
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import pytest

#: Software WebGL 2 (SwiftShader through ANGLE), sound without a user gesture, and no background traffic
#: (this machine's network is closed: Chromium's own connections would be refused at every start).
CHROMIUM_ARGS = (
    "--no-sandbox", "--use-angle=swiftshader", "--enable-unsafe-swiftshader", "--ignore-gpu-blocklist",
    "--autoplay-policy=no-user-gesture-required", "--disable-background-networking", "--disable-component-update",
    "--disable-sync", "--no-first-run", "--disable-quic", "--disable-background-timer-throttling",
    "--disable-renderer-backgrounding", "--disable-backgrounding-occluded-windows",
)


def chromium_path() -> str:
    """The system Chromium; skips (fails in CI) without it or without Playwright."""
    found = shutil.which("chromium") or shutil.which("chromium-browser")
    try:
        import playwright.sync_api  # noqa: F401
    except ImportError:
        found = None
    if found is None:
        why = "needs Debian's chromium and the playwright package (.ci/run installs both)"
        if os.environ.get("CI"):
            pytest.fail(f"CI must run the browser player's tests: {why}")
        pytest.skip(why)
    return found


@contextmanager
def browser_page(url: str, *, width: int = 640, height: int = 420, query: str = "",
                 timeout_s: float = 90.0) -> Iterator[tuple[Any, list[str]]]:
    """A page of the player at ``url`` + ``query``, loaded (``choreocamPlayer`` ready), and the list of every
    URL it requested (filled as it goes)."""
    from playwright.sync_api import sync_playwright

    exe = chromium_path()
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=exe, headless=True, args=list(CHROMIUM_ARGS))
        try:
            page = browser.new_page(viewport={"width": width, "height": height})
            requests: list[str] = []
            errors: list[str] = []
            page.on("request", lambda r: requests.append(r.url))
            page.on("pageerror", lambda e: errors.append(str(e)))
            page.goto(url + query)
            page.wait_for_function("document.body.dataset.ready", timeout=timeout_s * 1000)
            state = page.evaluate("document.body.dataset.ready")
            if state != "1":
                raise AssertionError(f"the player did not load: {page.evaluate('window.choreocamPlayer.error')}; "
                                     f"page errors: {errors}")
            yield page, requests
        finally:
            browser.close()


@contextmanager
def serving(folder: Path | None = None, **files: Any) -> Iterator[str]:
    """``choreocam view``'s server (:func:`choreocam.pipelines.view.serve_viewer`) on a thread; yields its URL."""
    from choreocam.pipelines.view import serve_viewer

    stop = threading.Event()
    got: list[str] = []
    ready = threading.Event()

    def announce(line: str) -> None:
        if line.startswith("http"):
            got.append(line)
            ready.set()

    failure: list[BaseException] = []

    def run() -> None:
        try:
            serve_viewer(folder, open_browser=False, announce=announce, stop=stop, **files)
        except BaseException as err:  # noqa: BLE001 - reported to the test below
            failure.append(err)
            ready.set()

    thread = threading.Thread(target=run, daemon=True)
    thread.start()
    ready.wait(60)
    if failure:
        raise failure[0]
    try:
        yield got[0]
    finally:
        stop.set()
        thread.join(10)
