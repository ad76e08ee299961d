"""``ppmp teach`` in a real X window: Xvfb at 1024 x 768, key presses from xdotool, then --replay.

Skips without Xvfb, xdotool or ImageMagick's ``import``, except under ``CI``, where .ci/run installs
them and a missing one fails. ``PPMP_TEACH_SCREENSHOTS=docs`` keeps the screenshot of the X screen
(docs/teach-window.png in docs/guide/teaching.md).
"""

from __future__ import annotations

import io
import os
import re
import shutil
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from tests.conftest import ROOT, run_cli

SCREEN = (1024, 768)
TOOLS = ("Xvfb", "xdotool", "import")


@pytest.fixture
def display() -> Iterator[str]:
    missing = [t for t in TOOLS if shutil.which(t) is None]
    if missing:
        hint = "apt-get install xvfb xdotool imagemagick"
        if os.environ.get("CI"):
            pytest.fail(f"{', '.join(missing)} not installed; .ci/run installs them ({hint})")
        pytest.skip(f"{', '.join(missing)} not installed ({hint})")
    read, write = os.pipe()
    server = subprocess.Popen(["Xvfb", "-displayfd", str(write), "-screen", "0", f"{SCREEN[0]}x{SCREEN[1]}x24",
                               "-nolisten", "tcp"], pass_fds=(write,), stdout=subprocess.DEVNULL,
                              stderr=subprocess.DEVNULL)
    os.close(write)
    number = b""
    while not number.endswith(b"\n"):  # Xvfb writes its display number once it accepts clients
        chunk = os.read(read, 16)
        if not chunk:
            break
        number += chunk
    os.close(read)
    if not number.strip():
        server.kill()
        pytest.fail("Xvfb did not start")
    try:
        yield f":{number.decode().strip()}"
    finally:
        server.terminate()
        server.wait(timeout=10)


def xdotool(display: str, *args: str, timeout: float = 60) -> str:
    out = subprocess.run(["xdotool", *args], env={**os.environ, "DISPLAY": display}, capture_output=True,
                         text=True, timeout=timeout, check=True)
    return out.stdout


def colours_in(display: str, window: str) -> int:
    """How many distinct colours the window shows now (1: nothing drawn yet)."""
    from PIL import Image

    png = subprocess.run(["import", "-display", display, "-window", window, "png:-"], capture_output=True,
                         check=True, timeout=60).stdout
    with Image.open(io.BytesIO(png)) as img:
        return len(img.convert("RGB").getcolors(maxcolors=1 << 16) or range(1 << 16))


def wait_until_drawn(display: str, window: str, timeout: float = 120) -> None:
    """Until the session shows its first (paused) frame: keys sent earlier would all land in one batch."""
    deadline = time.monotonic() + timeout
    while colours_in(display, window) < 50:
        if time.monotonic() > deadline:
            pytest.fail(f"the teaching window drew nothing within {timeout} s")
        time.sleep(0.5)


def teach_with_keys(display: str, tmp_path: Path, store: str) -> tuple[str, Path, tuple[int, int, int, int]]:
    """A real `ppmp teach` session in the X window, Right held and then Left: its run id, the screenshot
    taken while Right was held, and the window's (x, y, width, height)."""
    env = {k: v for k, v in os.environ.items() if k not in ("SDL_VIDEODRIVER", "WAYLAND_DISPLAY")}
    env["DISPLAY"] = display
    log = (tmp_path / "teach.log").open("w")
    teach = subprocess.Popen(
        [sys.executable, "-m", "ppmp.cli", "teach", "--participant", "xvfb", "--env", "Pendulum-v1",
         "--episodes", "2", "--max-episode-steps", "40", "--fps", "20", "--eval-every", "0",
         "--set", "hidden=[8,8]", "--tracking-uri", store], cwd=ROOT, env=env, stdout=log, stderr=log)
    try:
        # by pid: SDL sets WM_NAME as UTF8_STRING, which xdotool's --name does not read
        window = xdotool(display, "search", "--sync", "--onlyvisible", "--pid", str(teach.pid), timeout=120).split()[0]
        geometry = dict(line.split("=") for line in xdotool(display, "getwindowgeometry", "--shell",
                                                              window).split())
        x, y, w, h = (int(geometry[k]) for k in ("X", "Y", "WIDTH", "HEIGHT"))
        assert x >= 0 and y >= 0 and x + w <= SCREEN[0] and y + h <= SCREEN[1], geometry  # scaled to fit
        xdotool(display, "windowfocus", "--sync", window)
        wait_until_drawn(display, window)
        xdotool(display, "key", "space")  # a session starts paused
        xdotool(display, "keydown", "Right")
        time.sleep(1.0)
        shot = Path(os.environ.get("PPMP_TEACH_SCREENSHOTS") or tmp_path) / "teach-window.png"
        subprocess.run(["import", "-display", display, "-window", "root", str(shot)], check=True, timeout=60)
        time.sleep(0.3)
        xdotool(display, "keyup", "Right")
        time.sleep(0.4)
        xdotool(display, "keydown", "Left")
        time.sleep(0.8)
        xdotool(display, "keyup", "Left")
        assert teach.wait(timeout=120) == 0, (tmp_path / "teach.log").read_text()
    finally:
        if teach.poll() is None:
            teach.kill()
            teach.wait()
        log.close()
    text = (tmp_path / "teach.log").read_text()
    run_id = re.search(r": run ([0-9a-f]{32}) \(FINISHED\), 2 episodes", text)
    assert run_id, text
    return run_id.group(1), shot, (x, y, w, h)


def test_teach_in_an_x_window_takes_held_keys_as_feedback_and_replays_exactly(display, tmp_path, new_store):
    store = new_store(tmp_path / "mlflow.db")
    run_id, shot, (x, y, w, h) = teach_with_keys(display, tmp_path, store)

    from harness.human.teach import load_session
    from harness.tracking import MlflowTracker

    session = load_session(run_id, MlflowTracker(store, "human"))
    steps = [(e.episode - 1) * 40 + e.step for e in session.events]
    right = [s for s, e in zip(steps, session.events, strict=True) if list(e.h) == [1.0]]
    left = [s for s, e in zip(steps, session.events, strict=True) if list(e.h) == [-1.0]]
    assert len(session.events) == len(right) + len(left)
    # a held key is feedback on every step it is held: one unbroken stretch per key, Right before Left
    assert len(right) >= 8 and right == list(range(right[0], right[-1] + 1))
    assert len(left) >= 6 and left == list(range(left[0], left[-1] + 1))
    assert right[-1] < left[0]

    replay = run_cli("teach", "--replay", run_id, "--tracking-uri", store, env={"SDL_VIDEODRIVER": "dummy"})
    assert replay.returncode == 0, replay.stderr
    assert "returns identical to the recording" in replay.stderr
    replay_id = re.search(r"into run ([0-9a-f]{32})", replay.stderr).group(1)
    from mlflow import MlflowClient

    client = MlflowClient(store)
    for rid in (run_id, replay_id):
        cumulative = client.get_metric_history(rid, "feedback/cumulative")
        assert max(m.value for m in cumulative) == len(session.events)

    # the screenshot is of the X screen: the scaled window is on it, and it is not blank
    from PIL import Image

    with Image.open(shot) as img:
        assert img.size == SCREEN
        inside = img.convert("RGB").crop((x, y, x + w, y + h))
        assert len(set(inside.getdata())) > 50  # frame, text, key map: many colours
