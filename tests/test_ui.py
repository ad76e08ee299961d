"""``ppmp ui``: a real ``mlflow server`` on a store made by a tiny real grid, checked through MLflow's
REST API and in a real headless Chromium, then stopped with Ctrl-C leaving no server process.

One server for the module (it takes seconds to start). The screenshots go to a temporary folder, or
to $PPMP_UI_SCREENSHOTS (``PPMP_UI_SCREENSHOTS=docs .venv/bin/python -m pytest tests/test_ui.py``
refreshes the ones docs/guide/browsing.md shows).
"""

from __future__ import annotations

import json
import os
import queue
import re
import signal
import socket
import subprocess
import sys
import threading
import time
import urllib.parse
import urllib.request
from dataclasses import dataclass
from pathlib import Path

import pytest
import yaml

from harness.config import RunConfig
from harness.loop import run_name, run_tags
from harness.tools.ui import VIEW_TAG, UiConfig, check_port, free_port, runs_view_state, server_url
from ppmp.cli import main
from tests.browser import BrowserError, Chromium
from tests.conftest import ROOT, TINY
from tests.sockets import descendants, listening, needs_proc, not_loopback

EXPERIMENT = "tiny-grid"
AGENT = "ppmp"
#: (error rate, seed) per cell: a 2 x 2 grid of PPMP on Pendulum with the oracle teacher.
CELLS = [(0.0, 0), (0.0, 1), (0.2, 0), (0.2, 1)]


@dataclass(frozen=True)
class GridStore:
    """What a finished grid leaves in a store, as the checks need it."""

    uri: str
    path: Path
    experiment_id: str
    parent_id: str
    parent_name: str
    description: str
    children: dict[str, RunConfig]
    """run id -> the cell's config"""


def make_tiny_grid_store(root: Path) -> GridStore:
    """A store made by a tiny real grid: ``tiny.yaml`` run by the grid orchestrator (as ``ppmp grid``
    does, in this process), then the parent run and its children read back from the store."""
    from mlflow.tracking import MlflowClient

    from harness.grid.executors import make_executor
    from harness.grid.orchestrator import run_grid
    from harness.grid.spec import load_grid

    uri = f"sqlite:///{root / 'mlflow.db'}"
    path = root / "tiny.yaml"
    path.write_text(yaml.safe_dump({
        "agents": [AGENT], "envs": ["Pendulum-v1"], "error_rates": sorted({e for e, _ in CELLS}),
        "seeds": sorted({s for _, s in CELLS}), "episodes": 2, "max_episode_steps": 30,
        "eval_every": 1, "eval_episodes": 1, "overrides": {AGENT: dict(TINY)}}, sort_keys=False))
    grid = load_grid(path)
    outcome = run_grid(grid, make_executor("local", 1, None), uri, EXPERIMENT, command=f"ppmp grid {path}")
    assert (outcome.finished, outcome.failed) == (len(CELLS), [])
    client = MlflowClient(uri)
    parent = client.get_run(outcome.parent_run_id)
    configs = {c.key: c.config for c in grid.cells}
    runs = client.search_runs([outcome.experiment_id], f"tags.mlflow.parentRunId = '{parent.info.run_id}'")
    children = {r.info.run_id: configs[r.data.tags["cell_key"]] for r in runs}
    return GridStore(uri, root / "mlflow.db", outcome.experiment_id, parent.info.run_id, parent.info.run_name,
                     parent.data.tags["mlflow.note.content"], children)


@pytest.fixture(scope="module")
def grid(tmp_path_factory) -> GridStore:
    return make_tiny_grid_store(tmp_path_factory.mktemp("ui-store"))


@dataclass
class RunningUi:
    proc: subprocess.Popen
    config: UiConfig
    stdout: list[str]
    stderr: queue.Queue


