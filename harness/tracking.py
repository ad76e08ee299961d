"""Tracking: the Tracker protocol, an in-memory tracker for tests, and the MLflow tracker.

Schema (docs/guide/cli.md, "What a run records"): experiment = study; run tags agent,
env, error_rate, seed, teacher, cell_key and the provenance tags of
harness/provenance.py; params = the flattened resolved config; metrics per
episode (step = episode); artifacts: config YAML, per-episode CSV, final
checkpoint.
"""

from __future__ import annotations

import fcntl
import logging
import os
import random
import sqlite3
import time
import traceback
import urllib.error
import urllib.request
from collections import defaultdict
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from functools import partial
from pathlib import Path
from typing import Any, Protocol, TypeVar

from harness.names import NOTE, PARENT_RUN_ID
from harness.provenance import current_tags

# MLflow (seconds to import) is imported where a store is opened or written, not here: harness/loop.py imports
# this module, and grid workers, which never touch the store, train without loading it.

log = logging.getLogger(__name__)
T = TypeVar("T")

DEFAULT_DB = "mlflow.db"


class TrackingError(RuntimeError):
    """The tracking store cannot be used; the message says which and why."""


class Tracker(Protocol):
    """Where a run's params, tags, metrics and artifacts go."""

    def set_tags(self, tags: dict[str, str]) -> None: ...
    def log_params(self, params: dict[str, Any]) -> None: ...
    def log_metrics(self, metrics: dict[str, float], step: int) -> None: ...
    def log_text(self, text: str, artifact_file: str) -> None: ...
    def log_file(self, path: Path, artifact_path: str | None = None) -> None: ...


class MemoryTracker:
    """Keeps everything in dicts; for tests and for callers that want the data in hand."""

    def __init__(self) -> None:
        self.tags: dict[str, str] = {}
        self.params: dict[str, Any] = {}
        self.metrics: dict[str, list[tuple[int, float]]] = defaultdict(list)
        self.artifacts: dict[str, bytes] = {}

    def set_tags(self, tags: dict[str, str]) -> None:
        self.tags.update(tags)

    def log_params(self, params: dict[str, Any]) -> None:
        self.params.update(params)

    def log_metrics(self, metrics: dict[str, float], step: int) -> None:
        for k, v in metrics.items():
            self.metrics[k].append((step, float(v)))

    def log_text(self, text: str, artifact_file: str) -> None:
        self.artifacts[artifact_file] = text.encode()

    def log_file(self, path: Path, artifact_path: str | None = None) -> None:
        name = f"{artifact_path}/{Path(path).name}" if artifact_path else Path(path).name
        self.artifacts[name] = Path(path).read_bytes()

    def history(self, key: str) -> list[float]:
        return [v for _, v in self.metrics[key]]


# -- store resolution ------------------------------------------------------------------------------

def default_tracking_uri(project_dir: Path | None = None) -> str:
    """The embedded default: a SQLite file in the project folder (the working directory)."""
    return f"sqlite:///{(project_dir or Path.cwd()).resolve() / DEFAULT_DB}"


def resolve_tracking_uri(cli_value: str | None = None) -> str:
    """--tracking-uri, else MLFLOW_TRACKING_URI, else the embedded SQLite default."""
    return cli_value or os.environ.get("MLFLOW_TRACKING_URI") or default_tracking_uri()


def existing_store(tracking_uri: str | None, hint: str) -> str:
    """The resolved tracking URI of a store that must already exist (what reads runs).

    A server that does not answer, or a SQLite file that is not there, is a one-line TrackingError;
    ``hint`` says what to do about a missing file.
    """
    uri = resolve_tracking_uri(tracking_uri)
    check_tracking_uri(uri)
    if uri.startswith("sqlite:///") and not Path(uri[len("sqlite:///"):]).is_file():
        raise TrackingError(f"no tracking store at {uri}; {hint}")
    return uri


def check_tracking_uri(uri: str, timeout: float = 3.0) -> None:
    """Fail fast, with one line, on a store that cannot be reached or created."""
    if uri.startswith(("http://", "https://")):
        try:
            with urllib.request.urlopen(uri.rstrip("/") + "/health", timeout=timeout) as resp:
                if resp.status != 200:
                    raise TrackingError(f"tracking server {uri} answered /health with HTTP {resp.status}")
        except (urllib.error.URLError, OSError, ValueError) as exc:
            reason = getattr(exc, "reason", exc)
            raise TrackingError(f"cannot reach tracking server {uri} ({reason}); start it or pass "
                                "another --tracking-uri") from None
    elif uri.startswith("sqlite:///"):
        parent = sqlite_path(uri).parent
        if not parent.is_dir():
            raise TrackingError(f"tracking store {uri}: folder {parent} does not exist")
    elif uri.startswith("sqlite:"):
        raise TrackingError(f"tracking URI {uri!r} is not of the form sqlite:///PATH")
    elif ("://" not in uri and not uri.startswith("databricks")) or uri.startswith("file:"):
        # MLflow would take it as its file store, which it refuses ("maintenance mode") deep in a run
        path = Path(uri[len("file://"):] if uri.startswith("file://") else uri).expanduser().absolute()
        target = path if path.suffix == ".db" else path / "mlflow.db"
        raise TrackingError(f"tracking URI {uri!r} is a plain path, which MLflow's file store no longer "
                            f"takes; expected a SQLite store, sqlite:///{target} (or a server's http:// URL)")


