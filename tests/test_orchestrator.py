"""The orchestrator: resume from the store (after a SIGKILL, across commits), one live grid per experiment, and
``run_grid``'s one observer, heard and obeyed between events. The tests of bookkeeping run a scripted executor
(no processes, no training) against a real SQLite MLflow store."""

from __future__ import annotations

import os
import signal
import socket
import sqlite3
import subprocess
import sys
import time
from collections.abc import Sequence
from pathlib import Path

import pytest
from mlflow.tracking import MlflowClient

from harness.grid.executors import Done, Executor, LocalExecutor, Started, Task, TaskSource, TrackerCall, as_source
from harness.grid.orchestrator import (
    CellWriter,
    GridBusyError,
    GridInterrupted,
    NullObserver,
    _end_abandoned_runs,
    _process_token,
    plan,
    read_only_state,
    run_grid,
    store_state,
    tasks_for,
)
from harness.grid.spec import load_grid
from harness.provenance import GIT_COMMIT, current_commit
from harness.tracking import MlflowTracker
from tests.conftest import ROOT, TINY, run_cli, run_main
from tests.grid_store import TINY_GRID, assert_complete, children, parents, runs_of, write_grid

#: Two cells of a tiny grid (DDPG takes no feedback: one cell a seed).
TWO_CELLS = dict(TINY_GRID, agents=["ddpg"], error_rates=[0.0], overrides={"ddpg": dict(TINY)})


class ScriptedExecutor(Executor):
    """Trains nothing: each cell of each task is three events (started, one episode's metrics, done; done with
    an error for the cells in ``fail``), with a tick before each, in this process."""

    kind = "scripted"

    def __init__(self, fail: Sequence[str] = ()) -> None:
        self.workers, self.fail = 1, set(fail)

    def run(self, tasks: Sequence[Task] | TaskSource, on_event, on_tick) -> None:
        source = as_source(tasks)
        while (task := source.next_task()) is not None:
            for cell in task.cells:
                error = "Traceback ...\nRuntimeError: scripted" if cell.key in self.fail else None
                for event in (Started(cell.key, "here:1"),
                              TrackerCall(cell.key, "log_metrics", ({"train/return": -1.0}, 1)),
                              Done(cell.key, error, 0.5)):
                    on_tick()
                    on_event(event)


class Heard(NullObserver):
    """What run_grid told the observer, in order; it asks to stop once ``stop_after`` cells have started."""

    def __init__(self, stop_after: int | None = None) -> None:
        self.calls: list[tuple] = []
        self.stop_after = stop_after

    def cell_started(self, cell, worker) -> None:
        self.calls.append(("started", cell.key))

    def cell_finished(self, cell, run_id) -> None:
        self.calls.append(("finished", cell.key, run_id))

    def cell_done(self, cell, error, seconds) -> None:
        self.calls.append(("done", cell.key, error is None))

    def stop_requested(self) -> bool:
        return self.stop_after is not None and sum(c[0] == "started" for c in self.calls) >= self.stop_after


# -- the observer ---------------------------------------------------------------------------------------------


def test_the_observer_hears_each_finished_cell_with_its_run_before_it_hears_the_cell_done(store, tmp_path):
    grid = load_grid(write_grid(tmp_path / "g.yaml", **TWO_CELLS))
    failing = grid.cells[1].key
    heard = Heard()
    outcome = run_grid(grid, ScriptedExecutor(fail=[failing]), store, "observed", heard)
    assert (outcome.finished, [c.key for c in outcome.failed]) == (1, [failing])
    runs = {r.data.tags["cell_key"]: r for r in children(runs_of(store, "observed"))}
    ok = grid.cells[0].key
    assert runs[ok].info.status == "FINISHED" and runs[failing].info.status == "FAILED"
    finished = [c for c in heard.calls if c[0] == "finished"]
    assert finished == [("finished", ok, runs[ok].info.run_id)]  # the failed cell is not reported finished
    assert heard.calls.index(finished[0]) == heard.calls.index(("done", ok, True)) - 1


def test_an_observer_asking_to_stop_ends_the_grid_between_events_as_ctrl_c_does(store, tmp_path):
    grid = load_grid(write_grid(tmp_path / "g.yaml", **TWO_CELLS))
    heard = Heard(stop_after=2)  # asked once the second cell has started: before its metrics arrive
    with pytest.raises(GridInterrupted) as stopped:
        run_grid(grid, ScriptedExecutor(), store, "stopped", heard, command="ppmp grid g.yaml")
    assert (stopped.value.finished, stopped.value.killed, stopped.value.total) == (1, 1, 2)
    assert stopped.value.command == "ppmp grid g.yaml"
    runs = runs_of(store, "stopped")
    assert sorted(r.info.status for r in children(runs)) == ["FINISHED", "KILLED"]
    (parent,) = parents(runs)
    assert parent.info.status == "KILLED" and "killed (interrupted)" in parent.data.tags["mlflow.note.content"]