@pytest.fixture(scope="module")
def ui(grid: GridStore):
    """``ppmp ui`` as a user starts it, in a subprocess; stopped (if a test has not) at the end."""
    config = UiConfig(grid.uri, port=free_port())
    proc = subprocess.Popen([sys.executable, "-m", "ppmp.cli", "ui", "--port", str(config.port),
                             "--tracking-uri", grid.uri], cwd=ROOT, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    lines: queue.Queue = queue.Queue()
    errors: queue.Queue = queue.Queue()
    threading.Thread(target=_pump, args=(proc.stdout, lines), daemon=True).start()
    threading.Thread(target=_pump, args=(proc.stderr, errors), daemon=True).start()
    stdout: list[str] = []
    deadline = time.monotonic() + 240
    while not any(EXPERIMENT in ln for ln in stdout):
        try:
            stdout.append(lines.get(timeout=max(deadline - time.monotonic(), 0.1)))
        except queue.Empty:
            proc.kill()
            pytest.fail(f"ppmp ui printed no URL in 240 s; stderr: {_drain(errors)}")
        if stdout[-1] is None:
            pytest.fail(f"ppmp ui exited with {proc.wait()}: {_drain(errors)}")
    yield RunningUi(proc, config, stdout, errors)
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout=60)
        except subprocess.TimeoutExpired:
            proc.kill()


def _pump(stream, q: queue.Queue) -> None:
    for line in stream:
        q.put(line.rstrip("\n"))
    q.put(None)


def _drain(q: queue.Queue) -> str:
    out = []
    while not q.empty():
        item = q.get()
        if item is not None:
            out.append(item)
    return "\n".join(out)


def rest(config: UiConfig, endpoint: str, body: dict | None = None, **query) -> dict:
    """GET (or POST with a JSON body) one of MLflow's REST endpoints."""
    url = f"{config.base_url}/api/2.0/mlflow/{endpoint}"
    if query:
        url += "?" + urllib.parse.urlencode(query)
    data = json.dumps(body).encode() if body is not None else None
    req = urllib.request.Request(url, data=data, headers={"Content-Type": "application/json"})
    with urllib.request.urlopen(req, timeout=30) as resp:
        return json.load(resp)


def processes_mentioning(text: str) -> list[int]:
    """Live processes whose command line or environment contains ``text`` (the unique store path)."""
    found = []
    needle = text.encode()
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit() or int(entry.name) == os.getpid():
            continue
        try:
            state = (entry / "stat").read_text().rsplit(")", 1)[1].split()[0]
            blob = (entry / "cmdline").read_bytes() + (entry / "environ").read_bytes()
        except (OSError, IndexError):
            continue
        if state not in ("Z", "X") and needle in blob:
            found.append(int(entry.name))
    return found


# -- the server and its REST API -------------------------------------------------------------------

def test_ppmp_ui_prints_a_url_per_experiment_and_answers_health(ui: RunningUi, grid: GridStore):
    assert any(ln.startswith(f"MLflow UI for {grid.uri}: {ui.config.base_url}/#/") for ln in ui.stdout)
    exp_line = next(ln for ln in ui.stdout if EXPERIMENT in ln)
    assert exp_line.split()[-1] == ui.config.url(grid.experiment_id, view=True)
    assert "#/experiments/" in exp_line and "workflowType=machine_learning" in exp_line
    with urllib.request.urlopen(ui.config.base_url + "/health", timeout=10) as resp:
        assert resp.status == 200 and resp.read().strip() == b"OK"


@needs_proc
def test_the_ui_listens_on_loopback_only(ui: RunningUi):
    """ppmp ui's default host: every socket of the server and its workers is on 127.0.0.1 (ppmp ui, the mlflow
    CLI, uvicorn), none on the machine's network address."""
    addresses = listening(descendants(ui.proc.pid))
    assert ("127.0.0.1", ui.config.port) in addresses
    assert not_loopback(addresses) == []


def test_a_servers_url_brackets_ipv6_and_reaches_a_server_on_every_interface_through_loopback():
    assert server_url("127.0.0.1", 5000) == "http://127.0.0.1:5000"
    assert server_url("::1", 5000) == "http://[::1]:5000"
    assert server_url("0.0.0.0", 8080) == server_url("::", 8080) == "http://127.0.0.1:8080"
    assert UiConfig("sqlite:///x.db", host="::1", port=5001).base_url == "http://[::1]:5001"


def test_the_printed_url_opens_the_runs_table_with_returns_and_feedback_shown(ui, grid, browser):
    # before any test leaves column choices in the browser's localStorage: what a first visit shows
    exp = rest(ui.config, "experiments/get", experiment_id=grid.experiment_id)["experiment"]
    assert {t["key"]: t["value"] for t in exp.get("tags", [])}[VIEW_TAG] == runs_view_state()
    browser.goto(ui.config.url(grid.experiment_id, view=True))
    text = browser.wait_for_text(grid.parent_name, "train/return", "eval/return", "feedback/cumulative")
    assert "error_rate" in text and "invalid" not in text and "does not exist" not in text


