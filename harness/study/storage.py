"""How several processes share one Optuna study: storage, a study lock, claiming trials, heartbeats.

Optuna's distributed convention: every worker (``ppmp study``, on any
machine) opens the same storage URL and study name and takes trials until
the study is covered. What Optuna does not give is an exact global cap and a
grid evaluated once under concurrency, so the step "count the trials, then
start one" runs under a study lock: a file lock beside a SQLite file (one
machine), an advisory lock on PostgreSQL. A worker beats a heartbeat while it
trains; a killed worker's trial goes stale, is failed, and its slot (or grid
point) is run again, with its MLflow runs marked FAILED.

Here a "worker" is a study process (``ppmp study``, the driver of its own
grid executor; harness/study/engine.py): it claims the trials, beats their
heartbeats and writes their runs. Its executor's processes only train.
"""

from __future__ import annotations

import contextlib
import fcntl
import hashlib
import json
import logging
import os
import threading
import warnings
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import Any

import optuna
from optuna.trial import TrialState

from harness import names
from harness.study.config import StudyConfig, StudyConfigError
from harness.tracking import MlflowRun, MlflowTracker, with_retry

log = logging.getLogger(__name__)

DEFAULT_STORAGE_FILE = "optuna.db"
#: Study user attribute holding the configuration a study was created with.
CONFIG_ATTR = "ppmp_config"
HEARTBEAT_SECONDS = int(os.environ.get("PPMP_STUDY_HEARTBEAT_S", "60"))
"""A study process marks its open trials alive this often; one silent for 3x this long is failed (a dead process's)."""


def default_storage_url(project_dir: Path | None = None) -> str:
    """A SQLite file in the project folder (the working directory)."""
    return f"sqlite:///{(project_dir or Path.cwd()).resolve() / DEFAULT_STORAGE_FILE}"


def sqlite_file(url: str) -> Path | None:
    """The database file of a ``sqlite:///PATH`` URL (None for other URLs and in-memory SQLite)."""
    if url.startswith("sqlite:///") and url[len("sqlite:///"):] not in ("", ":memory:"):
        return Path(url[len("sqlite:///"):]).resolve()
    return None


def redact(url: str) -> str:
    """The URL with any password hidden (for messages and tags)."""
    try:
        from sqlalchemy.engine import make_url  # sqlalchemy (Optuna's; a third of a second): where a URL is read

        return make_url(url).render_as_string(hide_password=True)
    except Exception:
        return url


def check_storage_url(url: str) -> None:
    """One-line errors for a storage URL that cannot work (before any trial runs)."""
    from sqlalchemy.engine import make_url  # sqlalchemy: as in redact()
    from sqlalchemy.exc import ArgumentError

    try:
        parsed = make_url(url)
    except ArgumentError:
        raise StudyConfigError(f"storage {url!r} is not an RDB URL (e.g. sqlite:///optuna.db, "
                               "postgresql://user@host/db)") from None
    if parsed.get_backend_name() == "sqlite":
        path = sqlite_file(url)
        if path is None:
            raise StudyConfigError(f"storage {url!r}: use a file (sqlite:///PATH); other processes cannot "
                                   "share an in-memory database")
        if not path.parent.is_dir():
            raise StudyConfigError(f"storage {url}: folder {path.parent} does not exist")


def open_storage(url: str):
    """An RDBStorage with heartbeats, so trials of a killed worker are failed and not waited for."""
    kwargs: dict[str, Any] = {}
    if sqlite_file(url):
        kwargs["engine_kwargs"] = {"connect_args": {"timeout": 60}}
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
            return optuna.storages.RDBStorage(url, heartbeat_interval=HEARTBEAT_SECONDS,
                                              grace_period=3 * HEARTBEAT_SECONDS, **kwargs)
    except Exception as exc:
        raise StudyConfigError(f"cannot open Optuna storage {redact(url)}: {str(exc).splitlines()[0]}") from None