# -- what the store holds ---------------------------------------------------------------------------------


def test_a_dry_runs_state_creates_neither_a_store_nor_an_experiment(store, tmp_path):
    missing = tmp_path / "none" / "mlflow.db"
    state = read_only_state(f"sqlite:///{missing}", "anything")
    assert not state.finished and not state.live_grids and not missing.exists()
    state = read_only_state(store, "not-there-yet")
    assert not state.finished and MlflowClient(store).get_experiment_by_name("not-there-yet") is None


def test_cells_go_to_workers_one_a_task_or_as_seeds_of_one_cell_in_lockstep(tmp_path):
    grid = load_grid(write_grid(tmp_path / "g.yaml", **dict(TWO_CELLS, agents=["ddpg", "ddpg-authors"],
                                                                 seeds=[0, 1, 2])))
    single = tasks_for(grid.cells, grid.imports)
    assert [t.cells for t in single] == [(c,) for c in grid.cells] and not any(t.vectorized for t in single)
    grouped = tasks_for(grid.cells, grid.imports, seeds_per_task=2)
    assert [[(c.config.agent, c.config.seed) for c in t.cells] for t in grouped] == [
        [("ddpg", 0), ("ddpg", 1)], [("ddpg", 2)], [("ddpg-authors", 0), ("ddpg-authors", 1)], [("ddpg-authors", 2)]]
    assert all(t.vectorized for t in grouped)


def test_the_writer_refuses_a_tracker_call_it_does_not_know():
    with pytest.raises(ValueError, match="unknown tracker call 'delete_run' from a worker"):
        CellWriter._apply(None, TrackerCall("k", "delete_run", ()))


# -- resume after SIGKILL --------------------------------------------------------------------------


def _cell_statuses(db: Path) -> list[str]:
    """Statuses of the cell runs, read straight from SQLite in read-only mode while the grid writes (the poll
    never holds a lock the grid's writes wait on)."""
    try:
        with sqlite3.connect(f"file:{db}?mode=ro", uri=True, timeout=1) as con:
            return [row[0] for row in con.execute(
                "SELECT r.status FROM runs r JOIN tags t ON t.run_uuid = r.run_uuid AND t.key = 'cell_key'")]
    except sqlite3.OperationalError:  # the grid holds the write lock
        return []