def test_rest_api_finds_the_grid_runs_with_names_tags_and_nesting(ui: RunningUi, grid: GridStore):
    exp = rest(ui.config, "experiments/get-by-name", experiment_name=EXPERIMENT)["experiment"]
    assert exp["experiment_id"] == grid.experiment_id
    runs = rest(ui.config, "runs/search", {"experiment_ids": [exp["experiment_id"]], "max_results": 100})["runs"]
    by_id = {r["info"]["run_id"]: r for r in runs}
    assert set(by_id) == {grid.parent_id, *grid.children}

    parent = by_id[grid.parent_id]
    parent_tags = {t["key"]: t["value"] for t in parent["data"]["tags"]}
    assert parent["info"]["run_name"] == grid.parent_name == "grid tiny.yaml"
    assert parent["info"]["status"] == "FINISHED"
    note = parent_tags["mlflow.note.content"]
    assert note == grid.description
    assert note.startswith(f"Grid `{grid.path.parent / 'tiny.yaml'}`: {len(CELLS)} cells "
                           f"({AGENT} x Pendulum-v1 x error rates 0, 0.2 x seeds 0, 1).")
    assert "\n\nEnded: finished after " in note and f": {len(CELLS)} finished, 0 failed here; " in note
    assert parent_tags["grid_file"] == str(grid.path.parent / "tiny.yaml")
    assert (parent_tags["cells_total"], parent_tags["cells_done"], parent_tags["cells_failed"]) == (
        str(len(CELLS)), str(len(CELLS)), "0")
    assert "mlflow.parentRunId" not in parent_tags

    names = set()
    for run_id, config in grid.children.items():
        run = by_id[run_id]
        tags = {t["key"]: t["value"] for t in run["data"]["tags"]}
        metrics = {m["key"] for m in run["data"]["metrics"]}
        resolved = config.resolve(check_machine=False)
        assert run["info"]["run_name"] == run_name(resolved) == tags["mlflow.runName"]
        assert tags["mlflow.parentRunId"] == grid.parent_id
        assert {k: tags[k] for k in run_tags(resolved)} == run_tags(resolved)
        assert {"train/return", "eval/return", "feedback/rate", "feedback/cumulative"} <= metrics
        assert run["info"]["status"] == "FINISHED"
        names.add(run["info"]["run_name"])
    assert names == {f"{AGENT} err={e:g} seed={s} Pendulum-v1" for e, s in CELLS}  # readable, distinct

    # What the UI's nesting asks for: the children of the parent, found by tag.
    nested = rest(ui.config, "runs/search", {"experiment_ids": [grid.experiment_id],
                                             "filter": f"tags.mlflow.parentRunId = '{grid.parent_id}'"})["runs"]
    assert {r["info"]["run_id"] for r in nested} == set(grid.children)


def test_artifacts_are_served_from_the_stores_folder(ui: RunningUi, grid: GridStore):
    run_id, config = next(iter(grid.children.items()))
    listed = rest(ui.config, "artifacts/list", run_id=run_id)
    assert {"config.yaml", "episodes.csv", "checkpoint.pt"} <= {f["path"] for f in listed["files"]}
    assert listed["root_uri"].startswith((grid.path.parent / "mlartifacts").as_uri())
    # the endpoint the UI's artifact viewer reads
    query = urllib.parse.urlencode({"path": "config.yaml", "run_uuid": run_id})
    with urllib.request.urlopen(f"{ui.config.base_url}/get-artifact?{query}", timeout=30) as resp:
        text = resp.read().decode()
    assert "env: Pendulum-v1" in text and f"seed: {config.seed}" in text


# -- the browser -------------------------------------------------------------------------------------

EXPANDER = 'button[data-component-id*="runnamecellrenderer"]'
CLOSE_ASSISTANT = 'button[data-component-id="mlflow.assistant.chat_panel.close"]'


