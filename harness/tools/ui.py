"""Serve the MLflow UI (a full ``mlflow server``) on the project's tracking store.

The server runs in its own process group (its own session) so that stopping it
stops every process it started: the ``mlflow server`` CLI, the uvicorn
process(es) it spawns, and any worker they fork. Ctrl-C in a terminal reaches
only ``ppmp ui``, which then shuts the group down in order. This module does
not import mlflow: it only builds the command line and watches the process.
"""

from __future__ import annotations

import ctypes
import errno
import json
import logging
import os
import signal
import socket
import sqlite3
import subprocess
import sys
import time
import urllib.error
import urllib.parse
import urllib.request
from contextlib import closing
from dataclasses import dataclass
from pathlib import Path

from harness.tracking import artifact_root, sqlite_path

log = logging.getLogger(__name__)

#: Shown when the store is missing: how to make one.
MAKE_A_STORE = "make one with `ppmp run ...` (or `make run`) first, or name an existing store with --tracking-uri"

#: The UI's hash routes take this to open the classic "Model training" view (runs, charts)
#: instead of MLflow 3's GenAI overview; the UI stores the choice once a user toggles it.
WORKFLOW = "workflowType=machine_learning"

#: The runs table's columns an experiment opens with: the last training return (MLflow shows a metric's
#: latest value), the last greedy evaluation, the feedback given so far, then the cell's error rate and
#: seed. MLflow keeps a person's column choices in their browser and has no server-side default; its
#: Share button stores a view as the experiment tag ``mlflow.sharedViewState.KEY``, which a URL with
#: ``viewStateShareKey=KEY`` opens. ``ppmp ui`` writes that tag (``share_runs_view``) and prints such URLs.
VIEW_KEY = "ppmp-columns"
VIEW_TAG = f"mlflow.sharedViewState.{VIEW_KEY}"
RUNS_COLUMNS = ("metrics.`train/return`", "metrics.`eval/return`", "metrics.`feedback/cumulative`",
                "tags.`error_rate`", "tags.`seed`")


def runs_view_state() -> str:
    """The shared view state (JSON, as MLflow's Share button writes it) with ``RUNS_COLUMNS`` shown."""
    return json.dumps({"selectedColumns": list(RUNS_COLUMNS),
                       "columnOrder": ["attributes.`Run Name`", "runDateAndNestInfo", *RUNS_COLUMNS, "duration"],
                       "columnWidths": {"attributes.`Run Name`": 300}}, sort_keys=True)


class UiError(ValueError):
    """The UI cannot be served as asked; the message names what and what to do."""


@dataclass(frozen=True)
class UiConfig:
    """Where the UI listens and which store it shows."""

    tracking_uri: str
    """The store ``ppmp run``/``grid``/``study`` write to (a SQLite file by default)."""
    host: str = "127.0.0.1"
    """Interface to bind; 127.0.0.1 keeps the UI on this machine."""
    port: int = 5000
    """TCP port of the UI."""
    workers: int = 1
    """uvicorn worker processes; one is plenty for a person browsing (mlflow's default is 4)."""

    @property
    def base_url(self) -> str:
        return server_url(self.host, self.port)

    def url(self, experiment_id: str | None = None, run_id: str | None = None, view: bool = False) -> str:
        """A page of the UI: home, an experiment's runs (with ``view``: in the columns of ``RUNS_COLUMNS``,
        once ``share_runs_view`` has stored them), or one run."""
        route, query = "/", WORKFLOW
        if experiment_id is not None:
            route = f"/experiments/{experiment_id}"
            if run_id is not None:
                route += f"/runs/{run_id}"
            elif view:  # on /runs itself: the redirect from /experiments/ID drops the query's key
                route += "/runs"
                query += f"&viewStateShareKey={VIEW_KEY}"
        return f"{self.base_url}/#{route}?{query}"


def server_url(host: str, port: int) -> str:
    """The URL of a server this machine runs on ``host:port``: an IPv6 address in brackets, and for a server
    bound to every interface (0.0.0.0, ::) the loopback address, which reaches it from here."""
    host = "127.0.0.1" if host in ("0.0.0.0", "::", "") else host
    return f"http://[{host}]:{port}" if ":" in host else f"http://{host}:{port}"


# -- checks before starting ------------------------------------------------------------------------

def check_store(uri: str) -> None:
    """Raise UiError unless ``uri`` names a store that exists (the server would create an empty one)."""
    if uri.startswith(("http://", "https://")):
        raise UiError(f"{uri} is already a tracking server: open it in a browser, or pass --tracking-uri "
                      "with the database it serves (e.g. sqlite:///PATH/mlflow.db)")
    if uri.startswith("sqlite:///"):
        path = sqlite_path(uri)
        if not path.is_file():
            raise UiError(f"no tracking store at {path} yet: {MAKE_A_STORE}")
        _check_sqlite_store(path)
    elif uri.startswith("sqlite:"):
        raise UiError(f"tracking URI {uri!r} is not of the form sqlite:///PATH")
    elif uri.startswith("file:") or "://" not in uri:
        path = Path(urllib.parse.urlparse(uri).path if uri.startswith("file:") else uri)
        if not path.is_dir():
            raise UiError(f"no tracking store at {path} yet: {MAKE_A_STORE}")
    # Other schemes (postgresql://, mysql://, ...) are checked by the server itself at start.


