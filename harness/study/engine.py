"""A study run on the grid's engine: each trial's seeds are cells for a grid executor, and this process
writes every run.

``run_study`` claims trials from the shared Optuna storage (harness/study/storage.py: the lock, the
cap, the grid points, stale trials), at most one per worker, and hands the seeds of each to the
executor (harness/grid/executors.py) one at a time: the next seed is made only when the one before it is
in, so the pruner judges a trial after each seed as before. Workers only train; their events come
back here, where ``CellWriter`` (harness/grid/orchestrator.py), the grid's single writer, opens each
seed's run under its trial's run, and this module writes the trial's run, its objective and its
Optuna state. The objective is computed from the episodes the seed's events carry: what its run
records.

This process beats the heartbeats of its trials (Optuna's, so that another process sharing the
storage fails the trials of a dead one) between events, as a grid beats its parent run's.
"""

from __future__ import annotations

import logging
import os
import socket
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, NamedTuple, Protocol

import numpy as np
from optuna.trial import TrialState

from harness import names
from harness.grid.executors import Done, Event, Executor, Task, Ticker, TrackerCall
from harness.grid.orchestrator import CellWriter
from harness.study.config import StudyConfig, budget_return, suggest
from harness.study.seeds import SeedCell
from harness.study.storage import (
    HEARTBEAT_SECONDS,
    SharedStudy,
    StudyLock,
    claim_trial,
    close_abandoned_runs,
    finish_study_run,
    join_study,
    study_run_id,
)
from harness.tracking import MlflowRun, MlflowTracker

log = logging.getLogger(__name__)


class StudyProgress(Protocol):
    """What a study tells its caller (the CLI draws progress bars from it); every call from this thread."""

    def trial_started(self, number: int, params: dict[str, Any]) -> None: ...
    def episode(self, number: int, seed_index: int, train_return: float) -> None: ...
    def seed_finished(self, number: int, seed_index: int, value: float) -> None: ...
    def trial_finished(self, number: int, state: str, value: float | None) -> None: ...


class NoProgress:
    def trial_started(self, number: int, params: dict[str, Any]) -> None: ...
    def episode(self, number: int, seed_index: int, train_return: float) -> None: ...
    def seed_finished(self, number: int, seed_index: int, value: float) -> None: ...
    def trial_finished(self, number: int, state: str, value: float | None) -> None: ...


@dataclass
class StudyReport:
    """What one study process did."""

    trials: list[tuple[int, str, float | None]] = field(default_factory=list)
    """(trial number, final state, value) of each trial this process ran, in the order they ended."""
    errors: list[str] = field(default_factory=list)
    """The first line of each failed seed's error; after the first, no new trial is claimed."""


class _Episode(NamedTuple):
    """What the objective reads of one episode, from the seed's logged metrics."""

    train_return: float
    steps: int
    env_steps: int


@dataclass
class _OpenTrial:
    trial: Any
    """The optuna.Trial."""
    params: dict[str, Any]
    run: MlflowRun
    """The trial's MLflow run (its seeds' runs sit under it)."""
    returns: list[float] = field(default_factory=list)
    """The objective of each finished seed."""
    episodes: list[_Episode] = field(default_factory=list)
    """The episodes of the seed in flight."""
    in_flight: str | None = None
    """The key of the seed cell a worker has, or None."""


def params_label(params: dict[str, Any]) -> str:
    """A trial's params as one short line (``n_q=4000 c_s=0.3``): the trial run's name, the progress rows."""
    return " ".join(f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}" for k, v in params.items())


