"""``ppmp grid``: run a YAML grid (agents x envs x error rates x seeds) in parallel, tracked and resumable."""

from __future__ import annotations

import argparse
import os
import sys
import time
from collections import deque
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

from harness import names
from ppmp.cli.commands import COMMANDS
from ppmp.cli.common import CliError, StopFlag, add_store_options, check_compute, positive_int
from ppmp.cli.flags import add_compute_options

if TYPE_CHECKING:
    from rich.progress import TaskID  # rich itself is imported when a grid starts


def escape(text: str) -> str:
    """Text for a rich console line: a variant name such as ``[authors]`` is not markup."""
    from rich.markup import escape as rich_escape  # startup time: rich is imported when a grid starts

    return rich_escape(text)


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "grid", help=COMMANDS["grid"].help,
        description="Expand a grid file (studies/*.yaml) to cells and run them in parallel processes or on "
                    "Ray, one MLflow child run per cell under one parent run. Started again, it skips the "
                    "cells that already have a FINISHED run. Exit status: 0 when every cell finished, 1 when "
                    "some failed (the count is on stderr and on the parent run), 2 for bad input.")
    p.add_argument("file", help="grid file, e.g. studies/quick.yaml")
    p.add_argument("-j", "--jobs", type=positive_int, default=None,
                   help="parallel workers (default: the CPU count; ray: the cluster's CPUs)")
    p.add_argument("--executor", choices=["local", "ray"], default="local",
                   help="local: worker processes on this machine; ray: Ray tasks (pip install '.[ray]')")
    p.add_argument("--ray-address", default=None,
                   help="Ray cluster to use, e.g. ray://head:10001 or auto (default: start a local Ray)")
    p.add_argument("--set", action="append", default=[], metavar="KEY.PATH=VALUE",
                   help="edit the grid before it is validated, with the file's key paths and a YAML value, e.g. "
                        "--set seeds=[0,1,2] --set episodes.Pendulum-v1=50 --set overrides.ppmp.n_q=2000; "
                        "repeatable")
    p.add_argument("--dry-run", action="store_true", help="print the cells and which are done; run nothing")
    p.add_argument("--rerun-other-code", action="store_true",
                   help="also rerun finished cells whose runs were made by another git commit (tag "
                        "ppmp.git_commit; runs from before commits were recorded count as another)")
    p.add_argument("--vectorize-seeds", type=positive_int, default=1, metavar="S",
                   help="train up to S seeds of a cell together in one worker, their updates batched "
                        "(each seed still its own run; default 1: off, as on CPUs it does not pay, see "
                        "docs/guide/throughput.md)")
    p.add_argument("--record", type=Path, default=None, metavar="DIR",
                   help="append each finished cell to the results record in DIR as it ends (made if missing), "
                        "and skip the cells it already holds: a part resumes from its committed record alone")
    add_compute_options(p)
    add_store_options(p, "the grid file's name, e.g. quick")
    p.set_defaults(handler=handle, experiment=None)