class StudyLock:
    """Serialises "count the trials, then start one" across every process sharing the study.

    SQLite (one machine): an exclusive flock on ``<db>.lock``. PostgreSQL: a
    session advisory lock. Other databases: no lock, and the cap may be
    overshot by up to (workers - 1) trials (a warning says so once).
    """

    def __init__(self, url: str, study_name: str) -> None:
        self.url, self.study_name = url, study_name
        self._file = sqlite_file(url)
        self._engine = None
        self._key = int.from_bytes(hashlib.sha256(f"ppmp-study:{study_name}".encode()).digest()[:8],
                                   "big", signed=True)
        self._thread_lock = threading.Lock()
        if self._file is None:
            from sqlalchemy import create_engine  # sqlalchemy: as in redact(); only for a non-SQLite storage
            from sqlalchemy.engine import make_url
            from sqlalchemy.pool import NullPool

            if make_url(url).get_backend_name() == "postgresql":
                try:
                    self._engine = create_engine(url, poolclass=NullPool)
                except Exception as exc:  # e.g. no driver installed
                    raise StudyConfigError(f"cannot use storage {redact(url)}: {str(exc).splitlines()[0]}") from None
            else:
                log.warning("no cross-process lock for %s: the trial cap may be overshot by concurrent workers",
                            redact(url))

    @contextlib.contextmanager
    def __call__(self) -> Iterator[None]:
        with self._thread_lock:
            if self._file is not None:
                with open(f"{self._file}.lock", "a+") as fh:
                    fcntl.flock(fh, fcntl.LOCK_EX)
                    try:
                        yield
                    finally:
                        fcntl.flock(fh, fcntl.LOCK_UN)
            elif self._engine is not None:
                from sqlalchemy import text  # sqlalchemy: as in redact()

                with self._engine.connect() as conn:
                    conn.execute(text("SELECT pg_advisory_lock(:k)"), {"k": self._key})
                    try:
                        yield
                    finally:
                        conn.execute(text("SELECT pg_advisory_unlock(:k)"), {"k": self._key})
            else:
                yield


def make_sampler(config: StudyConfig, trial_number: int | None = None):
    """The study's sampler; for tpe/random seeded per trial number, so workers never draw alike."""
    seed = config.sampler_seed if trial_number is None else config.sampler_seed * 1_000_003 + trial_number
    if config.sampler == "grid":
        return optuna.samplers.GridSampler(config.grid_values, seed=config.sampler_seed)
    if config.sampler == "tpe":
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
            return optuna.samplers.TPESampler(seed=seed, constant_liar=True)
    return optuna.samplers.RandomSampler(seed=seed)


def make_pruner(config: StudyConfig):
    if config.pruner == "none":
        return optuna.pruners.NopPruner()
    return optuna.pruners.MedianPruner(n_startup_trials=config.pruner_startup_trials, n_warmup_steps=0)


@dataclass(frozen=True)
class SharedStudy:
    """A study opened on its shared storage, with the lock every process sharing it takes."""

    storage: Any
    study: Any
    lock: StudyLock


def join_study(config: StudyConfig, storage_url: str) -> SharedStudy:
    """Open the storage (its tables made once, under the lock) and create or join the study (``open_study``)."""
    lock = StudyLock(storage_url, config.name)
    with lock():  # processes started together must not both create the storage's tables
        storage = open_storage(storage_url)
    return SharedStudy(storage, open_study(config, storage, storage_url, lock), lock)


def open_study(config: StudyConfig, storage, storage_url: str, lock: StudyLock):
    """Create the study or join it; refuse one created with a different configuration."""
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    with lock():
        study = optuna.create_study(storage=storage, study_name=config.name, direction="maximize",
                                    sampler=make_sampler(config), pruner=make_pruner(config),
                                    load_if_exists=True)
        mine, stored = config.fingerprint(), study.user_attrs.get(CONFIG_ATTR)
        if stored is None:
            study.set_user_attr(CONFIG_ATTR, mine)
        elif stored != mine:
            differ = sorted(k for k in set(mine) | set(stored) if mine.get(k) != stored.get(k))
            raise StudyConfigError(f"study {config.name!r} in {redact(storage_url)} was created with a different "
                                   f"{', '.join(differ)}; use another --study-name (or the same config)")
    return study


def _param_key(params: Mapping[str, Any]) -> str:
    return json.dumps({k: params[k] for k in sorted(params)}, default=str)


def claim_trial(study, storage, config: StudyConfig, lock: StudyLock, on_stale=None):
    """Start the next trial of the study, or None when the cap is reached or the grid is covered.

    Under the lock: stale trials (a dead worker's) are failed; trials that
    failed do not count toward the cap, so their slot (or grid point) is run
    again; a grid point is enqueued only if no live or finished trial holds it.
    ``on_stale(trial)`` is called for each trial failed here.
    """
    with lock(), warnings.catch_warnings():
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        # Optuna warns that heartbeats are meant for Study.optimize; this loop beats itself (heartbeat()).
        warnings.filterwarnings("ignore", "Heartbeat of storage", UserWarning)
        running = {t.number for t in study.get_trials(deepcopy=False, states=(TrialState.RUNNING,))}
        optuna.storages.fail_stale_trials(study)
        trials = study.get_trials(deepcopy=False)
        for t in trials:
            if t.number in running and t.state == TrialState.FAIL and on_stale is not None:
                on_stale(t)
        if not any(t.state == TrialState.WAITING for t in trials):
            live = [t for t in trials if t.state != TrialState.FAIL]
            if len(live) >= config.trial_cap:
                return None
            if config.sampler == "grid":
                taken = {_param_key(t.system_attrs.get("fixed_params") or t.params) for t in live}
                point = next((p for p in config.grid_points() if _param_key(p) not in taken), None)
                if point is None:
                    return None
                study.enqueue_trial(point)
        trial = study.ask()
        try:
            storage.record_heartbeat(trial._trial_id)  # from now on a dead process's trial goes stale
        except BaseException:  # a RUNNING trial without a heartbeat never goes stale: it would hold its slot for good
            study.tell(trial, state=TrialState.FAIL)
            raise
    if config.sampler != "grid":
        study.sampler = make_sampler(config, trial.number)
    return trial


