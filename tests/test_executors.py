"""Executors: where a grid's cells run. A cell that raises or a worker that dies fails alone (real worker
processes, a real SIGKILL); what a dead worker leaves is salvaged; the tick between events stops and beats; a
local Ray's node is on loopback, a cluster's address is the user's."""

from __future__ import annotations

import os
import sys
import types
from pathlib import Path

import pytest
from mlflow.tracking import MlflowClient

from harness.grid import executors
from harness.grid.executors import (
    Done,
    ExecutorError,
    LocalExecutor,
    Started,
    Task,
    TaskQueue,
    Ticker,
    cluster_runtime_env,
    make_executor,
)
from harness.grid.spec import load_grid
from tests.conftest import ROOT, TINY, run_cli
from tests.grid_store import EPISODES, EVAL_EVERY, TINY_GRID, assert_complete, children, parents, runs_of, write_grid

# -- failure isolation: real workers, a real SIGKILL ---------------------------------------------------


def test_a_cell_that_raises_or_whose_worker_dies_fails_alone(tmp_path, new_store):
    grid = dict(TINY_GRID, agents=["ddpg"], envs=["DyingPendulum-v0", "FailingPendulum-v0", "Pendulum-v1"],
                seeds=[0], imports=["tests.failing_env"], overrides={"ddpg": dict(TINY)})
    path = write_grid(tmp_path / "failing.yaml", **grid)
    store = new_store(tmp_path / "mlflow.db")
    proc = run_cli("grid", str(path), "-j", "2", "--tracking-uri", store, cwd=ROOT)
    assert proc.returncode == 1, proc.stderr  # some cells failed: 1 (2 is for bad input only)
    assert "3 cells, 0 already done, 1 finished, 2 failed" in proc.stderr
    assert "2 of 3 cells failed" in proc.stderr
    runs = runs_of(store, "failing")
    cells = {(r.data.tags["env"], r.data.tags["seed"]): r for r in children(runs)}
    assert len(cells) == 3
    client = MlflowClient(store)
    for (env, _), r in cells.items():
        if env == "Pendulum-v1":
            assert r.info.status == "FINISHED"
            assert_complete(store, r, EPISODES, EVAL_EVERY)
            continue
        assert r.info.status == "FAILED"
        tb = Path(client.download_artifacts(r.info.run_id, "traceback.txt")).read_text()
        if env == "FailingPendulum-v0":
            assert "RuntimeError: FailingPendulum: injected failure" in tb
            # episode 1 (20 steps) finished before the failure at step 26: its metrics were kept
            assert [m.step for m in client.get_metric_history(r.info.run_id, "train/return")] == [1]
        else:
            assert "died (exit code -9, killed by SIGKILL)" in tb
    (parent,) = parents(runs)
    assert parent.info.status == "FAILED" and parent.data.tags["cells_failed"] == "2"
    assert parent.data.tags["cells_done"] == "1"
    assert "2 failed" in parent.data.tags["mlflow.note.content"]
    assert proc.stderr.count("failed: ddpg") == 2


DIES_IN_WORKERS = """import multiprocessing, os
if multiprocessing.parent_process() is not None:  # a grid's worker, not the grid process that checks the imports
    os._exit(3)
"""


def test_a_cell_whose_workers_die_before_starting_it_fails_after_one_retry_not_never(tmp_path, new_store):
    (tmp_path / "dies_in_workers.py").write_text(DIES_IN_WORKERS)
    grid = dict(TINY_GRID, agents=["ddpg"], seeds=[0], error_rates=[0.0], imports=["dies_in_workers"],
                overrides={"ddpg": dict(TINY)})
    path = write_grid(tmp_path / "dying.yaml", **grid)
    store = new_store(tmp_path / "mlflow.db")
    proc = run_cli("grid", str(path), "-j", "1", "--tracking-uri", store, cwd=tmp_path, timeout=120,
                   env={"PYTHONPATH": f"{tmp_path}{os.pathsep}{ROOT}"})
    assert proc.returncode == 1, proc.stderr
    assert "1 cells, 0 already done, 0 finished, 1 failed" in proc.stderr, proc.stderr
    (run,) = children(runs_of(store, "dying"))
    tb = Path(MlflowClient(store).download_artifacts(run.info.run_id, "traceback.txt")).read_text()
    assert "died (exit code 3) before this cell started, 2 workers in a row (it is not handed out again)" in tb