def _check_sqlite_store(path: Path) -> None:
    try:
        with closing(sqlite3.connect(f"file:{path}?mode=ro", uri=True)) as con:
            tables = {r[0] for r in con.execute("SELECT name FROM sqlite_master WHERE type='table'")}
    except sqlite3.DatabaseError as exc:
        raise UiError(f"{path} is not an MLflow store ({exc}); pass --tracking-uri sqlite:///PATH/mlflow.db") \
            from None
    if "experiments" not in tables or "runs" not in tables:
        raise UiError(f"{path} is a SQLite file but not an MLflow store (no experiments/runs tables); "
                      f"{MAKE_A_STORE}")


def check_port(host: str, port: int) -> None:
    """Raise UiError if ``host:port`` cannot be listened on (in use, or not an address of this machine)."""
    if not 1 <= port <= 65535:
        raise UiError(f"port {port} is outside 1-65535")
    try:
        infos = socket.getaddrinfo(host, port, type=socket.SOCK_STREAM)
    except socket.gaierror as exc:
        raise UiError(f"cannot resolve --host {host!r} ({exc.strerror})") from None
    family, _, _, _, addr = infos[0]
    with socket.socket(family, socket.SOCK_STREAM) as s:
        # uvicorn sets SO_REUSEADDR too: a port held only by TIME_WAIT connections counts as free.
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind(addr)
        except OSError as exc:
            if exc.errno == errno.EADDRINUSE:
                raise UiError(f"port {port} on {host} is already in use (another `ppmp ui` or mlflow "
                              "server?): stop it or pass --port N") from None
            raise UiError(f"cannot listen on {host}:{port} ({exc.strerror})") from None