def study_run_id(study, tracker: MlflowTracker, storage_url: str, lock: StudyLock) -> str:
    """The MLflow run for the whole study: made by the first process, found by the others."""
    key = f"mlflow_run_id:{tracker.uri}#{tracker.experiment}"
    with lock():
        run_id = study.user_attrs.get(key)
        if run_id is not None:
            try:
                run = with_retry(lambda: tracker.client.get_run(run_id), "get study run")
                if run.info.lifecycle_stage == "active":
                    if run.info.status != "RUNNING":
                        with_retry(lambda: tracker.client.update_run(run_id, status="RUNNING"), "reopen run")
                    return run_id
            except Exception:  # deleted from the tracking store: make a new one
                pass
        mrun = tracker.start_run(f"study {study.study_name}", {
            names.OPTUNA_STUDY: study.study_name, names.KIND: names.KIND_STUDY,
            names.OPTUNA_STORAGE: redact(storage_url)},
            description=f"Optuna study {study.study_name}; open it with: {dashboard_command(storage_url)}")
        study.set_user_attr(key, mrun.run_id)
        return mrun.run_id


def dashboard_command(storage_url: str) -> str:
    return f"optuna-dashboard {redact(storage_url)}"


def close_abandoned_runs(tracker: MlflowTracker, study_name: str, trial_number: int) -> None:
    """Mark the MLflow runs of a dead process's trial FAILED: the trial's run and its seeds' runs.

    Found by their tags (``optuna.study``, ``optuna.trial``), not by the run id the trial notes: a
    process killed between making the trial's run and noting its id leaves the run all the same.
    """
    quote = "'" if "'" not in study_name else '"'
    where = (f"tags.`{names.OPTUNA_STUDY}` = {quote}{study_name}{quote} "
             f"and tags.`{names.OPTUNA_TRIAL}` = '{trial_number}' and attributes.status = 'RUNNING'")
    try:
        runs = with_retry(lambda: tracker.client.search_runs([tracker.experiment_id], where), "find trial runs")
        for run in runs:
            with_retry(partial(tracker.client.set_tag, run.info.run_id, names.OPTUNA_STATE, "FAIL"), "tag run")
            with_retry(partial(tracker.client.set_terminated, run.info.run_id, "FAILED"), "end run")
    except Exception as exc:  # the study must go on even if the tracking store disagrees
        log.warning("could not close the MLflow runs of an abandoned trial: %s", exc)


def finish_study_run(study, tracker: MlflowTracker, run_id: str, lock: StudyLock) -> None:
    """Log the study's state on its run; end it FINISHED once no trial is running or waiting (under the lock:
    a process claiming a trial meanwhile must not find its study run ended)."""
    with lock():
        _finish_study_run(study, tracker, run_id)


def _finish_study_run(study, tracker: MlflowTracker, run_id: str) -> None:
    trials = study.get_trials(deepcopy=False)
    counts = {s.name.lower(): sum(t.state == s for t in trials) for s in TrialState}
    run = MlflowRun(tracker.client, run_id)
    metrics = {f"{names.STUDY_TRIALS}{k}": float(v) for k, v in counts.items() if k != "waiting"}
    complete = [t for t in trials if t.state == TrialState.COMPLETE]
    if complete:
        metrics[names.BEST_OBJECTIVE] = max(t.value for t in complete)
    run.log_metrics(metrics, step=len(trials))
    run.flush()
    if not counts["running"] and not counts["waiting"]:
        run.end("FINISHED")


def load_study(config: StudyConfig, storage_url: str):
    """The stored study (for reports), or a one-line error if it does not exist."""
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    try:
        return optuna.load_study(study_name=config.name, storage=open_storage(storage_url))
    except KeyError:
        raise StudyConfigError(f"no study {config.name!r} in {redact(storage_url)}") from None