def test_ray_missing_is_a_clear_message(monkeypatch):
    monkeypatch.setitem(sys.modules, "ray", None)  # what `import ray` meets where the extra is not installed
    with pytest.raises(ExecutorError, match=r"needs Ray, which is not installed: pip install '\.\[ray\]'"):
        make_executor("ray", 2)


# -- the tick between events ---------------------------------------------------------------------------


class Clock:
    """``time.monotonic`` as a test moves it."""

    def __init__(self) -> None:
        self.now = 1000.0

    def __call__(self) -> float:
        return self.now


def test_the_tick_beats_once_per_period_and_a_stop_request_raises_before_any_beat(monkeypatch):
    clock = Clock()
    monkeypatch.setattr(executors, "time", types.SimpleNamespace(monotonic=clock))  # this module's clock only
    beats, stop = [], [False]
    ticker = Ticker(lambda: stop[0], lambda: beats.append(clock.now), every=60)
    for now in (1000.0, 1030.0, 1059.0):
        clock.now = now
        ticker.tick()
    assert beats == []  # not yet a period since the start
    clock.now = 1060.0
    ticker.tick()
    ticker.tick()
    assert beats == [1060.0]  # once, and counted again from here
    clock.now = 1100.0
    ticker.beat_now()  # a beat out of turn (the study's, before it claims a trial) restarts the period
    clock.now = 1159.0
    ticker.tick()
    assert beats == [1060.0, 1100.0]
    stop[0] = True
    clock.now = 2000.0
    with pytest.raises(KeyboardInterrupt):
        ticker.tick()
    assert beats == [1060.0, 1100.0]  # the stop comes first: nothing is written after it was asked for


# -- what a dead worker leaves ----------------------------------------------------------------------------


def _cells(folder: Path, n: int) -> list:
    """``n`` cells of one tiny grid (seeds 0 to n - 1)."""
    path = write_grid(folder / "cells.yaml", **dict(TINY_GRID, agents=["ddpg"], error_rates=[0.0], seeds=list(range(n)),
                                                    overrides={"ddpg": dict(TINY)}))
    return load_grid(path).cells


def test_a_dead_workers_running_cell_fails_and_its_unstarted_cells_go_back_once(tmp_path):
    a, b, c = _cells(tmp_path, 3)
    ledger, told = executors._Ledger(), []
    task = Task((a, b, c), ("some.module",), vectorized=False)
    for event in (Started(a.key, "w"), Done(a.key, None, 1.0), Started(b.key, "w")):
        ledger.see(event)
    rest = ledger.salvage(task, "worker process 7 died (exit code -9)", told.append)
    assert [(e.key, e.error) for e in told] == [(b.key, "worker process 7 died (exit code -9) while running this cell")]
    assert rest == Task((c,), ("some.module",), vectorized=False)  # a's result stands; c runs elsewhere
    told.clear()
    again = ledger.salvage(rest, "worker process 8 died (exit code 3)", told.append)
    assert again is None and [e.key for e in told] == [c.key]
    assert told[0].error == ("worker process 8 died (exit code 3) before this cell started, 2 workers in a row (it "
                             "is not handed out again)")


def test_a_task_queue_runs_in_order_and_hands_a_requeued_task_out_first(tmp_path):
    a, b, c = (Task((cell,)) for cell in _cells(tmp_path, 3))
    queue = TaskQueue([a, b, c])
    assert queue.next_task() == a and queue.next_task() == b
    queue.requeue(b)  # its worker died before starting it
    assert [queue.next_task(), queue.next_task()] == [b, c]
    assert queue.next_task() is None and queue.exhausted


def test_a_bad_executor_or_worker_count_is_one_line():
    with pytest.raises(ExecutorError, match="^unknown executor 'slurm'; expected local or ray$"):
        make_executor("slurm", 2)
    with pytest.raises(ExecutorError, match="^-j must be at least 1, got 0$"):
        LocalExecutor(0)


# -- Ray: a local node on loopback, a cluster as the user names it -----------------------------------------


def test_a_cluster_gets_this_checkouts_packages():
    env = cluster_runtime_env()
    assert env["py_modules"] == [str(ROOT / name) for name in ("agents", "harness", "studies", "reports")]
    assert env["env_vars"] == {"OMP_NUM_THREADS": "1"}
