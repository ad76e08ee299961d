"""A real headless Chromium for the web-page checks (the MLflow UI, the Optuna dashboard, the teaching page).

Playwright's Python API drives Debian's chromium (``executable_path``); Playwright's own browser download is never
used, as nothing outside the package registries can be fetched. ``launch`` is the one way the tests start it;
``Chromium`` is one page with the few reads the UI checks make.
"""

from __future__ import annotations

import json
import os
import shutil
import time
from pathlib import Path
from typing import Any

import pytest

#: Chromium's flags under a root CI user in a container: no sandbox, no GPU, /tmp instead of a small /dev/shm.
FLAGS = ["--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage", "--disable-background-networking",
         "--disable-component-update", "--no-first-run"]


def chromium_path() -> str | None:
    for name in ("chromium", "chromium-browser", "google-chrome"):
        path = shutil.which(name)
        if path:
            return path
    return None


def missing() -> str | None:
    """What the browser checks lack on this machine (one line), or None when they can run."""
    if chromium_path() is None:
        return "chromium is not installed (apt-get install chromium; .ci/run installs it)"
    try:
        import playwright.sync_api  # noqa: F401  (a dev extra: checked here so that a missing one is one line)
    except ImportError:
        return "playwright is not installed (the dev extra; make venv installs it)"
    return None


def require() -> None:
    """Skip the calling test where the browser checks cannot run; fail it under CI, which must run them."""
    lacking = missing()
    if lacking:
        if os.environ.get("CI"):
            pytest.fail(lacking)
        pytest.skip(lacking)


def launch(playwright: Any) -> Any:
    """Headless Debian chromium under ``playwright`` (a started ``sync_playwright()``): a Playwright Browser."""
    exe = chromium_path()
    if exe is None:
        raise BrowserError("chromium is not installed (apt-get install chromium)")
    return playwright.chromium.launch(executable_path=exe, headless=True, args=FLAGS)


class BrowserError(RuntimeError):
    pass


class Chromium:
    """One headless browser with one page of a fixed size; use as a context manager."""

    def __init__(self, width: int = 1400, height: int = 900, timeout: float = 60.0) -> None:
        self.width, self.height, self.timeout = width, height, timeout

    def __enter__(self) -> Chromium:
        from playwright.sync_api import sync_playwright  # a dev extra; missing() names it when it is absent

        self._playwright = sync_playwright().start()
        try:
            self._browser = launch(self._playwright)
            self._page = self._browser.new_page(viewport={"width": self.width, "height": self.height})
            self._page.set_default_timeout(self.timeout * 1000)
        except BaseException:
            self._playwright.stop()
            raise
        return self

    def __exit__(self, *exc: object) -> None:
        try:
            self._browser.close()
        finally:
            self._playwright.stop()

    def goto(self, url: str) -> None:
        """Open ``url``; returns once the document is parsed (single-page apps render after: wait_for_text)."""
        self._page.goto(url, wait_until="domcontentloaded")

    def evaluate(self, expression: str) -> Any:
        """The value of a JavaScript expression in the page (a promise is awaited); BrowserError if it throws."""
        from playwright.sync_api import Error

        try:
            return self._page.evaluate(expression)
        except Error as exc:
            raise BrowserError(f"{expression[:60]}...: {exc.message.splitlines()[0]}") from None

    def text(self) -> str:
        """What the page shows, as a person would read it."""
        return self.evaluate("document.body ? document.body.innerText : ''") or ""

    def wait_for_text(self, *needles: str, timeout: float = 60.0) -> str:
        """Poll until every needle is on the page; the page's text. BrowserError names what is missing."""
        deadline = time.monotonic() + timeout
        while True:
            text = self.text()
            absent = [n for n in needles if n not in text]
            if not absent:
                return text
            if time.monotonic() >= deadline:
                raise BrowserError(f"not on the page after {timeout:.0f}s: {absent}; it shows: "
                                   f"{' '.join(text.split())[:400]!r}")
            time.sleep(0.5)

    def click_all(self, selector: str) -> int:
        """Click every element matching a CSS selector; how many there were."""
        return int(self.evaluate(
            f"(() => {{ const els = [...document.querySelectorAll({json.dumps(selector)})];"
            " els.forEach(e => e.click()); return els.length; })()"))

    def screenshot(self, path: Path) -> Path:
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        self._page.screenshot(path=str(path))
        return path