def handle(args: argparse.Namespace) -> int:
    # startup time: `ppmp grid --help` loads none of these
    from harness.grid.orchestrator import GridInterrupted, plan, read_only_state, run_grid
    from harness.grid.spec import load_grid, with_compute
    from harness.provenance import current_commit
    from harness.tracking import check_tracking_uri, resolve_tracking_uri

    if args.ray_address and args.executor != "ray":
        raise CliError("--ray-address needs --executor ray")
    check_compute(args.device, args.precision)
    grid = with_compute(load_grid(args.file, args.set), args.device, args.precision)
    experiment = args.experiment or Path(args.file).stem
    uri = resolve_tracking_uri(args.tracking_uri)
    check_tracking_uri(uri)
    recorded = recorded_cells(args.record) if args.record else set()
    if args.dry_run:
        state = read_only_state(uri, experiment)
        rows = [(c, "done" if c.key in recorded else status) for c, status in plan(grid, state)]
        _print_plan(rows, experiment, uri, args.jobs or os.cpu_count() or 1)
        _print_other_code(len(state.other_code(current_commit()) & {c.key for c in grid.cells}),
                          args.rerun_other_code, sys.stdout)
        return 0

    from harness.grid.executors import make_executor  # startup time, as handle's other imports; not for --dry-run

    executor = make_executor(args.executor, args.jobs, args.ray_address)
    stop = StopFlag()
    to_record = None if args.record is None else RecordWriter(args.record, uri, experiment)
    try:
        with GridProgress(stop, to_record) as progress:
            outcome = run_grid(grid, executor, uri, experiment, progress, seeds_per_task=args.vectorize_seeds,
                               rerun_other_code=args.rerun_other_code, recorded=recorded)
    except GridInterrupted as stopped:
        raise CliError(stopped.summary(), status=130) from None
    finally:
        if to_record is not None:
            to_record.close()
    err = sys.stderr
    ran = outcome.finished + len(outcome.failed)
    rate = f", {ran / outcome.wall_seconds * 3600:.1f} cells/h" if ran and outcome.wall_seconds > 0 else ""
    print(f"grid {grid.path.name}: {outcome.total} cells, {outcome.skipped} already done, {outcome.finished} "
          f"finished, {len(outcome.failed)} failed in {outcome.wall_seconds:.0f}s{rate}; experiment "
          f"{experiment!r} (parent run {outcome.parent_run_id}), store {outcome.tracking_uri}", file=err)
    _print_other_code(outcome.other_code, outcome.reran_other_code, err)
    for cell in outcome.failed:
        print(f"  failed: {cell.name} (cell {cell.key}); its traceback.txt says why; run the grid again to "
              "retry", file=err)
    print(f"open it: ppmp ui --tracking-uri {outcome.tracking_uri}  (or: mlflow ui --backend-store-uri "
          f"{outcome.tracking_uri}), then #/experiments/{outcome.experiment_id}", file=err)
    if outcome.failed:
        print(f"{len(outcome.failed)} of {outcome.total} cells failed", file=err)
        return 1
    return 0


def recorded_cells(record: Path) -> set[str]:
    """The cell keys the results record at ``record`` holds (``--record``); a damaged record is a CliError."""
    from reports.data import ReportDataError  # startup time: pandas, only for --record
    from reports.record import recorded_keys

    try:
        return recorded_keys(record)
    except ReportDataError as exc:
        raise CliError(f"--record {record}: {exc}") from None


class RecordWriter:
    """``--record DIR``: each finished cell's run joins the results record there as it ends (atomically:
    reports.record.append_record), and its provenance names the grid; ``close`` notes how the grid ended."""

    def __init__(self, out: Path, uri: str, experiment: str) -> None:
        self.out, self.uri, self.experiment = out, uri, experiment
        self.parents: set[str] = set()

    def _append(self, run_ids: list[str]) -> None:
        # imported here, as the rest of this module's heavy parts: `ppmp grid --help` stays light
        from harness.tracking import get_client
        from reports.data import load_runs
        from reports.record import append_record, grids_of

        loaded = load_runs(self.uri, self.experiment, run_ids)
        self.parents |= {r.tags.get(names.PARENT_RUN_ID, "") for r in loaded.selection.runs}
        client = get_client(self.uri)
        grids = grids_of(client, loaded.selection.experiment_id, self.parents)
        append_record(self.out, loaded, grids, self.uri)

    def __call__(self, cell, run_id: str) -> None:
        self._append([run_id])

    def close(self) -> None:
        """The grid's parent has ended: its wall time and end go into provenance.json."""
        if self.parents:
            self._append([])


def _print_other_code(n: int, rerun: bool, file) -> None:
    if n:
        print(f"{n} finished cells were made by another commit: "
              + ("rerun (--rerun-other-code)" if rerun else "skipped; --rerun-other-code reruns them"), file=file)