def test_sigkilled_grid_resumes_with_every_cell_finished_exactly_once(tmp_path, new_store):
    # 4 cells, each long enough that one has finished while another runs for some seconds, even on a loaded
    # machine (at 6 episodes the grid once ended, on 2 busy cores, before the poll below saw both at once)
    grid = dict(TINY_GRID, agents=["pmp"], episodes=12, eval_every=3)
    path = write_grid(tmp_path / "killme.yaml", **grid)
    store = new_store(tmp_path / "mlflow.db")
    proc = subprocess.Popen([sys.executable, "-m", "ppmp.cli", "grid", str(path), "-j", "2",
                             "--tracking-uri", store], cwd=ROOT, start_new_session=True,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 180
    try:
        while True:
            assert proc.poll() is None, f"grid ended before it could be killed: {proc.stderr.read()}"
            status = _cell_statuses(tmp_path / "mlflow.db")
            if "FINISHED" in status and "RUNNING" in status:
                break
            assert time.monotonic() < deadline, status
            time.sleep(0.1)
    finally:
        try:
            os.killpg(proc.pid, signal.SIGKILL)  # the grid process and its workers, mid-way
        except ProcessLookupError:
            pass
        proc.wait()
    killed = runs_of(store, "killme")
    finished_before = {r.info.run_id for r in children(killed) if r.info.status == "FINISHED"}
    running_before = {r.info.run_id for r in children(killed) if r.info.status == "RUNNING"}
    assert finished_before and running_before and len(finished_before) < 4
    (old_parent,) = parents(killed)
    assert old_parent.info.status == "RUNNING"

    state = read_only_state(store, "killme")  # what --dry-run reports: the partial runs do not count as done
    assert sorted(state.finished.values()) == sorted(finished_before)
    assert [s for _, s in plan(load_grid(path), state)].count("done") == len(finished_before)

    again = run_cli("grid", str(path), "-j", "2", "--tracking-uri", store, cwd=ROOT)
    assert again.returncode == 0, again.stderr
    runs = runs_of(store, "killme")
    cells = children(runs)
    done = [r for r in cells if r.info.status == "FINISHED"]
    assert sorted(r.data.tags["cell_key"] for r in done) == sorted(c.key for c in load_grid(path).cells)
    assert finished_before <= {r.info.run_id for r in done}  # what had finished was not run again
    assert all(r.info.status == "KILLED" for r in cells if r.info.run_id in running_before)
    assert not [r for r in runs if r.info.status == "RUNNING"]
    by_id = {r.info.run_id: r for r in runs}
    assert by_id[old_parent.info.run_id].info.status == "KILLED"
    assert "killed" in by_id[old_parent.info.run_id].data.tags["mlflow.note.content"]
    (new_parent,) = [p for p in parents(runs) if p.info.run_id != old_parent.info.run_id]
    assert new_parent.data.tags["cells_skipped"] == str(len(finished_before))
    assert new_parent.data.tags["cells_done"] == "4"
    for r in done:
        assert_complete(store, r, grid["episodes"], grid["eval_every"])


# -- provenance on resume ---------------------------------------------------------------------------


def test_resume_counts_cells_made_by_another_commit_and_reruns_them_on_request(tmp_path, new_store):
    path = write_grid(tmp_path / "prov.yaml", **TWO_CELLS)
    store = new_store(tmp_path / "mlflow.db")
    first = run_grid(load_grid(path), LocalExecutor(1), store, "prov")
    assert (first.finished, first.failed, first.other_code) == (2, [], 0)
    runs = runs_of(store, "prov")
    assert all(r.data.tags[GIT_COMMIT] == current_commit() for r in runs)  # parent and cells
    # One cell as if an earlier commit had made it.
    old = next(r for r in children(runs) if r.data.tags["seed"] == "1")
    MlflowClient(store).set_tag(old.info.run_id, GIT_COMMIT, "0" * 40)

    again = run_main("grid", str(path), "--tracking-uri", store, cwd=ROOT)
    assert again.returncode == 0, again.stderr
    assert "2 already done, 0 finished" in again.stderr
    assert "1 finished cells were made by another commit: skipped; --rerun-other-code reruns them" in again.stderr
    rerun = run_main("grid", str(path), "--rerun-other-code", "--tracking-uri", store, cwd=ROOT)
    assert rerun.returncode == 0, rerun.stderr
    assert "1 already done, 1 finished, 0 failed" in rerun.stderr
    cells = children(runs_of(store, "prov"))
    assert len(cells) == 3
    new = [r for r in cells if r.data.tags["seed"] == "1" and r.info.run_id != old.info.run_id]
    assert len(new) == 1 and new[0].data.tags[GIT_COMMIT] == current_commit()
    parent = max(parents(runs_of(store, "prov")), key=lambda r: r.info.start_time)
    assert parent.data.tags["cells_other_code"] == "1" and parent.data.tags["rerun_other_code"] == "true"
    # Now every cell has a run of this commit: nothing is left to rerun.
    last = run_main("grid", str(path), "--rerun-other-code", "--tracking-uri", store, cwd=ROOT)
    assert last.returncode == 0 and "2 already done, 0 finished" in last.stderr
    assert "another commit" not in last.stderr


# -- one live grid per experiment ---------------------------------------------------------------------


def test_a_live_grid_blocks_a_second_one_and_what_dead_grids_left_running_is_killed(store, tmp_path):
    tracker = MlflowTracker(store, "busy")
    old = f"{time.time() - 3600:.0f}"

    def grid_run(host: str, pid: str, beat: str):
        return tracker.start_run("grid other.yaml", {"grid_file": "other.yaml", "grid_host": host,
                                                     "grid_pid": pid, "grid_heartbeat": beat})

    here = socket.gethostname()
    dead_here = grid_run(here, "999999999:1", old)  # no such process
    dead_there = grid_run("elsewhere", "42", old)  # another host, silent for an hour
    live_there = grid_run("elsewhere", "42", f"{time.time():.0f}")
    orphan = tracker.start_run("cell", {"cell_key": "k1"}, parent_run_id=dead_here.run_id)
    state = store_state(tracker.client, tracker.experiment_id)
    assert {r.info.run_id for r in state.stale_parents} == {dead_here.run_id, dead_there.run_id}
    assert [r.info.run_id for r in state.live_grids] == [live_there.run_id]
    assert [r.info.run_id for r in state.stale_children] == [orphan.run_id]
    assert state.status("k1") == "failed" and not state.finished
    _end_abandoned_runs(tracker.client, state)
    assert {tracker.client.get_run(r).info.status for r in (dead_here.run_id, dead_there.run_id,
                                                             orphan.run_id)} == {"KILLED"}
    live_there.end("FINISHED")
    live_here = grid_run(here, _process_token(os.getppid()), old)  # pytest's parent: alive, not us
    grid = load_grid(write_grid(tmp_path / "g.yaml", **TWO_CELLS))
    with pytest.raises(GridBusyError, match=r"experiment 'busy' has a grid running \(other.yaml, pid"):
        run_grid(grid, LocalExecutor(1), store, "busy")
    assert len(children(runs_of(store, "busy"))) == 1  # nothing started
    live_here.end("FINISHED")