def _arrange_runs_table(b: Chromium, ui: RunningUi, grid: GridStore) -> None:
    """Pick the columns a person would (returns, feedback, error rate, seed) and open the grid's parent.

    Through the UI's saved view state in localStorage, as the Columns menu and the expander would
    leave it; if a later MLflow ignores it, the page still shows the runs (the test clicks too).
    """
    state = {"selectedColumns": ["metrics.`eval/return`", "metrics.`train/return`",
                                 "metrics.`feedback/cumulative`", "tags.`error_rate`", "tags.`seed`"],
             "columnOrder": ["attributes.`Run Name`", "runDateAndNestInfo", "metrics.`eval/return`",
                             "metrics.`train/return`", "metrics.`feedback/cumulative`", "tags.`error_rate`",
                             "tags.`seed`", "duration"],
             "columnWidths": {"attributes.`Run Name`": 330, "runDateAndNestInfo": 120,
                              "metrics.`feedback/cumulative`": 160},
             "runsExpanded": {grid.parent_id: True}}
    key = f'MLflowLocalStorage-1.1-ExperimentPage-["{grid.experiment_id}"]-ReactComponentState'
    b.goto(ui.config.base_url + "/")
    b.wait_for_text("MLflow")
    b.evaluate(f"localStorage.setItem({json.dumps(key)}, {json.dumps(json.dumps(state))})")


def _looks_like_a_page(png: Path) -> None:
    data = png.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    assert len(data) > 20_000, f"{png} is {len(data)} bytes: a blank page?"


def test_browser_shows_the_grid_runs_nested_under_the_parent(ui, grid, browser, screenshots):
    _arrange_runs_table(browser, ui, grid)
    browser.goto(ui.config.url(grid.experiment_id))
    browser.wait_for_text(grid.parent_name, EXPERIMENT)
    child_names = [run_name(c.resolve(check_machine=False)) for c in grid.children.values()]
    try:
        text = browser.wait_for_text(*child_names, timeout=10)
    except BrowserError:  # the saved view did not expand the parent: click its expander
        assert browser.click_all(EXPANDER) >= 1
        text = browser.wait_for_text(*child_names)
    assert text.index(grid.parent_name) < min(text.index(n) for n in child_names)  # children below it
    assert re.search(rf"{len(CELLS) + 1}\s+matching runs", text)
    browser.click_all(CLOSE_ASSISTANT)
    time.sleep(1.0)  # let the panel close and the table settle before the picture
    _looks_like_a_page(browser.screenshot(screenshots / "ui-runs.png"))


def _metric_keys(grid: GridStore) -> set[str]:
    """Every metric key a child run of the grid logged, read from the store."""
    from mlflow.tracking import MlflowClient

    client = MlflowClient(grid.uri)
    return {k for run_id in grid.children for k in client.get_run(run_id).data.metrics}


def test_browser_charts_group_metrics_by_prefix(ui, grid, browser):
    browser.goto(f"{ui.config.base_url}/#/experiments/{grid.experiment_id}/runs?workflowType=machine_learning"
                 "&compareRunsMode=CHART")
    browser.wait_for_text(grid.parent_name, "Add chart")
    # one chart section per metric prefix, with the number of metrics under it that the store holds
    # (feedback: rate, events, count, cumulative, errors); the sections render after the page's frame
    keys = _metric_keys(grid)
    sections = tuple((s, sum(k.startswith(f"{s}/") for k in keys)) for s in ("train", "eval", "feedback"))
    assert dict(sections)["feedback"] == 5 and all(n >= 1 for _, n in sections)
    deadline = time.monotonic() + 60
    while True:
        text = browser.text()
        missing = [f"{s} ({n})" for s, n in sections if not re.search(rf"(^|\n){s}\s*\({n}\)", text)]
        if not missing or time.monotonic() > deadline:
            break
        time.sleep(0.5)
    assert not missing, f"no chart section {missing}; the page shows: {' '.join(text.split())[:400]!r}"


def test_browser_shows_a_cells_run_page(ui, grid, browser, screenshots):
    run_id, config = next(iter(grid.children.items()))
    browser.goto(ui.config.url(grid.experiment_id, run_id))
    resolved = config.resolve(check_machine=False)
    text = browser.wait_for_text(run_name(resolved), "train/return", "eval/return", "feedback/rate",
                                 "Parent run", grid.parent_name)
    assert re.search(r"error_rate\s*:\s*" + re.escape(run_tags(resolved)["error_rate"]), text)
    browser.click_all(CLOSE_ASSISTANT)
    time.sleep(1.0)
    _looks_like_a_page(browser.screenshot(screenshots / "ui-run.png"))