def sqlite_path(uri: str) -> Path:
    return Path(uri[len("sqlite:///"):])


def artifact_root(uri: str) -> str | None:
    """For a SQLite store, artifacts live beside the database (not in the cwd's ./mlruns)."""
    if uri.startswith("sqlite:///"):
        return (sqlite_path(uri).parent / "mlartifacts").resolve().as_uri()
    return None


def quiet_mlflow_logs() -> None:
    """Alembic prints a dozen migration lines when a SQLite store is created."""
    for name in ("alembic", "alembic.runtime.migration", "mlflow.store.db.utils"):
        logging.getLogger(name).setLevel(logging.WARNING)
    os.environ.setdefault("MLFLOW_HTTP_REQUEST_MAX_RETRIES", "3")


def with_retry(fn: Callable[[], T], what: str, attempts: int = 12) -> T:
    """Retry SQLite's "database is locked" (several writers) with jittered backoff."""
    delay = 0.05
    for attempt in range(attempts):
        try:
            return fn()
        except Exception as exc:  # MlflowException wraps sqlalchemy's OperationalError
            text = str(exc).lower()
            if "locked" not in text and "busy" not in text or attempt == attempts - 1:
                raise
            log.debug("%s: store busy, retry %d", what, attempt + 1)
            time.sleep(delay * (1 + random.random()))
            delay = min(delay * 2, 2.0)
    raise AssertionError("unreachable")


def search_all_runs(client, experiment_id: str, filter_string: str = "") -> list[Any]:
    """Every run of the experiment that ``filter_string`` selects (MLflow's search syntax; "" for all), following
    the pages of ``client.search_runs`` (1000 runs a page), each page retried while the store is busy."""
    runs: list[Any] = []
    token = None
    while True:
        page = with_retry(partial(client.search_runs, [experiment_id], filter_string=filter_string,
                                  max_results=1000, page_token=token), "search runs")
        runs.extend(page)
        token = page.token
        if not token:
            return runs


_READY: set[str] = set()
"""SQLite stores this process has already created or checked (ensure_store)."""


def ensure_store(uri: str) -> None:
    """Create or migrate a SQLite store under a file lock, and switch it to WAL mode.

    MLflow creates a fresh store's tables and runs its schema migrations on first
    open, without a lock: processes that start together on a store that does not
    exist yet race in the migration ("duplicate column name: step"). An exclusive
    ``flock`` on ``<db>.lock`` beside the file makes them take turns; whoever comes
    second finds the tables there and only checks the schema. WAL (it persists in
    the file) lets readers (``ppmp ui``, ``ppmp report``) read while a grid
    writes. Other URIs (a tracking server) need nothing.
    """
    if not uri.startswith("sqlite:///") or uri in _READY:
        return
    quiet_mlflow_logs()
    from mlflow.store.tracking.sqlalchemy_store import SqlAlchemyStore  # MLflow (above), its logs quieted first

    db = sqlite_path(uri)
    try:
        lock = open(db.parent / f"{db.name}.lock", "a")
    except OSError as exc:  # a read-only folder: nobody can create or migrate the store there anyway
        log.debug("no lock beside %s (%s); opening it unlocked", db, exc)
        _READY.add(uri)
        return
    with lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        try:
            SqlAlchemyStore(uri, artifact_root(uri))  # creates the tables / checks the schema
            _use_wal(db)
        finally:
            fcntl.flock(lock, fcntl.LOCK_UN)
    _READY.add(uri)


def _use_wal(db: Path) -> None:
    """WAL is an optimisation: a store another process holds open in the old mode stays as it is."""
    try:
        with sqlite3.connect(db, timeout=10) as conn:
            if conn.execute("PRAGMA journal_mode").fetchone()[0].lower() != "wal":
                conn.execute("PRAGMA journal_mode=WAL")
    except sqlite3.OperationalError as exc:
        log.warning("could not switch %s to WAL mode (%s); it keeps its journal mode", db, exc)


def get_client(uri: str):
    """An MlflowClient on ``uri``; a SQLite store is created or migrated first (``ensure_store``)."""
    ensure_store(uri)
    from mlflow.tracking import MlflowClient  # MLflow (above)

    return MlflowClient(tracking_uri=uri)


