"""``ppmp study --dashboard``: a real optuna-dashboard on the storage of a tiny real study, checked over its
REST API and in a real headless Chromium (the trials, the parameter importances), then stopped with Ctrl-C.

The screenshots go to a temporary folder, or to $PPMP_UI_SCREENSHOTS (as tests/test_ui.py's)."""

from __future__ import annotations

import json
import queue
import signal
import subprocess
import sys
import threading
import time
import urllib.request
from pathlib import Path

import optuna
import pytest
import yaml

from harness.tools.dashboard import DashboardConfig
from harness.tools.ui import check_port, free_port
from ppmp.cli import main
from tests.conftest import ROOT, TINY
from tests.sockets import descendants, listening, needs_proc, not_loopback

pytest.importorskip("optuna_dashboard", reason="pip install optuna-dashboard (the `dashboard` extra)")
#: A study, then a server process that imports torch, sklearn and optuna-dashboard: its start took 111 s
#: at load 11 on this 2-core machine (py-spy: all of it imports), so the limits are generous.
pytestmark = pytest.mark.timeout(1500)

NAME = "dash"
#: 2 x 2 grid points of N_Q x N_P, one seed each: four COMPLETE trials, enough for fANOVA importances.
SPACE = {"n_q": {"values": [30, 90]}, "n_p": {"values": [10, 50]}}


def write_config(path: Path) -> Path:
    path.write_text(yaml.safe_dump({
        "study": {"name": NAME, "sampler": "grid", "seeds": 1, "pruner": "none"},
        "run": {"env": "Pendulum-v1", "agent": "ppmp", "budget_steps": 80, "max_episode_steps": 20,
                "overrides": dict(TINY)},
        "search_space": SPACE}))
    return path


@pytest.fixture(scope="module")
def study(tmp_path_factory, new_store):
    """``ppmp study`` run to the end: the config file and the storage URL."""
    root = tmp_path_factory.mktemp("dashboard")
    config = write_config(root / "s.yaml")
    storage = f"sqlite:///{root / 'optuna.db'}"
    assert main(["study", str(config), "-j", "1", "--storage", storage, "--tracking-uri",
                 new_store(root / "mlflow.db"), "--out", str(root / "out")]) == 0
    trials = optuna.load_study(study_name=NAME, storage=storage).get_trials()
    assert [t.state.name for t in trials] == ["COMPLETE"] * 4
    return config, storage


def _pump(stream, q: queue.Queue) -> None:
    for line in stream:
        q.put(line.rstrip("\n"))
    q.put(None)


@pytest.fixture(scope="module")
def dashboard(study):
    """``ppmp study FILE --dashboard`` as a user starts it, in a subprocess; its URL lines."""
    config, storage = study
    port = free_port()
    proc = subprocess.Popen([sys.executable, "-m", "ppmp.cli", "study", str(config), "--storage", storage,
                             "--dashboard", "--port", str(port)], cwd=ROOT, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    out: queue.Queue = queue.Queue()
    threading.Thread(target=_pump, args=(proc.stdout, out), daemon=True).start()
    lines: list[str] = []
    deadline = time.monotonic() + 600
    while not any("all studies:" in ln for ln in lines):
        try:
            line = out.get(timeout=max(deadline - time.monotonic(), 0.1))
        except queue.Empty:
            proc.kill()
            pytest.fail(f"ppmp study --dashboard printed no URL in 600 s: {proc.communicate()[1]}")
        if line is None:
            pytest.fail(f"ppmp study --dashboard exited with {proc.wait()}: {proc.stderr.read()}")
        lines.append(line)
    yield proc, DashboardConfig(port=port), lines
    if proc.poll() is None:
        proc.kill()
        proc.wait()


def api(config: DashboardConfig, path: str) -> dict:
    with urllib.request.urlopen(config.base_url + path, timeout=30) as resp:
        return json.load(resp)


def test_the_dashboard_prints_the_studys_url_and_serves_its_trials(dashboard, study):
    _, config, lines = dashboard
    studies = api(config, "/api/studies")["study_summaries"]
    assert [s["study_name"] for s in studies] == [NAME]
    study_id = studies[0]["study_id"]
    assert lines[0] == (f"optuna-dashboard for study {NAME!r} in {study[1]}: {config.study_url(study_id)}")
    detail = api(config, f"/api/studies/{study_id}")
    assert len(detail["trials"]) == 4 and {t["state"] for t in detail["trials"]} == {"Complete"}
    importances = api(config, f"/api/studies/{study_id}/param_importances")["param_importances"][0]
    assert {p["name"] for p in importances} == {"n_q", "n_p"}


@needs_proc
def test_the_dashboard_listens_on_loopback_only(dashboard):
    proc, config, _ = dashboard
    addresses = listening(descendants(proc.pid))
    assert ("127.0.0.1", config.port) in addresses and not_loopback(addresses) == []


def test_browser_shows_the_trials_and_the_importances(dashboard, browser, screenshots):
    _, config, _ = dashboard
    study_id = api(config, "/api/studies")["study_summaries"][0]["study_id"]
    browser.goto(config.study_url(study_id))
    # the study page: its name, the history, and the importances chart with a bar per parameter
    browser.wait_for_text(NAME, "History", "Hyperparameter Importance")
    labels = _chart_labels(browser, "graph-hyperparameter-importances", {"n_q", "n_p"})
    assert {"n_q", "n_p"} <= labels, labels
    browser.evaluate("document.getElementById('graph-hyperparameter-importances').scrollIntoView()")
    png = browser.screenshot(screenshots / "dashboard-study.png")
    assert png.stat().st_size > 20_000
    browser.goto(config.study_url(study_id, "trials"))
    text = browser.wait_for_text(*(f"Trial {n}" for n in range(4)))
    assert "Complete" in text or "COMPLETE" in text
    browser.screenshot(screenshots / "dashboard-trials.png")


def _chart_labels(browser, element_id: str, wanted: set[str], timeout: float = 120.0) -> set[str]:
    """The SVG texts plotly drew in the chart ``element_id`` once they include ``wanted`` (or the timeout)."""
    js = (f"[...document.querySelectorAll('#{element_id} svg text')].map(t => t.textContent.trim())")
    deadline = time.monotonic() + timeout
    while True:
        labels = set(browser.evaluate(js) or [])
        if wanted <= labels or time.monotonic() >= deadline:
            return labels
        time.sleep(0.5)


def test_ctrl_c_stops_the_dashboard_cleanly(dashboard):
    proc, config, _ = dashboard
    proc.send_signal(signal.SIGINT)
    # the server stops at once; the interpreter's teardown (torch, pandas) takes seconds more under load
    assert proc.wait(timeout=120) == 0
    err = proc.stderr.read()
    assert "Traceback" not in err and "optuna-dashboard stopped." in err, err
    check_port(config.host, config.port)  # free again: raises if anything still listens
    with pytest.raises(OSError):
        urllib.request.urlopen(config.base_url + "/api/studies", timeout=3)


def test_a_dashboard_for_a_study_not_there_is_one_line(tmp_path, capsys):
    status = main(["study", str(write_config(tmp_path / "s.yaml")), "--dashboard", "--port", str(free_port()),
                   "--storage", f"sqlite:///{tmp_path / 'optuna.db'}"])
    err = capsys.readouterr().err.strip().splitlines()
    assert status == 2 and len(err) == 1 and f"no study {NAME!r}" in err[0], err