def test_browser_shows_the_parents_description_and_children(ui, grid, browser, screenshots):
    browser.goto(ui.config.url(grid.experiment_id, grid.parent_id))
    # the Markdown note renders as text, one paragraph each: backticks gone
    shown = [para.replace("`", "") for para in grid.description.split("\n\n")]
    assert len(shown) == 4  # what the grid ran, how it started, what was left to do, how it ended
    browser.wait_for_text(grid.parent_name, *shown, "Child runs",
                          *(run_name(c.resolve(check_machine=False)) for c in grid.children.values()))
    browser.click_all(CLOSE_ASSISTANT)
    time.sleep(1.0)
    _looks_like_a_page(browser.screenshot(screenshots / "ui-parent.png"))


# -- stopping ---------------------------------------------------------------------------------------

def test_ctrl_c_stops_the_server_and_leaves_no_process(ui: RunningUi, grid: GridStore):
    before = processes_mentioning(str(grid.path))
    # ppmp ui, the mlflow CLI and its uvicorn worker (which has the store in its environment)
    assert len(before) >= 3, before
    ui.proc.send_signal(signal.SIGINT)
    assert ui.proc.wait(timeout=60) == 0
    assert "MLflow UI stopped" in _drain(ui.stderr)
    assert processes_mentioning(str(grid.path)) == []
    check_port(ui.config.host, ui.config.port)  # free again: raises if anything still listens
    with pytest.raises(OSError):
        urllib.request.urlopen(ui.config.base_url + "/health", timeout=3)


# -- one-line errors (in-process: nothing starts) -----------------------------------------------------

def _one_line_error(capsys, *args: str) -> str:
    status = main(["ui", *args])
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert status == 2 and len(lines) == 1 and "Traceback" not in err, err
    return lines[0]


def test_a_store_that_does_not_exist_yet_says_how_to_make_one(tmp_path, capsys):
    missing = tmp_path / "mlflow.db"
    line = _one_line_error(capsys, "--tracking-uri", f"sqlite:///{missing}", "--port", str(free_port()))
    assert f"no tracking store at {missing}" in line and "ppmp run" in line and "--tracking-uri" in line
    assert not missing.exists()  # not created empty by a server


def test_the_default_store_is_the_project_folders_mlflow_db(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    monkeypatch.delenv("MLFLOW_TRACKING_URI", raising=False)
    line = _one_line_error(capsys, "--port", str(free_port()))
    assert f"no tracking store at {tmp_path.resolve() / 'mlflow.db'}" in line


@pytest.mark.parametrize("make, message", [
    (lambda p: p.write_text("not a database"), "is not an MLflow store"),
    (lambda p: __import__("sqlite3").connect(p).execute("CREATE TABLE t (x)").connection.commit(),
     "not an MLflow store (no experiments/runs tables)"),
])
def test_a_file_that_is_not_an_mlflow_store_is_refused(tmp_path, capsys, make, message):
    path = tmp_path / "other.db"
    make(path)
    before = path.read_bytes()
    line = _one_line_error(capsys, "--tracking-uri", f"sqlite:///{path}", "--port", str(free_port()))
    assert message in line
    assert path.read_bytes() == before  # untouched


def test_a_port_in_use_says_so(grid: GridStore, capsys):
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        port = s.getsockname()[1]
        line = _one_line_error(capsys, "--tracking-uri", grid.uri, "--port", str(port))
    assert f"port {port} on 127.0.0.1 is already in use" in line and "--port" in line


@pytest.mark.parametrize("args, message", [
    (["--tracking-uri", "http://127.0.0.1:5000"], "is already a tracking server"),
    (["--tracking-uri", "sqlite:relative.db"], "is not of the form sqlite:///PATH"),
    (["--port", "70000"], "expected a port number in 1-65535"),
    (["--host", "no-such-host.invalid"], "cannot resolve --host"),
])
def test_bad_arguments_are_one_line(grid: GridStore, capsys, args, message):
    argv = ["--tracking-uri", grid.uri, "--port", str(free_port()), *args]
    try:
        line = _one_line_error(capsys, *argv)
    except SystemExit as exc:  # argparse's own one-line errors exit from parse_args
        assert exc.code == 2
        line = capsys.readouterr().err.strip()
        assert len(line.splitlines()) == 1
    assert message in line
