"""Headless Chromium for the dashboard tests: Debian's chromium and chromium-driver, driven by
selenium (`.ci/run` installs the two packages when they are missing)."""

from __future__ import annotations

import os
import shutil
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

CHROMIUM = os.environ.get("RECON_CHROMIUM", "/usr/bin/chromium")
CHROMEDRIVER = os.environ.get("RECON_CHROMEDRIVER", "/usr/bin/chromedriver")
# the flags a closed network needs: without them Chromium keeps dialling Google's hosts
FLAGS = (
    "--headless=new",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--disable-dev-shm-usage",
    "--window-size=1280,1400",
)


def start_browser(profile: Path):
    """A headless Chromium with a fresh profile; the test fails (not skips) without one, unless
    RECON_SKIP_BROWSER_TESTS=1 says this machine has none on purpose."""
    if os.environ.get("RECON_SKIP_BROWSER_TESTS") == "1":
        pytest.skip("RECON_SKIP_BROWSER_TESTS=1: the dashboard's browser tests are off here")
    missing = [p for p in (CHROMIUM, CHROMEDRIVER) if not shutil.which(p)]
    if missing:
        pytest.fail(
            f"{' and '.join(missing)} not found: install Debian's chromium and chromium-driver "
            "(apt-get install chromium chromium-driver; .ci/run does), or set "
            "RECON_SKIP_BROWSER_TESTS=1 to leave the browser tests out."
        )
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    options = webdriver.ChromeOptions()
    options.binary_location = CHROMIUM
    for flag in (*FLAGS, f"--user-data-dir={profile}"):
        options.add_argument(flag)
    options.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    driver = webdriver.Chrome(service=Service(CHROMEDRIVER), options=options)
    driver.set_page_load_timeout(30)
    return driver


def wait_for(condition: Callable[[], Any], what: str, timeout_s: float = 60.0) -> Any:
    """The condition's first truthy value, polled; AssertionError saying what never came."""
    deadline = time.monotonic() + timeout_s
    last_error: Exception | None = None
    while time.monotonic() < deadline:
        try:
            value = condition()
            if value:
                return value
        except Exception as exc:  # the element is not there yet, or was replaced
            last_error = exc
        time.sleep(0.2)
    raise AssertionError(
        f"timed out waiting for {what}" + (f" ({last_error})" if last_error else "")
    )


def image_loaded(driver, css: str) -> bool:
    return bool(
        driver.execute_script(
            "const i = document.querySelector(arguments[0]);"
            "return !!i && i.complete && i.naturalWidth > 0;",
            css,
        )
    )


def console_errors(driver) -> list[str]:
    return [e["message"] for e in driver.get_log("browser") if e["level"] == "SEVERE"]


def screenshot(driver, tmp_path: Path, name: str) -> Path:
    """Kept under the test's tmp dir; also under RECON_SCREENSHOT_DIR when that is set (how the
    pictures in docs/ were made)."""
    path = tmp_path / f"{name}.png"
    driver.save_screenshot(str(path))
    extra = os.environ.get("RECON_SCREENSHOT_DIR")
    if extra:
        Path(extra).mkdir(parents=True, exist_ok=True)
        shutil.copy(path, Path(extra) / path.name)
    return path