def _print_plan(rows, experiment: str, uri: str, workers: int) -> None:
    from harness.rates import estimated_seconds  # startup time, as handle's imports
    from harness.teachers.models import model_label

    variants = any(cell.variant is not None for cell, _ in rows)
    models = any(cell.run.teacher.model for cell, _ in rows)
    header = ["#", "status", "agent", "env", "teacher", "error_rate", "seed", "episodes", "cell_key"]
    header += (["variant"] if variants else []) + (["teacher.model"] if models else [])
    table = [header]
    for i, (cell, status) in enumerate(rows, 1):
        c, t = cell.config, cell.run.teacher
        table.append([str(i), status, c.agent, c.env_id, t.kind, f"{t.error_rate:g}", str(c.seed),
                      str(c.episodes), cell.key] + ([cell.variant or ""] if variants else [])
                     + ([model_label(t.model)] if models else []))
    widths = [max(len(r[i]) for r in table) for i in range(len(header))]
    for r in table:
        print("  ".join(v.ljust(w) for v, w in zip(r, widths, strict=True)).rstrip())
    counts = {s: sum(1 for _, st in rows if st == s) for s in ("done", "failed", "new")}
    steps: dict[str, int] = {}
    for cell, status in rows:
        if status != "done":
            steps[cell.config.agent] = steps.get(cell.config.agent, 0) + cell.budget_steps
    budget = sum(steps.values())
    print(f"{len(rows)} cells: {counts['done']} done, {counts['failed']} failed or killed before, "
          f"{counts['failed'] + counts['new']} to run, at most {budget:,} training env steps "
          f"(experiment {experiment!r}, store {uri})")
    if budget:
        print(f"estimated at most {duration(estimated_seconds(steps, workers))} with {workers} "
              f"worker{'s' if workers > 1 else ''} at the loop "
              "speeds measured on a 2-core machine (harness/rates.py); episodes that end early "
              "(MountainCar reaching the flag, a landed lander) make it shorter")


class Throughput:
    """Env steps per second over a sliding window, and an ETA from the cells' step budgets.

    A cell's budget (episodes x step limit) overstates envs whose episodes end
    early (MountainCar reaching the flag); the ETA scales the remaining budget
    by the share of budget that finished cells actually used.
    """

    def __init__(self, window: float = 60.0) -> None:
        self.window = window
        self.samples: deque[tuple[float, int]] = deque()
        self.used = self.budget_done = 0

    def sample(self, now: float, steps_total: int) -> None:
        self.samples.append((now, steps_total))
        while len(self.samples) > 2 and now - self.samples[0][0] > self.window:
            self.samples.popleft()

    def rate(self) -> float:
        if len(self.samples) < 2:
            return 0.0
        (t0, s0), (t1, s1) = self.samples[0], self.samples[-1]
        return (s1 - s0) / (t1 - t0) if t1 > t0 else 0.0

    def finished(self, steps: int, budget: int) -> None:
        self.used += steps
        self.budget_done += budget

    @property
    def upper_bound(self) -> bool:
        """True until a cell has finished: the ETA then assumes every episode runs to its step limit."""
        return self.budget_done == 0

    def eta(self, remaining_budget: int) -> float | None:
        rate = self.rate()
        if rate <= 0:
            return None
        share = self.used / self.budget_done if self.budget_done else 1.0
        return remaining_budget * share / rate


