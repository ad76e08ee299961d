"""Running a grid: resume from the store, one parent run, and the single writer of the cell runs.

The grid process is the only process that writes to the tracking store.
Workers (harness/grid/executors.py) send their Tracker calls as events; this
module replays them onto each cell's MLflow run (``MlflowRun`` batches
metrics and retries a busy SQLite). With one writer, "database is locked"
cannot cost a metric at any ``-j``, and the same holds for Ray workers on
other machines.

Resume: a cell whose ``cell_key`` has a FINISHED run in the experiment is
skipped (``rerun_other_code`` reruns those whose finished runs all come from
another commit, by their ``ppmp.git_commit`` tag; harness/provenance.py). A
RUNNING cell run whose grid process is gone (killed) is marked KILLED at the
next start, with its grid's parent run, so it never counts as done and the
cell runs again.
"""

from __future__ import annotations

import csv
import dataclasses
import io
import logging
import os
import socket
import sys
import tempfile
import time
from collections.abc import Collection, Iterable
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path
from typing import Any, Protocol

from harness import names
from harness.grid.executors import Done, Event, Executor, Progress, Started, Task, Ticker, TrackerCall
from harness.grid.spec import Cell, Grid
from harness.provenance import GIT_COMMIT, current_commit
from harness.rates import longest_first, steps_per_s
from harness.tracking import (
    MlflowRun,
    MlflowTracker,
    get_client,
    resolve_tracking_uri,
    search_all_runs,
    sqlite_path,
    with_retry,
)

log = logging.getLogger(__name__)

HEARTBEAT_SECONDS = 60.0
"""How often a running grid stamps its parent run; a grid on another host is presumed dead after 3 of these."""


class GridBusyError(RuntimeError):
    """Another grid is running in this experiment (it would run the same cells twice)."""


# -- what the store already holds ----------------------------------------------------------------


@dataclass
class StoreState:
    """The runs of an experiment, as far as a grid cares."""

    finished: dict[str, str] = field(default_factory=dict)
    """cell_key -> id of a FINISHED run."""
    finished_commits: dict[str, set[str]] = field(default_factory=dict)
    """cell_key -> the commits (``ppmp.git_commit``; "" when not recorded) of its FINISHED runs."""
    unfinished: set[str] = field(default_factory=set)
    """cell_keys with FAILED or KILLED runs and none FINISHED."""
    stale_children: list[Any] = field(default_factory=list)
    """RUNNING cell runs of grids whose process is gone."""
    stale_parents: list[Any] = field(default_factory=list)
    """RUNNING parent runs of grids whose process is gone."""
    live_grids: list[Any] = field(default_factory=list)
    """RUNNING parent runs of grids that are still running."""

    def other_code(self, commit: str) -> set[str]:
        """Finished cell_keys none of whose FINISHED runs was made by ``commit`` (runs from before
        commits were recorded count as another commit: nothing says they ran this code)."""
        return {k for k, commits in self.finished_commits.items() if commit not in commits}

    def status(self, key: str) -> str:
        if key in self.finished:
            return "done"
        if key in self.unfinished or any(r.data.tags.get(names.CELL_KEY) == key for r in self.stale_children):
            return "failed"
        return "new"


def store_state(client, experiment_id: str) -> StoreState:
    """What the experiment's runs say about a grid's cells, and which grids are alive."""
    state = StoreState()
    runs = search_all_runs(client, experiment_id)
    grids = {r.info.run_id: r for r in runs if names.GRID_FILE in r.data.tags}
    live = {rid for rid, r in grids.items() if r.info.status == "RUNNING" and _grid_alive(r.data.tags)}
    state.live_grids = [grids[rid] for rid in live]
    state.stale_parents = [r for rid, r in grids.items() if r.info.status == "RUNNING" and rid not in live]
    for r in runs:
        key = r.data.tags.get(names.CELL_KEY)
        if not key:
            continue
        status = r.info.status
        if status == "FINISHED":
            state.finished.setdefault(key, r.info.run_id)
            state.finished_commits.setdefault(key, set()).add(r.data.tags.get(GIT_COMMIT, ""))
        elif status == "RUNNING":
            parent = r.data.tags.get(names.PARENT_RUN_ID)
            if parent and parent not in live:
                state.stale_children.append(r)
        elif status in ("FAILED", "KILLED"):
            state.unfinished.add(key)
    state.unfinished -= set(state.finished)
    return state