def ensure_experiment(client, name: str, uri: str) -> str:
    """The experiment's id, created (with artifacts beside a SQLite store) if missing."""
    exp = with_retry(lambda: client.get_experiment_by_name(name), "get experiment")
    if exp is not None:
        if exp.lifecycle_stage == "deleted":
            with_retry(lambda: client.restore_experiment(exp.experiment_id), "restore experiment")
        return exp.experiment_id
    root = artifact_root(uri)
    try:
        return with_retry(lambda: client.create_experiment(
            name, artifact_location=f"{root}/{name}" if root else None), "create experiment")
    except Exception:
        exp = client.get_experiment_by_name(name)  # another process created it first
        if exp is None:
            raise
        return exp.experiment_id


class MlflowRun:
    """One MLflow run behind the Tracker protocol.

    Metrics are buffered and written in batches (every ``flush_seconds`` and
    at the end): one SQLite transaction per batch instead of per value keeps
    parallel workers from fighting over the database lock.
    """

    def __init__(self, client, run_id: str, flush_seconds: float = 10.0) -> None:
        self.client, self.run_id = client, run_id
        self.flush_seconds = flush_seconds
        self._pending: list[Any] = []
        self._last_flush = time.monotonic()

    @property
    def info(self):
        return self.client.get_run(self.run_id).info

    def set_tags(self, tags: dict[str, str]) -> None:
        from mlflow.entities import RunTag  # MLflow (above)

        batch = [RunTag(k, str(v)) for k, v in tags.items()]
        with_retry(lambda: self.client.log_batch(self.run_id, tags=batch), "log tags")

    def log_params(self, params: dict[str, Any]) -> None:
        from mlflow.entities import Param  # MLflow (above)

        items = [Param(k, str(v)[:6000]) for k, v in params.items()]
        for i in range(0, len(items), 100):  # MLflow accepts at most 100 params per batch
            chunk = items[i:i + 100]
            with_retry(partial(self.client.log_batch, self.run_id, params=chunk), "log params")

    def log_metrics(self, metrics: dict[str, float], step: int) -> None:
        from mlflow.entities import Metric  # MLflow (above)

        now = int(time.time() * 1000)
        self._pending.extend(Metric(k, float(v), now, int(step)) for k, v in metrics.items())
        if time.monotonic() - self._last_flush >= self.flush_seconds or len(self._pending) >= 900:
            self.flush()

    def flush(self) -> None:
        while self._pending:
            chunk, self._pending = self._pending[:900], self._pending[900:]
            with_retry(partial(self.client.log_batch, self.run_id, metrics=chunk), "log metrics")
        self._last_flush = time.monotonic()

    def log_text(self, text: str, artifact_file: str) -> None:
        with_retry(lambda: self.client.log_text(self.run_id, text, artifact_file), "log text")

    def log_file(self, path: Path, artifact_path: str | None = None) -> None:
        with_retry(lambda: self.client.log_artifact(self.run_id, str(path), artifact_path), "log artifact")

    def end(self, status: str = "FINISHED") -> None:
        self.flush()
        with_retry(lambda: self.client.set_terminated(self.run_id, status=status), "end run")


#: Where ``ppmp run`` logs unless told otherwise: MLflow's own first experiment (id 0), which every store
#: has, so a fresh store shows one default experiment, not MLflow's ``Default`` beside a ``default`` of ours.
DEFAULT_EXPERIMENT = "Default"


class MlflowTracker:
    """Opens runs in an experiment of one tracking store."""

    def __init__(self, tracking_uri: str | None = None, experiment: str = DEFAULT_EXPERIMENT,
                 check: bool = True) -> None:
        self.uri = resolve_tracking_uri(tracking_uri)
        if check:
            check_tracking_uri(self.uri)
        self.client = get_client(self.uri)
        self.experiment = experiment
        try:
            self.experiment_id = ensure_experiment(self.client, experiment, self.uri)
        except Exception as exc:
            raise TrackingError(f"cannot open tracking store {self.uri}: {str(exc).splitlines()[0]}") from None

    def start_run(self, run_name: str, tags: dict[str, str] | None = None,
                  parent_run_id: str | None = None, description: str | None = None) -> MlflowRun:
        all_tags = {**current_tags(), **(tags or {})}
        if parent_run_id:
            all_tags[PARENT_RUN_ID] = parent_run_id
        if description:
            all_tags[NOTE] = description
        run = with_retry(lambda: self.client.create_run(self.experiment_id, run_name=run_name,
                                                        tags=all_tags), "create run")
        return MlflowRun(self.client, run.info.run_id)

    @contextmanager
    def run(self, run_name: str, tags: dict[str, str] | None = None,
            parent_run_id: str | None = None) -> Iterator[MlflowRun]:
        """A run that ends FINISHED, KILLED on Ctrl-C, or FAILED (traceback saved) on error."""
        mrun = self.start_run(run_name, tags, parent_run_id)
        try:
            yield mrun
        except KeyboardInterrupt:
            mrun.end("KILLED")
            raise
        except BaseException:
            try:
                mrun.flush()
                mrun.log_text(traceback.format_exc(), "traceback.txt")
            finally:
                mrun.end("FAILED")
            raise
        else:
            mrun.end("FINISHED")