class GridProgress:
    """``run_grid``'s observer (harness.grid.orchestrator.GridObserver): the live display (cells done / running /
    failed, env steps per second, ETA, one bar per running cell), the stop flag it is asked for between events,
    and ``--record``'s writer, told of each finished cell."""

    def __init__(self, stop_requested: Callable[[], bool] = lambda: False,
                 on_finished: Callable[[Any, str], None] | None = None) -> None:
        from rich.console import Console, Group  # startup time: rich is imported when a grid starts
        from rich.live import Live
        from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

        self.console = Console(stderr=True)
        self.overall = Progress(TextColumn("[bold]{task.description}"), BarColumn(), MofNCompleteColumn(),
                                TimeElapsedColumn(), TextColumn("{task.fields[status]}"), console=self.console)
        self.cells = Progress(TextColumn("  {task.description}"), BarColumn(bar_width=20),
                              TextColumn("episode {task.completed:.0f}/{task.total:.0f}"),
                              TextColumn("[dim]{task.fields[worker]}"), console=self.console)
        # Not a terminal (CI, a log file): no live redraws, a status line now and then instead.
        self.live = Live(Group(self.overall, self.cells), console=self.console, refresh_per_second=4,
                         transient=False) if self.console.is_terminal else None
        self.last_line = time.monotonic()
        self.throughput = Throughput()
        self.task: TaskID | None = None
        self.running: dict[str, tuple[int, TaskID | None]] = {}  # cell key -> (steps, rich task id)
        self.budget: dict[str, int] = {}
        self.queued_budget = 0
        self.steps_done = 0
        self.failed = 0
        self.stop_flag, self.on_finished = stop_requested, on_finished

    def __enter__(self) -> GridProgress:
        if self.live is not None:
            self.live.start()
        return self

    def __exit__(self, *exc) -> None:
        self.tick()
        if self.live is not None:
            self.live.stop()

    def grid_started(self, grid, todo, skipped, workers) -> None:
        self.queued_budget = sum(c.budget_steps for c in todo)
        self.task = self.overall.add_task(f"grid {grid.path.name}", total=len(todo), status="")
        self.console.print(f"grid {grid.path.name}: {len(grid.cells)} cells, {skipped} already done, "
                           f"{len(todo)} to run on {workers} workers")

    def cell_started(self, cell, worker) -> None:
        self.queued_budget -= cell.budget_steps
        tid = self.cells.add_task(escape(cell.name), total=cell.config.episodes, worker=worker)
        self.running[cell.key] = (0, tid)
        self.budget[cell.key] = cell.budget_steps

    def cell_progress(self, cell, episode, env_steps) -> None:
        steps, tid = self.running.get(cell.key, (0, None))
        if tid is None:
            return
        self.running[cell.key] = (env_steps, tid)
        self.cells.update(tid, completed=episode)

    def cell_finished(self, cell, run_id: str) -> None:
        if self.on_finished is not None:
            self.on_finished(cell, run_id)

    def stop_requested(self) -> bool:
        return self.stop_flag()

    def cell_done(self, cell, error, seconds) -> None:
        steps, tid = self.running.pop(cell.key, (0, None))
        if tid is not None:
            self.cells.remove_task(tid)
        self.steps_done += steps
        if error is None:
            self.throughput.finished(steps, cell.budget_steps)
            self.console.print(f"[green]done[/]   {escape(cell.name)}  ({seconds:.0f}s, {steps} env steps)")
        else:
            self.failed += 1
            last = next((ln for ln in reversed(error.strip().splitlines()) if ln.strip()), "")
            self.console.print(f"[red]FAILED[/] {escape(cell.name)}  ({seconds:.0f}s): {escape(last)}")
        if self.task is not None:
            self.overall.advance(self.task, 1)
        self.tick()

    def tick(self) -> None:
        if self.task is None:
            return
        now = time.monotonic()
        total = self.steps_done + sum(s for s, _ in self.running.values())
        self.throughput.sample(now, total)
        remaining = self.queued_budget + sum(max(self.budget[k] - s, 0) for k, (s, _) in self.running.items())
        eta = self.throughput.eta(remaining)
        eta_text = "-" if eta is None else ("at most " if self.throughput.upper_bound else "") + _clock(eta)
        status = (f"running {len(self.running)} · failed {self.failed} · "
                  f"{self.throughput.rate():,.0f} env steps/s · ETA {eta_text}")
        self.overall.update(self.task, status=status)
        if self.live is None and now - self.last_line >= 60:
            task = self.overall.tasks[0]
            self.console.print(f"{task.completed:.0f}/{task.total:.0f} cells · {status}")
            self.last_line = now


def duration(seconds: float) -> str:
    """A time a person reads at a glance: 40 s, 12 min, 3.5 h."""
    if seconds < 90:
        return f"{max(seconds, 1):.0f} s"
    return f"{seconds / 60:.0f} min" if seconds < 90 * 60 else f"{seconds / 3600:.1f} h"


def _clock(seconds: float) -> str:
    m, s = divmod(int(seconds), 60)
    h, m = divmod(m, 60)
    return f"{h}:{m:02d}:{s:02d}"
