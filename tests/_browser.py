"""Headless Chromium for the view's browser tests (Debian's chromium and chromium-driver).

:func:`open_browser` skips the calling test, naming what is missing, when selenium, the
browser or its driver is not installed (``.ci/run`` installs them). selenium-manager never
runs: the browser and driver paths are given explicitly.
"""

from __future__ import annotations

import shutil
import time
from pathlib import Path

import pytest

#: Debian's paths first; then whatever is on PATH.
CHROMIUM = ("/usr/bin/chromium", "chromium", "chromium-browser")
CHROMEDRIVER = ("/usr/bin/chromedriver", "chromedriver")
FLAGS = (
    "--headless=new", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
    "--disable-background-networking", "--disable-component-update", "--disable-sync",
    "--disable-dev-shm-usage", "--window-size=1100,900",
)
#: WebGL without a GPU: ANGLE on SwiftShader (CPU rendering).
WEBGL_FLAGS = ("--use-gl=angle", "--use-angle=swiftshader", "--enable-unsafe-swiftshader")
NO_WEBGL_FLAGS = ("--disable-webgl", "--disable-3d-apis")


def _find(names: tuple[str, ...]) -> str | None:
    for name in names:
        path = shutil.which(name)
        if path:
            return path
    return None


def open_browser(profile: Path, *, webgl: bool = True):
    """A selenium Chrome driver on headless Chromium with a fresh profile in ``profile``
    (``webgl=False``: a browser without WebGL)."""
    webdriver = pytest.importorskip(
        "selenium.webdriver", reason="selenium is not installed: pip install -e '.[dev]'"
    )
    from selenium.webdriver.chrome.service import Service

    browser, driver = _find(CHROMIUM), _find(CHROMEDRIVER)
    if browser is None or driver is None:
        missing = " and ".join(n for n, p in (("chromium", browser), ("chromium-driver", driver))
                               if p is None)
        pytest.skip(f"{missing} not installed (Debian: apt-get install -y chromium "
                    "chromium-driver); the browser tests need a real browser")
    options = webdriver.ChromeOptions()
    options.binary_location = browser
    for flag in (*FLAGS, *(WEBGL_FLAGS if webgl else NO_WEBGL_FLAGS), f"--user-data-dir={profile}"):
        options.add_argument(flag)
    return webdriver.Chrome(service=Service(executable_path=driver), options=options)


def wait_for(predicate, timeout_s: float = 20.0, what: str = "the page"):
    """Poll ``predicate()`` until it returns something truthy (returned) or fail after
    ``timeout_s``."""
    end = time.monotonic() + timeout_s
    while True:
        value = predicate()
        if value:
            return value
        if time.monotonic() > end:
            raise AssertionError(f"timed out after {timeout_s} s waiting for {what}")
        time.sleep(0.05)