class TrialScheduler:
    """The executor's task source and event sink for one study process.

    It holds at most ``slots`` trials open, each with at most one seed on a worker; ``next_task``
    gives a waiting trial its next seed, else claims a new trial. After a seed fails no new trial is
    claimed (a failing configuration would be claimed again and again): the open ones finish.
    """

    def __init__(self, config: StudyConfig, study: Any, storage: Any, lock: StudyLock, tracker: MlflowTracker,
                 parent_run_id: str, slots: int, progress: StudyProgress,
                 stop_requested: Callable[[], bool] = lambda: False) -> None:
        self.config, self.study, self.storage, self.lock = config, study, storage, lock
        self.tracker, self.parent_run_id, self.slots, self.progress = tracker, parent_run_id, slots, progress
        self.writer = CellWriter(tracker, parent_run_id, {})
        self.open: dict[int, _OpenTrial] = {}
        self.by_key: dict[str, int] = {}
        """seed cell key -> its trial's number."""
        self.claiming = True
        self.report = StudyReport()
        self.ticker = Ticker(stop_requested, self._beat, HEARTBEAT_SECONDS)

    # -- the task source ------------------------------------------------------------------------

    def next_task(self) -> Task | None:
        for t in self.open.values():
            if t.in_flight is None:
                return self._seed_task(t)
        if self.claiming and len(self.open) < self.slots:
            self.ticker.beat_now()  # after a stall (a suspended process), the claim's stale check must not fail ours
            trial = claim_trial(self.study, self.storage, self.config, self.lock, self._on_stale)
            if trial is None:
                self.claiming = False
                return None
            try:
                opened = self._open_trial(trial)
            except BaseException:  # not in self.open yet, so abort() would not see it
                self._fail_unopened(trial)
                raise
            return self._seed_task(opened)
        return None

    def requeue(self, task: Task) -> None:
        for cell in task.cells:  # never started: its trial gives it again
            self.open[self.by_key.pop(cell.key)].in_flight = None

    @property
    def exhausted(self) -> bool:
        return not self.claiming and not self.open

    def _on_stale(self, t: Any) -> None:
        log.warning("trial %d was abandoned by its process (no heartbeat); failed, its slot runs again", t.number)
        close_abandoned_runs(self.tracker, self.study.study_name, t.number)

    def _open_trial(self, trial: Any) -> _OpenTrial:
        config = self.config
        params = {name: suggest(trial, name, dist) for name, dist in config.space.items()}
        self.progress.trial_started(trial.number, params)
        run = self.tracker.start_run(f"trial {trial.number} {params_label(params)}", {
            **self._study_tags(trial), names.KIND: names.KIND_TRIAL, names.AGENT: config.agent,
            names.ENV: config.env_id, names.SAMPLER: config.sampler}, parent_run_id=self.parent_run_id)
        trial.set_user_attr("mlflow_run_id", run.run_id)
        trial.set_user_attr("worker", f"{socket.gethostname()}:{os.getpid()}")
        run.log_params({**params, "env": config.env_id, "agent": config.agent,
                        "budget_steps": config.budget_steps, "seeds": ",".join(map(str, config.seeds))})
        opened = self.open[trial.number] = _OpenTrial(trial, params, run)
        return opened

    def _fail_unopened(self, trial: Any) -> None:
        """A trial claimed but not opened (an interrupt or a store error in ``_open_trial``): FAIL, its run closed."""
        try:
            self.study.tell(trial, state=TrialState.FAIL)
        except Exception as exc:
            log.warning("could not fail trial %d: %s", trial.number, exc)
        close_abandoned_runs(self.tracker, self.study.study_name, trial.number)

    def _study_tags(self, trial: Any) -> dict[str, str]:
        return {names.OPTUNA_STUDY: self.study.study_name, names.OPTUNA_TRIAL: str(trial.number)}

    def _seed_task(self, t: _OpenTrial) -> Task:
        config = self.config
        resolved = config.run_config(config.seeds[len(t.returns)], t.params).resolve()
        cell = SeedCell(resolved, config.episodes * config.episode_limit, trial=t.trial.number,
                        study_tags=self._study_tags(t.trial))
        self.writer.expect(cell, t.run.run_id)
        self.by_key[cell.key] = t.trial.number
        t.in_flight, t.episodes = cell.key, []
        return Task((cell,))

    # -- the events -------------------------------------------------------------------------------

    def on_event(self, event: Event) -> None:
        number = self.by_key.get(event.key)
        if number is None:
            return  # a Progress of a seed already done
        t = self.open[number]
        if isinstance(event, TrackerCall) and event.method == "log_metrics" and names.TRAIN_RETURN in event.args[0]:
            metrics = event.args[0]
            t.episodes.append(_Episode(metrics[names.TRAIN_RETURN], int(metrics[names.EPISODE_LENGTH]),
                                       int(metrics[names.ENV_STEPS])))
            self.progress.episode(number, len(t.returns), metrics[names.TRAIN_RETURN])
        if not isinstance(event, Done):
            self.writer.handle(event)
            return
        value = None
        if event.error is None:
            value = budget_return(t.episodes, self.config.budget_steps)
            self.writer.runs[event.key].log_metrics({names.BUDGET_RETURN: value}, step=0)
        self.writer.handle(event)
        del self.by_key[event.key]
        self.writer.forget(event.key)
        t.in_flight = None
        if value is None:
            self._failed(t, event.error or "")
        else:
            self._seed_done(t, value)

    def _seed_done(self, t: _OpenTrial, value: float) -> None:
        trial, seeds = t.trial, self.config.seeds
        i = len(t.returns)
        t.returns.append(value)
        running = float(np.mean(t.returns))
        trial.set_user_attr("seed_returns", t.returns)
        trial.report(running, i)
        t.run.log_metrics({f"{names.SEED_RETURN}{seeds[i]}": value}, step=0)
        t.run.log_metrics({names.OBJECTIVE_RUNNING: running}, step=i)
        self.progress.seed_finished(trial.number, i, value)
        if i + 1 < len(seeds) and trial.should_prune():
            t.run.set_tags({names.OPTUNA_STATE: "PRUNED"})
            t.run.end("FINISHED")
            self.study.tell(trial, state=TrialState.PRUNED)
            self._close(t, "PRUNED", None)
        elif i + 1 == len(seeds):
            objective = float(np.mean(t.returns))
            t.run.log_metrics({names.OBJECTIVE: objective}, step=len(t.returns))
            t.run.set_tags({names.OPTUNA_STATE: "COMPLETE"})
            t.run.end("FINISHED")
            self.study.tell(trial, objective)
            self._close(t, "COMPLETE", objective)

    def _failed(self, t: _OpenTrial, error: str) -> None:
        self.claiming = False
        lines = error.strip().splitlines()
        self.report.errors.append(f"trial {t.trial.number}: {lines[-1] if lines else 'failed'}")
        t.run.log_text(error, "traceback.txt")
        self._end(t, "FAILED")
        self._close(t, "FAIL", None)

    def _end(self, t: _OpenTrial, status: str) -> None:
        """End a trial that did not finish: its run ``status``, its Optuna state FAIL."""
        try:
            t.run.set_tags({names.OPTUNA_STATE: "FAIL"})
            t.run.end(status)
        except Exception as exc:  # the store itself may be what failed
            log.warning("could not end the run of trial %d: %s", t.trial.number, exc)
        try:
            self.study.tell(t.trial, state=TrialState.FAIL)
        except Exception as exc:
            log.warning("could not fail trial %d: %s", t.trial.number, exc)

    def _close(self, t: _OpenTrial, state: str, value: float | None) -> None:
        del self.open[t.trial.number]
        self.report.trials.append((t.trial.number, state, value))
        self.progress.trial_finished(t.trial.number, state, value)

    def on_tick(self) -> None:
        self.ticker.tick()

    def _beat(self) -> None:
        """Mark the open trials alive (their Optuna heartbeats)."""
        for t in self.open.values():
            try:
                self.storage.record_heartbeat(t.trial._trial_id)
            except Exception as exc:  # a busy database must not stop the study
                log.warning("heartbeat of trial %d failed: %s", t.trial.number, exc)

    def abort(self, status: str) -> None:
        """End what an interrupt or an error left open: the seeds' runs and the trials (``status``)."""
        self.writer.kill_open()
        for t in list(self.open.values()):
            self._end(t, status)
            self._close(t, "FAIL", None)


def run_study(config: StudyConfig, storage_url: str, tracker: MlflowTracker, executor: Executor,
              progress: StudyProgress | None = None, stop_requested: Callable[[], bool] = lambda: False,
              shared: SharedStudy | None = None) -> StudyReport:
    """Claim and run trials on ``executor`` until the study's cap (or grid) is covered or a seed fails;
    safe to run in many processes on one storage. KeyboardInterrupt (or ``stop_requested``) ends the
    open trials FAIL and their runs KILLED, and is raised again. ``shared``: the study already joined
    (``join_study``), as the CLI does to show it before the first trial."""
    progress = progress or NoProgress()
    shared = shared or join_study(config, storage_url)
    study, storage, lock = shared.study, shared.storage, shared.lock
    parent = study_run_id(study, tracker, storage_url, lock)
    scheduler = TrialScheduler(config, study, storage, lock, tracker, parent, max(1, executor.workers or 1),
                               progress, stop_requested)
    try:
        executor.run(scheduler, scheduler.on_event, scheduler.on_tick)
    except BaseException as exc:
        scheduler.abort("KILLED" if isinstance(exc, KeyboardInterrupt) else "FAILED")
        raise
    finish_study_run(study, tracker, parent, lock)
    return scheduler.report