def free_port(host: str = "127.0.0.1") -> int:
    """A port that nothing listens on right now (for tests)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((host, 0))
        return int(s.getsockname()[1])


# -- the command ---------------------------------------------------------------------------------

def server_command(config: UiConfig) -> list[str]:
    """``mlflow server`` for the store, with artifacts served from where the harness writes them."""
    cmd = [sys.executable, "-m", "mlflow", "server", "--backend-store-uri", config.tracking_uri,
           "--host", config.host, "--port", str(config.port), "--workers", str(config.workers)]
    root = artifact_root(config.tracking_uri)
    if root is not None:
        # Experiments made by the harness already carry file:// locations beside the database;
        # this makes experiments created in the UI (mlflow-artifacts:/) land in the same folder.
        cmd += ["--artifacts-destination", root]
    return cmd


def server_env() -> dict[str, str]:
    env = dict(os.environ)
    # No telemetry pings from a local UI, and no job-runner processes (they only run GenAI scorers).
    env.setdefault("MLFLOW_DISABLE_TELEMETRY", "true")
    env.setdefault("MLFLOW_SERVER_ENABLE_JOB_EXECUTION", "false")
    env.pop("MLFLOW_TRACKING_URI", None)  # the server's own store comes from --backend-store-uri
    return env


def _pdeathsig():
    """The child-side hook that gives the server SIGTERM if ``ppmp ui`` dies outright (SIGKILL); Linux only.

    prctl is looked up here, in the parent, so the child runs nothing between fork and exec but the call.
    """
    if not sys.platform.startswith("linux"):
        return None
    try:
        prctl = ctypes.CDLL(None, use_errno=True).prctl
    except (OSError, AttributeError):
        return None
    PR_SET_PDEATHSIG = 1

    def hook() -> None:  # pragma: no cover - runs in the child
        prctl(PR_SET_PDEATHSIG, int(signal.SIGTERM))

    return hook


# -- the process group -----------------------------------------------------------------------------

def group_members(pgid: int) -> list[int]:
    """Live (non-zombie) processes of a process group, from /proc."""
    proc = Path("/proc")
    if not proc.is_dir():  # not Linux: ask the kernel whether anything is left in the group
        try:
            os.killpg(pgid, 0)
        except (ProcessLookupError, PermissionError):
            return []
        return [pgid]
    out = []
    for entry in proc.iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
        except OSError:
            continue
        # fields after the parenthesised command name: state ppid pgrp ...
        fields = stat[stat.rindex(")") + 2:].split()
        if fields[0] not in ("Z", "X") and int(fields[2]) == pgid:
            out.append(int(entry.name))
    return out


class UiServer:
    """A running ``mlflow server``: start, wait until healthy, stop the whole group.

    Use as a context manager; ``stop`` is idempotent.
    """

    def __init__(self, config: UiConfig, log_path: Path) -> None:
        self.config = config
        self.log_path = Path(log_path)
        self.proc: subprocess.Popen | None = None

    @property
    def pgid(self) -> int | None:
        return self.proc.pid if self.proc is not None else None  # a session leader's pid is its pgid

    def start(self) -> UiServer:
        check_store(self.config.tracking_uri)
        check_port(self.config.host, self.config.port)
        cmd = server_command(self.config)
        log.debug("starting %s", " ".join(cmd))
        with open(self.log_path, "ab") as logf:
            self.proc = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=logf, stderr=subprocess.STDOUT,
                                         env=server_env(), start_new_session=True,
                                         preexec_fn=_pdeathsig())
        return self

    def wait_ready(self, timeout: float = 120.0) -> None:
        """Poll /health until it answers OK; one-line UiError if the server exits or never answers."""
        assert self.proc is not None, "start() first"
        deadline = time.monotonic() + timeout
        url = self.config.base_url + "/health"
        while time.monotonic() < deadline:
            if self.proc.poll() is not None:
                raise UiError(f"mlflow server exited with status {self.proc.returncode} before it was ready: "
                              f"{self.last_log_line()} (log: {self.log_path})")
            try:
                with urllib.request.urlopen(url, timeout=2) as resp:
                    if resp.status == 200:
                        return
            except (urllib.error.URLError, OSError):
                pass
            time.sleep(0.25)
        self.stop()
        raise UiError(f"mlflow server did not answer {url} within {timeout:.0f}s (log: {self.log_path})")

    def wait(self) -> int:
        """Block until the server exits (it should not, until stopped); its exit status."""
        assert self.proc is not None
        return self.proc.wait()

    def stop(self, timeout: float = 20.0) -> None:
        """Stop the whole process group: gracefully first, SIGKILL for whatever outlives ``timeout``.

        SIGTERM goes to the mlflow CLI, which forwards it to uvicorn; once uvicorn and its workers
        are gone the CLI only tears its interpreter down (seconds of garbage collection on a busy
        machine), so it gets 2 s and is then killed. Anything left in the group gets SIGTERM, then
        SIGKILL.
        """
        if self.proc is None:
            return
        proc, pgid = self.proc, self.proc.pid
        _send(proc.send_signal, signal.SIGTERM)
        if self._wait_group(lambda members: set(members) <= {pgid}, 0.6 * timeout):
            try:
                proc.wait(timeout=2.0)
            except subprocess.TimeoutExpired:
                _send(proc.kill)
        for sig, grace in ((signal.SIGTERM, 0.4 * timeout), (signal.SIGKILL, 5.0)):
            if self._wait_group(lambda members: not members, 1.0):
                break
            log.warning("mlflow server processes %s still running; sending %s", group_members(pgid),
                        signal.Signals(sig).name)
            _send(os.killpg, pgid, sig)
            self._wait_group(lambda members: not members, grace)
        try:
            proc.wait(timeout=5)
        except subprocess.TimeoutExpired:  # pragma: no cover - it was sent SIGKILL
            pass
        self.proc = None

    def _wait_group(self, done, seconds: float) -> bool:
        """Poll the group's live members until ``done(members)`` or ``seconds`` pass."""
        proc, pgid = self.proc, self.pgid
        if proc is None or pgid is None:
            raise RuntimeError("no server process group to wait for")
        until = time.monotonic() + seconds
        while True:
            proc.poll()  # reap the leader: a zombie is not a server process
            if done(group_members(pgid)):
                return True
            if time.monotonic() >= until:
                return False
            time.sleep(0.1)

    def last_log_line(self) -> str:
        try:
            lines = [ln.strip() for ln in self.log_path.read_text(errors="replace").splitlines() if ln.strip()]
        except OSError:
            return "no log"
        for ln in reversed(lines):  # the error, not a trailing traceback frame
            if "Error" in ln or "error" in ln:
                return ln[:300]
        return lines[-1][:300] if lines else "no output"

    def __enter__(self) -> UiServer:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()


def _send(fn, *args) -> None:
    """Signal a process (group) that may already be gone."""
    try:
        fn(*args)
    except (ProcessLookupError, PermissionError):
        pass


def share_runs_view(config: UiConfig, experiments: list[dict]) -> None:
    """Store ``runs_view_state`` as each experiment's ``VIEW_TAG`` where it is not already (the one write
    ``ppmp ui`` makes: a tag the UI reads, beside the runs, which it leaves as they are)."""
    state = runs_view_state()
    for exp in experiments:
        if any(t.get("key") == VIEW_TAG and t.get("value") == state for t in exp.get("tags", [])):
            continue
        body = json.dumps({"experiment_id": exp["experiment_id"], "key": VIEW_TAG, "value": state}).encode()
        req = urllib.request.Request(config.base_url + "/api/2.0/mlflow/experiments/set-experiment-tag", data=body,
                                     headers={"Content-Type": "application/json"})
        with urllib.request.urlopen(req, timeout=10):
            pass


def list_experiments(config: UiConfig, limit: int = 50) -> list[dict]:
    """The store's active experiments, newest first, through the server's REST API."""
    body = json.dumps({"max_results": limit, "order_by": ["last_update_time DESC"]}).encode()
    req = urllib.request.Request(config.base_url + "/api/2.0/mlflow/experiments/search", data=body,
                                 headers={"Content-Type": "application/json"})
    with urllib.request.urlopen(req, timeout=10) as resp:
        return json.load(resp).get("experiments", [])
