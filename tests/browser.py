"""Shared by the tests that open the report in headless Chromium: start the browser, load a page with fresh
logs, and check that it logged nothing and fetched nothing but file: and data: URLs (the report works offline)."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

CHROMIUM, CHROMEDRIVER = shutil.which("chromium"), shutil.which("chromedriver")


def start_chromium(width: int, height: int, *, viewport: bool = False, hide_scrollbars: bool = False):
    """Headless Chromium through Selenium, recording console and network logs; ``viewport``: the page's
    area, not the window, is ``width`` x ``height``. Fails, saying so, where chromium or chromedriver is
    missing (Debian's chromium and chromium-driver: scripts/setup.sh installs both)."""
    from selenium import webdriver  # the test extra; scripts/setup.sh installs it

    if not CHROMIUM or not CHROMEDRIVER:  # fail loudly
        pytest.fail("needs Debian's chromium and chromium-driver (apt-get install chromium chromium-driver)")
    from selenium.webdriver.chrome.service import Service

    opts = webdriver.ChromeOptions()
    opts.binary_location = CHROMIUM
    for a in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
              f"--window-size={width},{height}") + (("--hide-scrollbars",) if hide_scrollbars else ()):
        opts.add_argument(a)
    opts.set_capability("goog:loggingPrefs", {"browser": "ALL", "performance": "ALL"})
    driver = webdriver.Chrome(options=opts, service=Service(CHROMEDRIVER))
    if viewport:
        w, h = driver.execute_script("return [window.outerWidth - window.innerWidth, "
                                     "window.outerHeight - window.innerHeight]")
        driver.set_window_size(width + w, height + h)
    return driver


def visit(driver, path: Path) -> None:
    driver.get_log("browser")
    driver.get_log("performance")
    driver.get(path.resolve().as_uri())


def check_clean(driver) -> None:
    """No console message of level WARNING or worse, no request other than file: and data: URLs."""
    errors = [e for e in driver.get_log("browser") if e["level"] in ("SEVERE", "WARNING")]
    assert not errors, errors
    urls = []
    for entry in driver.get_log("performance"):
        msg = json.loads(entry["message"])["message"]
        if msg["method"] in ("Network.requestWillBeSent", "Network.webSocketCreated"):
            urls.append(msg["params"].get("request", {}).get("url") or msg["params"].get("url", ""))
    assert urls and all(u.startswith(("file:", "data:")) for u in urls), urls