def read_only_state(tracking_uri: str | None, experiment: str) -> StoreState:
    """``store_state`` of the experiment named ``experiment``, creating nothing: no store, no experiment
    (for --dry-run)."""
    uri = resolve_tracking_uri(tracking_uri)
    if uri.startswith("sqlite:///") and not sqlite_path(uri).exists():
        return StoreState()
    client = get_client(uri)
    exp = with_retry(lambda: client.get_experiment_by_name(experiment), "get experiment")
    if exp is None:
        return StoreState()
    return store_state(client, exp.experiment_id)


# -- is a grid process alive? -------------------------------------------------------------------


def _process_token(pid: int) -> str:
    """pid plus its start time where /proc has it, so a recycled pid is not taken for the grid."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
        return f"{pid}:{stat.rsplit(')', 1)[1].split()[19]}"
    except (OSError, IndexError):
        return str(pid)


def _grid_alive(tags: dict[str, str]) -> bool:
    host, token = tags.get(names.GRID_HOST), tags.get(names.GRID_PID, "")
    if host != socket.gethostname():
        beat = float(tags.get(names.GRID_HEARTBEAT, "0") or 0)
        return time.time() - beat < 3 * HEARTBEAT_SECONDS
    pid = int(token.split(":")[0] or 0)
    if pid <= 0 or pid == os.getpid():
        return False
    if ":" in token:
        return _process_token(pid) == token
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


# -- progress -------------------------------------------------------------------------------------


class GridObserver(Protocol):
    """The one object a grid tells what happens and asks whether to stop (as Stable-Baselines3 passes one
    callback); every call comes from the grid process's main thread, between events. ``NullObserver`` does
    nothing: subclass it and override what you need."""

    def grid_started(self, grid: Grid, todo: list[Cell], skipped: int, workers: int) -> None:
        """The cells to run (longest first) are known; ``skipped`` were done already."""
        ...

    def cell_started(self, cell: Cell, worker: str) -> None:
        """A worker (``host:pid``) started the cell; its run exists."""
        ...

    def cell_progress(self, cell: Cell, episode: int, env_steps: int) -> None:
        """The cell finished a training episode."""
        ...

    def cell_finished(self, cell: Cell, run_id: str) -> None:
        """The cell's run ended FINISHED, every metric written (``ppmp grid --record`` appends it to the
        record here); before ``cell_done``."""
        ...

    def cell_done(self, cell: Cell, error: str | None, seconds: float) -> None:
        """The cell ended: finished (``error`` None) or failed (its traceback)."""
        ...

    def tick(self) -> None:
        """About twice a second."""
        ...

    def stop_requested(self) -> bool:
        """Polled between events (a signal handler's flag): True ends the grid as Ctrl-C does, so that an
        interrupt never lands in the middle of a store write."""
        ...


class NullObserver:
    """A ``GridObserver`` that hears nothing and never asks to stop."""

    def grid_started(self, grid: Grid, todo: list[Cell], skipped: int, workers: int) -> None: ...
    def cell_started(self, cell: Cell, worker: str) -> None: ...
    def cell_progress(self, cell: Cell, episode: int, env_steps: int) -> None: ...
    def cell_finished(self, cell: Cell, run_id: str) -> None: ...
    def cell_done(self, cell: Cell, error: str | None, seconds: float) -> None: ...
    def tick(self) -> None: ...

    def stop_requested(self) -> bool:
        return False


# -- the writer -----------------------------------------------------------------------------------


class CellWriter:
    """Replays workers' events onto one MLflow child run per cell (the store's only writer).

    A grid's cells are known at the start and sit under its parent run; a study's seeds come one by
    one, each under its trial's run (``expect``).
    """

    def __init__(self, tracker: MlflowTracker, parent_run_id: str, cells: dict[str, Cell],
                 imports: tuple[str, ...] = ()) -> None:
        self.tracker, self.parent_run_id, self.cells = tracker, parent_run_id, cells
        # a cell's agent or env may come from the grid's imports: ppmp play needs them to rebuild it
        self.extra_tags = {names.IMPORTS: ",".join(imports)} if imports else {}
        self.parents: dict[str, str] = {}
        """cell key -> its parent run, where it is not ``parent_run_id``."""
        self.runs: dict[str, MlflowRun] = {}
        self.run_ids: dict[str, str] = {}
        """cell key -> the run id of each cell that finished here."""
        self.finished: list[Cell] = []
        self.failed: list[Cell] = []

    def expect(self, cell: Cell, parent_run_id: str) -> None:
        """A cell made after the start, its run to go under ``parent_run_id``."""
        self.cells[cell.key] = cell
        self.parents[cell.key] = parent_run_id

    def forget(self, key: str) -> None:
        """Drop an ``expect``-ed cell whose run has ended (a study's seeds come and go)."""
        del self.cells[key]
        del self.parents[key]

    def _open(self, cell: Cell, worker: str) -> MlflowRun:
        run = self.tracker.start_run(cell.name, {**cell.tags(), **self.extra_tags, names.GRID_WORKER: worker},
                                     self.parents.get(cell.key, self.parent_run_id))
        self.runs[cell.key] = run
        return run

    def handle(self, event: Event) -> None:
        cell = self.cells[event.key]
        if isinstance(event, Started):
            self._open(cell, event.worker)
        elif isinstance(event, TrackerCall):
            self._apply(self.runs[event.key], event)
        elif isinstance(event, Done):
            run = self.runs.pop(event.key, None) or self._open(cell, "unknown")
            if event.error is None:
                run.end("FINISHED")
                self.finished.append(cell)
                self.run_ids[event.key] = run.run_id
            else:
                run.flush()
                run.log_text(event.error, "traceback.txt")
                run.end("FAILED")
                self.failed.append(cell)

    @staticmethod
    def _apply(run: MlflowRun, event: TrackerCall) -> None:
        if event.method == "log_bytes":
            name, data, artifact_path = event.args
            with tempfile.TemporaryDirectory() as tmp:
                path = Path(tmp) / name
                path.write_bytes(data)
                run.log_file(path, artifact_path)
        elif event.method in ("set_tags", "log_params", "log_metrics", "log_text"):
            getattr(run, event.method)(*event.args)
        else:
            raise ValueError(f"unknown tracker call {event.method!r} from a worker")

    def kill_open(self) -> int:
        """End every open cell run KILLED (an interrupted grid); returns how many."""
        n = 0
        for key, run in list(self.runs.items()):
            try:
                run.end("KILLED")
                n += 1
            except Exception as exc:  # the store itself may be what failed
                log.warning("could not mark cell %s KILLED: %s", key, exc)
            del self.runs[key]
        return n


# -- one grid invocation ---------------------------------------------------------------------------


class GridInterrupted(KeyboardInterrupt):
    """The grid stopped on Ctrl-C (or SIGTERM): what was done, what was killed, how to go on."""

    def __init__(self, total: int, skipped: int, finished: int, killed: int, command: str) -> None:
        super().__init__(f"{finished} cells finished, {killed} killed")
        self.total, self.skipped, self.finished, self.killed, self.command = total, skipped, finished, killed, command

    def summary(self) -> str:
        done = self.skipped + self.finished
        return (f"interrupted: {self.finished} cells finished in this run, {self.killed} killed (they run again), "
                f"{done} of {self.total} done in all; resume with: {self.command}")


@dataclass
class GridOutcome:
    parent_run_id: str
    experiment_id: str
    tracking_uri: str
    total: int
    skipped: int
    finished: int
    failed: list[Cell]
    wall_seconds: float
    other_code: int = 0
    """Cells of this grid that were finished at start by another commit (skipped, or rerun)."""
    reran_other_code: bool = False

    @property
    def done(self) -> int:
        return self.skipped + self.finished


def plan(grid: Grid, state: StoreState) -> list[tuple[Cell, str]]:
    """Each cell with its status in the store: done, failed (a previous try) or new."""
    return [(c, state.status(c.key)) for c in grid.cells]


def tasks_for(cells: Iterable[Cell], imports: tuple[str, ...], seeds_per_task: int = 1) -> list[Task]:
    """One cell per task, or, with ``seeds_per_task`` > 1, up to that many seeds of one cell per
    task, trained in lockstep in one process (``harness.loop.train_seeds``)."""
    if seeds_per_task <= 1:
        return [Task((c,), imports) for c in cells]
    groups: dict[str, list[Cell]] = {}
    for c in cells:
        groups.setdefault(dataclasses.replace(c.config, seed=0).cell_key(), []).append(c)
    return [Task(tuple(g[i:i + seeds_per_task]), imports, vectorized=True)
            for g in groups.values() for i in range(0, len(g), seeds_per_task)]


def run_grid(grid: Grid, executor: Executor, tracking_uri: str | None, experiment: str,
             observer: GridObserver | None = None, command: str | None = None, seeds_per_task: int = 1,
             recorded: Collection[str] = (), rerun_other_code: bool = False) -> GridOutcome:
    """Run the cells of ``grid`` that the store does not hold FINISHED; returns what happened.

    ``observer`` hears every cell start, progress and end, and is asked between events whether to stop
    (``GridObserver``; the grid then ends as if by Ctrl-C, never in the middle of a store write).

    ``rerun_other_code`` also runs the finished cells whose runs were all made by another
    commit (``--rerun-other-code``); the new run is the newest, so reports use it.

    ``seeds_per_task`` > 1 trains up to that many seeds of a cell together in one worker
    (``--vectorize-seeds``); every seed is still its own child run.

    ``recorded``: cell keys a results record already holds; they count as done, as finished runs do
    (``ppmp grid --record``: a part resumes from its committed record on a machine without the store).
    """
    observer = observer or NullObserver()
    started = time.time()
    tracker = MlflowTracker(tracking_uri, experiment)
    client = tracker.client
    state = store_state(client, tracker.experiment_id)
    _refuse_if_busy(state, experiment)
    _end_abandoned_runs(client, state)

    other = state.other_code(current_commit()) & {c.key for c in grid.cells}
    redo = other if rerun_other_code else set()
    todo = [c for c in grid.cells if (c.key not in state.finished and c.key not in recorded) or c.key in redo]
    todo = longest_first(todo, [c.budget_steps / steps_per_s(c.config.agent) for c in todo])
    skipped = len(grid.cells) - len(todo)
    command = command or " ".join(["ppmp", *sys.argv[1:]])
    tags = _parent_tags(grid, executor, command, skipped, len(other), rerun_other_code)
    head = _describe_start(grid, command, executor, skipped, len(todo), started, len(other), rerun_other_code)
    parent = tracker.start_run(f"grid {grid.path.name}", tags, description=head + "\n\nEnded: still running.")
    parent.log_text(grid.text, "grid.yaml")
    parent.log_text(_cells_csv(plan(grid, state)), "cells.csv")

    writer = CellWriter(tracker, parent.run_id, {c.key: c for c in grid.cells}, grid.imports)
    events = _GridEvents(writer, parent, observer, {c.key: c for c in grid.cells}, skipped)
    observer.grid_started(grid, todo, skipped, executor.workers)
    try:
        if todo:  # nothing to run: do not start workers (or a Ray) for nothing
            executor.run(tasks_for(todo, grid.imports, seeds_per_task), events.on_event, events.on_tick)
        ending = "finished" if not writer.failed else f"{len(writer.failed)} cell(s) failed"
    except BaseException as exc:
        raise _aborted(exc, parent, head, started, skipped, writer, len(grid.cells), command) from None
    _end_parent(parent, head, ending, started, skipped, writer, 0, "FINISHED" if not writer.failed else "FAILED")
    wall = time.time() - started
    return GridOutcome(parent.run_id, tracker.experiment_id, tracker.uri, len(grid.cells), skipped,
                       len(writer.finished), list(writer.failed), wall, len(other), rerun_other_code)


def _refuse_if_busy(state: StoreState, experiment: str) -> None:
    """GridBusyError when another grid's parent run in the experiment is alive (its heartbeat is fresh)."""
    if state.live_grids:
        other = state.live_grids[0].data.tags
        raise GridBusyError(
            f"experiment {experiment!r} has a grid running ({other.get(names.GRID_FILE)}, pid "
            f"{other.get(names.GRID_PID, '?').split(':')[0]} on {other.get(names.GRID_HOST)}); wait for it, stop it, "
            "or use another --experiment")


def _parent_tags(grid: Grid, executor: Executor, command: str, skipped: int, other_code: int,
                 rerun_other_code: bool) -> dict[str, str]:
    """The grid's parent run's tags as it starts: what it runs, where, and the first heartbeat."""
    return {
        names.GRID_FILE: str(grid.path), names.CELLS_TOTAL: str(len(grid.cells)), names.CELLS_DONE: str(skipped),
        names.CELLS_FAILED: "0", names.CELLS_SKIPPED: str(skipped), names.CELLS_OTHER_CODE: str(other_code),
        names.RERUN_OTHER_CODE: str(rerun_other_code).lower(), names.GRID_HOST: socket.gethostname(),
        names.GRID_PID: _process_token(os.getpid()), names.GRID_HEARTBEAT: f"{time.time():.0f}",
        names.EXECUTOR: executor.kind, names.WORKERS: str(executor.workers or "cluster CPUs"),
        names.GRID_COMMAND: command[:5000],
    }


class _GridEvents:
    """The executor's two callbacks: each event to the single writer and the observer, and between events
    the stop request and the parent run's heartbeat."""

    def __init__(self, writer: CellWriter, parent: MlflowRun, observer: GridObserver, by_key: dict[str, Cell],
                 skipped: int) -> None:
        self.writer, self.parent, self.observer, self.by_key, self.skipped = writer, parent, observer, by_key, skipped
        self.ticker = Ticker(observer.stop_requested, self._beat, HEARTBEAT_SECONDS)

    def on_event(self, event: Event) -> None:
        if isinstance(event, Progress):
            self.observer.cell_progress(self.by_key[event.key], event.episode, event.env_steps)
            return
        self.writer.handle(event)
        if isinstance(event, Started):
            self.observer.cell_started(self.by_key[event.key], event.worker)
        elif isinstance(event, Done):
            cell = self.by_key[event.key]
            self.parent.set_tags({names.CELLS_DONE: str(self.skipped + len(self.writer.finished)),
                                  names.CELLS_FAILED: str(len(self.writer.failed))})
            if event.error is None:
                self.observer.cell_finished(cell, self.writer.run_ids[event.key])
            self.observer.cell_done(cell, event.error, event.seconds)

    def on_tick(self) -> None:
        self.ticker.tick()
        self.observer.tick()

    def _beat(self) -> None:
        """The parent run's heartbeat: a grid on another host tells from it that this one is alive."""
        self.parent.set_tags({names.GRID_HEARTBEAT: f"{time.time():.0f}"})


def _aborted(exc: BaseException, parent: MlflowRun, head: str, started: float, skipped: int, writer: CellWriter,
             total: int, command: str) -> BaseException:
    """Close what ``exc`` left open (the cells KILLED, the parent KILLED or FAILED); what to raise."""
    killed = writer.kill_open()
    interrupted = isinstance(exc, KeyboardInterrupt)
    ending = "killed (interrupted)" if interrupted else \
        f"failed ({type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''})"
    _end_parent(parent, head, ending, started, skipped, writer, killed, "KILLED" if interrupted else "FAILED")
    return GridInterrupted(total, skipped, len(writer.finished), killed, command) if interrupted else exc


def _end_abandoned_runs(client, state: StoreState) -> None:
    """Mark what killed grids left RUNNING as KILLED, so it neither counts as done nor stays RUNNING."""
    now = time.strftime("%Y-%m-%d %H:%M:%S")
    for run in state.stale_children:
        with_retry(partial(client.set_terminated, run.info.run_id, status="KILLED"), "mark killed")
    for run in state.stale_parents:
        note = run.data.tags.get(names.NOTE, "")
        note = note.replace("Ended: still running.", "") + \
            f"\n\nEnded: killed (its process was gone when a later grid started, {now})."
        with_retry(partial(client.set_tag, run.info.run_id, names.NOTE, note.strip()), "note")
        with_retry(partial(client.set_terminated, run.info.run_id, status="KILLED"), "mark killed")


def _describe_start(grid: Grid, command: str, executor: Executor, skipped: int, todo: int,
                    started: float, other_code: int = 0, rerun_other_code: bool = False) -> str:
    s = grid.spec
    axes = (f"{', '.join(s.agents)} x {', '.join(s.envs)} x error rates {', '.join(f'{e:g}' for e in s.error_rates)}"
            f" x seeds {', '.join(map(str, s.seeds))}")
    if s.partial:
        axes += f", plus partial-oracle cells ({', '.join(s.partial.agents)} on {', '.join(s.partial.envs)})"
    return (f"Grid `{grid.path}`: {len(grid.cells)} cells ({axes}).\n\n"
            f"Started {time.strftime('%Y-%m-%d %H:%M:%S', time.localtime(started))} on {socket.gethostname()}: "
            f"`{command}` ({executor.kind} executor, {executor.workers or 'all cluster CPUs as'} workers).\n\n"
            f"At start: {skipped} cells already finished (skipped), {todo} to run"
            + (f"; {other_code} finished cells were made by another commit"
               + (" (run again: --rerun-other-code)" if rerun_other_code else " (skipped)") if other_code else "")
            + ".")


def _end_parent(parent: MlflowRun, head: str, ending: str, started: float, skipped: int,
                writer: CellWriter, killed: int, status: str) -> None:
    wall = time.time() - started
    ran = len(writer.finished) + len(writer.failed)
    tail = (f"Ended: {ending} after {_duration(wall)}, {time.strftime('%Y-%m-%d %H:%M:%S')}: "
            f"{len(writer.finished)} finished, {len(writer.failed)} failed"
            f"{f', {killed} killed' if killed else ''} here; "
            f"{skipped + len(writer.finished)} of the grid's cells are done.")
    if writer.failed:
        tail += "\n\nFailed: " + "; ".join(c.name for c in writer.failed) + " (see each run's traceback.txt)."
    try:
        parent.set_tags({names.NOTE: f"{head}\n\n{tail}", names.CELLS_DONE: str(skipped + len(writer.finished)),
                         names.CELLS_FAILED: str(len(writer.failed))})
        if ran and wall > 0:
            parent.log_metrics({names.GRID_CELLS_PER_HOUR: ran / wall * 3600, names.GRID_WALL_SECONDS: wall}, step=0)
        parent.end(status)
    except Exception as exc:
        log.warning("could not close the grid's parent run: %s", exc)


def _duration(seconds: float) -> str:
    m, s = divmod(int(round(seconds)), 60)
    h, m = divmod(m, 60)
    return f"{h}h {m:02d}m {s:02d}s" if h else f"{m}m {s:02d}s"


def _cells_csv(rows: list[tuple[Cell, str]]) -> str:
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(["cell_key", "agent", "env", "teacher", "error_rate", "seed", "episodes", "status_at_start"])
    for cell, status in rows:
        t = cell.run.teacher
        w.writerow([cell.key, cell.config.agent, cell.config.env_id, t.kind, t.error_rate, cell.config.seed,
                    cell.config.episodes, status])
    return buf.getvalue()
