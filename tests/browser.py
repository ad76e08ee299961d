"""A real headless Chromium driven over the DevTools protocol (CDP), for checks of the MLflow UI.

The protocol runs over ``--remote-debugging-pipe`` (Chromium reads commands on
fd 3 and writes replies on fd 4, each message a JSON object ending in NUL), so
there is no debugging port to find and no websocket package to install.
"""

from __future__ import annotations

import base64
import json
import os
import shutil
import subprocess
import tempfile
import time
from pathlib import Path
from typing import Any

#: The flags the issue asks for, plus the DevTools pipe and a fixed window.
FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
         "--disable-component-update", "--no-first-run", "--disable-dev-shm-usage",
         "--remote-debugging-pipe"]


def chromium_path() -> str | None:
    for name in ("chromium", "chromium-browser", "google-chrome"):
        path = shutil.which(name)
        if path:
            return path
    return None


class BrowserError(RuntimeError):
    pass


class Chromium:
    """One headless browser with one page; use as a context manager."""

    def __init__(self, width: int = 1400, height: int = 900, timeout: float = 60.0) -> None:
        self.width, self.height, self.timeout = width, height, timeout
        self._id = 0
        self._buf = b""

    def __enter__(self) -> Chromium:
        exe = chromium_path()
        if exe is None:
            raise BrowserError("chromium is not installed (apt-get install chromium)")
        self._profile = tempfile.mkdtemp(prefix="ppmp-chromium-")
        # our ends: we write commands to w_cmd, read replies from r_out; Chromium's ends become fds 3 and 4
        r_cmd, self._w_cmd = os.pipe()
        self._r_out, w_out = os.pipe()
        # Move Chromium's ends above 4 first so that dup2 onto 3/4 cannot clobber one of them.
        hi_r, hi_w = os.dup(r_cmd), os.dup(w_out)
        while min(hi_r, hi_w) <= 4:
            hi_r, hi_w = os.dup(hi_r), os.dup(hi_w)

        def child_fds() -> None:  # runs in the child before exec
            os.dup2(hi_r, 3)
            os.dup2(hi_w, 4)

        self.proc = subprocess.Popen(
            [exe, *FLAGS, f"--user-data-dir={self._profile}", f"--window-size={self.width},{self.height}",
             "about:blank"],
            stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
            pass_fds=(3, 4, hi_r, hi_w), preexec_fn=child_fds, start_new_session=True)
        for fd in (r_cmd, w_out, hi_r, hi_w):
            os.close(fd)
        targets = self.send("Target.getTargets")["targetInfos"]
        page = next(t for t in targets if t["type"] == "page")
        self.session = self.send("Target.attachToTarget", targetId=page["targetId"], flatten=True)["sessionId"]
        self.page("Page.enable")
        self.page("Emulation.setDeviceMetricsOverride", width=self.width, height=self.height,
                  deviceScaleFactor=1, mobile=False)
        return self

    def __exit__(self, *exc) -> None:
        try:
            self.send("Browser.close")
        except Exception:
            pass
        try:
            self.proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            os.killpg(self.proc.pid, 9)
            self.proc.wait()
        for fd in (self._w_cmd, self._r_out):
            try:
                os.close(fd)
            except OSError:
                pass
        shutil.rmtree(self._profile, ignore_errors=True)

    # -- the protocol -------------------------------------------------------------------------------

    def send(self, method: str, session: str | None = None, **params: Any) -> dict:
        self._id += 1
        msg = {"id": self._id, "method": method, "params": params}
        if session:
            msg["sessionId"] = session
        os.write(self._w_cmd, json.dumps(msg).encode() + b"\0")
        deadline = time.monotonic() + self.timeout
        while time.monotonic() < deadline:
            reply = self._read()
            if reply.get("id") == self._id:
                if "error" in reply:
                    raise BrowserError(f"{method}: {reply['error'].get('message')}")
                return reply.get("result", {})
        raise BrowserError(f"{method}: no reply within {self.timeout}s")

    def _read(self) -> dict:
        while b"\0" not in self._buf:
            chunk = os.read(self._r_out, 1 << 16)
            if not chunk:
                raise BrowserError("chromium closed the DevTools pipe")
            self._buf += chunk
        raw, self._buf = self._buf.split(b"\0", 1)
        return json.loads(raw)

    def page(self, method: str, **params: Any) -> dict:
        return self.send(method, session=self.session, **params)

    # -- what the checks use -------------------------------------------------------------------------

    def goto(self, url: str) -> None:
        self.page("Page.navigate", url=url)

    def evaluate(self, expression: str) -> Any:
        result = self.page("Runtime.evaluate", expression=expression, returnByValue=True, awaitPromise=True)
        if "exceptionDetails" in result:
            details = result["exceptionDetails"]
            reason = details.get("exception", {}).get("description") or details.get("text")
            raise BrowserError(f"{expression[:60]}...: {reason}")
        return result["result"].get("value")

    def text(self) -> str:
        """What the page shows, as a person would read it."""
        return self.evaluate("document.body ? document.body.innerText : ''") or ""

    def wait_for_text(self, *needles: str, timeout: float = 60.0) -> str:
        """Poll until every needle is on the page; the page's text. BrowserError names what is missing."""
        deadline = time.monotonic() + timeout
        while True:
            text = self.text()
            missing = [n for n in needles if n not in text]
            if not missing:
                return text
            if time.monotonic() >= deadline:
                raise BrowserError(f"not on the page after {timeout:.0f}s: {missing}; it shows: "
                                   f"{' '.join(text.split())[:400]!r}")
            time.sleep(0.5)

    def click_all(self, selector: str) -> int:
        """Click every element matching a CSS selector; how many there were."""
        return int(self.evaluate(
            f"(() => {{ const els = [...document.querySelectorAll({json.dumps(selector)})];"
            " els.forEach(e => e.click()); return els.length; })()"))

    def screenshot(self, path: Path) -> Path:
        data = self.page("Page.captureScreenshot", format="png")["data"]
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(base64.b64decode(data))
        return path
