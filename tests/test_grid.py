"""Grids end to end: real worker processes, a real SQLite MLflow store, a real SIGKILL, a real local Ray."""

from __future__ import annotations

import csv
import io
import os
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from mlflow.tracking import MlflowClient

from harness.grid import GridError, load_grid, parse_grid
from harness.orchestrator import plan, read_state
from tests.conftest import ROOT, TINY, run_cli, run_main

#: Metrics every cell run must have at every episode (docs/guide/cli.md, "What a run records").
PER_EPISODE = {"train/return", "feedback/rate", "feedback/count", "feedback/cumulative", "feedback/errors",
               "env/steps", "episode/length"}
EPISODES, EVAL_EVERY = 4, 2

#: The issue's tiny grid: 2 agents x 2 seeds x 2 error rates = 8 cells.
TINY_GRID = {
    "agents": ["pmp", "dcoach"],
    "envs": ["Pendulum-v1"],
    "error_rates": [0.0, 0.2],
    "seeds": [0, 1],
    "episodes": EPISODES,
    "max_episode_steps": 20,
    "eval_every": EVAL_EVERY,
    "eval_episodes": 1,
    "checkpoint": False,
    "overrides": {"pmp": dict(TINY), "dcoach": {"hidden": [16, 16], "batch_size": 8}},
}


def write_grid(path: Path, **fields) -> Path:
    path.write_text(yaml.safe_dump(fields, sort_keys=False))
    return path


def runs_of(store: str, experiment: str) -> list:
    client = MlflowClient(store)
    exp = client.get_experiment_by_name(experiment)
    return [] if exp is None else client.search_runs([exp.experiment_id], max_results=1000)


def children(runs):
    return [r for r in runs if "cell_key" in r.data.tags]


def parents(runs):
    return [r for r in runs if "grid_file" in r.data.tags]


def assert_complete(store: str, run, episodes: int, eval_every: int) -> None:
    """Every metric history of a cell run is complete: one value per episode, equal to its episodes.csv."""
    client = MlflowClient(store)
    rid = run.info.run_id
    assert PER_EPISODE <= set(run.data.metrics), set(run.data.metrics)
    for key in run.data.metrics:
        steps = [m.step for m in client.get_metric_history(rid, key)]
        assert len(steps) == len(set(steps)), (key, steps)  # nothing written twice
        if key in PER_EPISODE:
            assert sorted(steps) == list(range(1, episodes + 1)), (key, steps)
    evals = sorted(m.step for m in client.get_metric_history(rid, "eval/return"))
    assert evals == list(range(eval_every, episodes + 1, eval_every))
    rows = list(csv.DictReader(io.StringIO(
        Path(client.download_artifacts(rid, "episodes.csv")).read_text())))
    logged = {m.step: m.value for m in client.get_metric_history(rid, "train/return")}
    assert {int(r["episode"]): float(r["train_return"]) for r in rows} == pytest.approx(logged)


def returns_by_cell(store: str, experiment: str) -> dict[str, list[float]]:
    client = MlflowClient(store)
    out = {}
    for r in children(runs_of(store, experiment)):
        hist = sorted(client.get_metric_history(r.info.run_id, "train/return"), key=lambda m: m.step)
        evals = sorted(client.get_metric_history(r.info.run_id, "eval/return"), key=lambda m: m.step)
        out[r.data.tags["cell_key"]] = [m.value for m in hist] + [m.value for m in evals]
    return out


@pytest.fixture(scope="module")
def tiny_local(tmp_path_factory, new_store):
    """The tiny grid run once with -j 2 by the real CLI; shared by the tests that read its store."""
    tmp = tmp_path_factory.mktemp("grid")
    path = write_grid(tmp / "tiny.yaml", **TINY_GRID)
    store = new_store(tmp / "mlflow.db")
    proc = run_cli("grid", str(path), "-j", "2", "--tracking-uri", store, cwd=ROOT)
    return path, store, proc


# -- the tiny grid ----------------------------------------------------------------------------


def test_tiny_grid_with_two_workers_gives_eight_finished_runs_under_one_parent(tiny_local):
    path, store, proc = tiny_local
    assert proc.returncode == 0, proc.stderr
    runs = runs_of(store, "tiny")
    (parent,) = parents(runs)
    cells = children(runs)
    assert len(cells) == 8 and all(r.info.status == "FINISHED" for r in cells)
    assert {r.data.tags["mlflow.parentRunId"] for r in cells} == {parent.info.run_id}
    expected = {c.key: c for c in load_grid(path).cells}
    assert {r.data.tags["cell_key"] for r in cells} == set(expected)
    for r in cells:
        cell = expected[r.data.tags["cell_key"]]
        assert r.info.run_name == cell.name
        assert {k: r.data.tags[k] for k in cell.tags()} == cell.tags()
        assert r.data.tags["teacher"] == "oracle"
        assert r.data.params["teacher.resolution"] == ("0.0" if cell.config.agent == "dcoach" else "0.125")
        assert_complete(store, r, EPISODES, EVAL_EVERY)
    # error rate 0.2 made mistakes, 0.0 none: the cells really differ by their teacher
    errors = {(r.data.tags["agent"], r.data.tags["error_rate"]): r.data.metrics["feedback/errors"] for r in cells}
    assert all(v == 0 for (a, e), v in errors.items() if e == "0.0")
    t = parent.data.tags
    assert parent.info.status == "FINISHED"
    assert (t["grid_file"], t["cells_total"], t["cells_done"], t["cells_failed"]) == (str(path), "8", "8", "0")
    note = t["mlflow.note.content"]
    assert "8 cells" in note and "Ended: finished" in note and "8 finished, 0 failed" in note
    client = MlflowClient(store)
    assert Path(client.download_artifacts(parent.info.run_id, "grid.yaml")).read_text() == path.read_text()
    assert "8 finished, 0 failed" in proc.stderr


def test_a_finished_grid_started_again_runs_nothing(tiny_local):
    from harness.executors import LocalExecutor
    from harness.orchestrator import run_grid

    path, store, _ = tiny_local
    before = {r.info.run_id for r in runs_of(store, "tiny")}
    dry = run_main("grid", str(path), "--dry-run", "--tracking-uri", store, cwd=ROOT)
    assert dry.returncode == 0, dry.stderr
    assert "8 cells: 8 done, 0 failed or killed before, 0 to run" in dry.stdout
    assert sum(line.split()[1] == "done" for line in dry.stdout.splitlines()[1:9]) == 8
    outcome = run_grid(load_grid(path), LocalExecutor(2), store, "tiny")
    assert (outcome.skipped, outcome.finished, outcome.failed) == (8, 0, [])
    new = [r for r in runs_of(store, "tiny") if r.info.run_id not in before]
    assert len(new) == 1 and "grid_file" in new[0].data.tags  # a parent run and no cell run
    assert new[0].data.tags["cells_skipped"] == "8" and new[0].data.tags["cells_done"] == "8"


def test_ray_executor_gives_the_same_result_as_local(tiny_local):
    pytest.importorskip("ray", reason="Ray is an optional extra: pip install '.[ray]'")
    path, store, proc = tiny_local
    assert proc.returncode == 0, proc.stderr
    ray_proc = run_cli("grid", str(path), "--executor", "ray", "-j", "2", "--experiment", "tiny-ray",
                       "--tracking-uri", store, cwd=ROOT)
    assert ray_proc.returncode == 0, ray_proc.stderr
    (parent,) = parents(runs_of(store, "tiny-ray"))
    assert parent.data.tags["executor"] == "ray" and parent.data.tags["cells_done"] == "8"
    local, remote = returns_by_cell(store, "tiny"), returns_by_cell(store, "tiny-ray")
    assert len(local) == 8 and remote == local
    for r in children(runs_of(store, "tiny-ray")):
        assert_complete(store, r, EPISODES, EVAL_EVERY)


def test_vectorised_seeds_log_every_seed_as_its_own_complete_run(tiny_local):
    """--vectorize-seeds 2: the two seeds of each cell train together; the store looks the same."""
    from harness.executors import LocalExecutor
    from harness.orchestrator import run_grid, tasks_for

    path, store, proc = tiny_local
    assert proc.returncode == 0, proc.stderr
    grid = load_grid(path)
    tasks = tasks_for(grid.cells, grid.imports, seeds_per_task=2)
    assert len(tasks) == 4 and all(t.vectorized and len(t.cells) == 2 for t in tasks)
    assert all(len({c.config.seed for c in t.cells}) == 2 for t in tasks)
    outcome = run_grid(grid, LocalExecutor(2), store, "tiny-vec", seeds_per_task=2)
    assert (outcome.finished, outcome.failed) == (8, [])
    cells = children(runs_of(store, "tiny-vec"))
    assert len(cells) == 8 and all(r.info.status == "FINISHED" for r in cells)
    for r in cells:
        assert_complete(store, r, EPISODES, EVAL_EVERY)
    local, vec = returns_by_cell(store, "tiny"), returns_by_cell(store, "tiny-vec")
    assert set(vec) == set(local)
    for key in local:  # batched matmuls round differently: equal up to float drift
        np.testing.assert_allclose(vec[key], local[key], rtol=1e-3, atol=1e-2)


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

    state = read_state(store, "killme")  # what --dry-run reports: the partial runs do not count as done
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


# -- failure isolation -----------------------------------------------------------------------------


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


# -- provenance on resume ---------------------------------------------------------------------------


def test_resume_counts_cells_made_by_another_commit_and_reruns_them_on_request(tmp_path, new_store):
    from harness.executors import LocalExecutor
    from harness.orchestrator import run_grid
    from harness.provenance import GIT_COMMIT, current_commit

    grid = dict(TINY_GRID, agents=["ddpg"], error_rates=[0.0], overrides={"ddpg": dict(TINY)})
    path = write_grid(tmp_path / "prov.yaml", **grid)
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


# -- validation --------------------------------------------------------------------------------------


BASE = """agents: [pmp, ddpg]
envs: [Pendulum-v1, LunarLanderContinuous-v3]
error_rates: [0.0, 0.1]
seeds: [0, 1]
episodes: {Pendulum-v1: 3, LunarLanderContinuous-v3: 2}
overrides: {pmp: {hidden: [16, 16], lr_actor: 1e-3, batch_size: 8}, Pendulum-v1: {max_episode_steps: 20}}
"""


def test_expansion_collapses_agents_without_feedback_and_applies_overrides_where_they_belong():
    grid = parse_grid(BASE + "partial: {envs: [LunarLanderContinuous-v3], agents: [pmp]}\n", Path("g.yaml"))
    teachers = [(c.config.agent, c.config.env_id, c.config.filled_teacher().kind,
                 c.config.filled_teacher().error_rate) for c in grid.cells]
    # pmp: 2 envs x 2 error rates x 2 seeds; ddpg: 2 envs x 2 seeds, no teacher; partial: 1 x 1 x 2 seeds
    assert len(grid.cells) == 8 + 4 + 2
    assert sum(t == ("ddpg", "Pendulum-v1", "none", 0.0) for t in teachers) == 2
    assert sum(t[2] == "partial" for t in teachers) == 2
    for c in grid.cells:
        assert c.config.max_episode_steps == (20 if c.config.env_id == "Pendulum-v1" else None)
        assert c.config.agent_overrides == ({"hidden": [16, 16], "lr_actor": 0.001, "batch_size": 8}
                                            if c.config.agent == "pmp" else {})
    assert len({c.key for c in grid.cells}) == len(grid.cells)
    # the key is the resolved config's: the same grid written differently gives the same keys
    again = parse_grid(BASE.replace("lr_actor: 1e-3", "lr_actor: 0.001") + "partial: {envs: "
                       "[LunarLanderContinuous-v3], agents: [pmp], error_rates: [0.0]}\n", Path("h.yaml"))
    assert [c.key for c in again.cells] == [c.key for c in grid.cells]


def test_the_shipped_studies_expand_to_their_documented_cell_counts():
    paper = load_grid(ROOT / "studies" / "paper.yaml")
    # ppmp, pmp, dcoach: 3 envs x 4 error rates x 10 seeds; ddpg, ddpg-authors: 3 envs x 10 seeds each;
    # partial: 3 agents x 10 seeds
    assert len(paper.cells) == 360 + 60 + 30
    assert "450 cells" in (ROOT / "docs" / "guide" / "grids.md").read_text()
    fidelity = {name: load_grid(ROOT / "studies" / f"fidelity-{name}.yaml") for name in ("pendulum", "mountaincar")}
    assert {k: len(g.cells) for k, g in fidelity.items()} == {"pendulum": 39, "mountaincar": 29}
    episodes = {c.config.env_id: c.config.episodes for c in paper.cells}
    assert episodes == {"Pendulum-v1": 200, "MountainCarContinuous-v0": 200, "LunarLanderContinuous-v3": 500}
    quick = load_grid(ROOT / "studies" / "quick.yaml")
    assert len(quick.cells) == 14
    assert "14 cells" in (ROOT / "docs" / "guide" / "grids.md").read_text()


@pytest.mark.parametrize("edit, message", [
    (lambda t: t + "colour: red\n", "g.yaml: colour: unknown key; expected one of: agents, envs,"),
    (lambda t: t.replace("[pmp, ddpg]", "[pmp, ppmq]"), "g.yaml: agents[1]: unknown agent 'ppmq'; expected one of:"),
    (lambda t: t.replace("[pmp, ddpg]", "[]"), "g.yaml: agents: expected a non-empty list, got []"),
    (lambda t: t.replace("[pmp, ddpg]", "[pmp, pmp]"), "g.yaml: agents: 'pmp' is listed twice"),
    (lambda t: t.replace("Pendulum-v1, Lunar", "Nope-v0, Lunar"), "g.yaml: envs[0]: unknown env 'Nope-v0'"),
    (lambda t: t.replace("Pendulum-v1, Lunar", "CartPole-v1, Lunar"),
     "g.yaml: envs[0]: env 'CartPole-v1' has a Discrete action space, expected a continuous Box"),
    (lambda t: t.replace("[0.0, 0.1]", "[0.0, 1.5]"), "g.yaml: error_rates[1]: expected a number in [0, 1], got 1.5"),
    (lambda t: t.replace("[0.0, 0.1]", "[0.0, high]"),
     "g.yaml: error_rates[1]: expected a number in [0, 1], got 'high'"),
    (lambda t: t.replace("seeds: [0, 1]", "seeds: [0, a]"), "g.yaml: seeds[1]: expected an integer >= 0, got 'a'"),
    (lambda t: t.replace("seeds: [0, 1]", "seeds: [-1]"), "g.yaml: seeds[0]: expected an integer >= 0, got -1"),
    (lambda t: t.replace("seeds: [0, 1]", "seeds: [0, 0]"), "g.yaml: seeds: 0 is listed twice"),
    (lambda t: t.replace("seeds: [0, 1]\n", ""), "g.yaml: seeds: missing; expected a list of integer seeds"),
    (lambda t: t.replace("{Pendulum-v1: 3, LunarLanderContinuous-v3: 2}", "0"),
     "g.yaml: episodes: expected a positive integer, got 0"),
    (lambda t: t.replace(", LunarLanderContinuous-v3: 2}", "}"),
     "g.yaml: episodes: no entry for LunarLanderContinuous-v3; expected a number for every env"),
    (lambda t: t.replace("LunarLanderContinuous-v3: 2}", "LunarLanderContinuous-v3: 2, Foo-v0: 1}"),
     "g.yaml: episodes.Foo-v0: not one of the grid's envs"),
    (lambda t: t.replace("LunarLanderContinuous-v3: 2}", "LunarLanderContinuous-v3: two}"),
     "g.yaml: episodes.LunarLanderContinuous-v3: expected a positive integer, got 'two'"),
    (lambda t: t.replace("batch_size: 8", "n_qq: 8"), "g.yaml: overrides.pmp: unknown pmp config field(s) n_qq"),
    (lambda t: t.replace("batch_size: 8", "batch_size: big"),
     "g.yaml: overrides.pmp.batch_size: expected an integer, got 'big'"),
    (lambda t: t.replace("hidden: [16, 16]", "hidden: 16"), "g.yaml: overrides.pmp.hidden: expected a list, got 16"),
    (lambda t: t.replace("{pmp: {hidden", "{ppmq: {hidden"),
     "g.yaml: overrides.ppmq: not an agent or an env; expected an agent (ppmp, pmp, ppmp-bc, ddpg,"),
    (lambda t: t.replace("max_episode_steps: 20", "max_steps: 20"),
     "g.yaml: overrides.Pendulum-v1.max_steps: unknown key; expected one of: eval_every, eval_episodes, "
     "max_episode_steps,"),
    (lambda t: t.replace("max_episode_steps: 20", "max_episode_steps: 0"),
     "g.yaml: overrides.Pendulum-v1.max_episode_steps: expected a positive integer, got 0"),
    (lambda t: t + "partial: {envs: [Pendulum-v1], agents: [pmp]}\n",
     "g.yaml: partial.envs[0]: no partial oracle for 'Pendulum-v1'; it exists for: LunarLanderContinuous-v3"),
    (lambda t: t + "partial: {envs: [LunarLanderContinuous-v3], agents: [ddpg]}\n",
     "g.yaml: partial.agents[0]: ddpg takes no feedback"),
    (lambda t: t + "partial: {envs: [LunarLanderContinuous-v3], agents: [pmp], seed: [1]}\n",
     "g.yaml: partial.seed: unknown key; did you mean seeds?"),
    (lambda t: t + "imports: [no_such_module]\n", "g.yaml: imports[0]: cannot import 'no_such_module'"),
    (lambda t: t + "error_model: bogus\n", "g.yaml: error_model: expected 'vector' or 'per_dim', got 'bogus'"),
    (lambda t: t + "eval_every: -1\n", "g.yaml: eval_every: expected an integer >= 0, got -1"),
    (lambda t: t + "checkpoint: yes please\n", "g.yaml: checkpoint: expected true or false, got 'yes please'"),
    (lambda t: t.replace("Pendulum-v1, Lunar", "Pendulum-v1, FailingPendulum-v0, Lunar").replace(
        "{Pendulum-v1: 3,", "{Pendulum-v1: 3, FailingPendulum-v0: 3,") + "imports: [tests.failing_env]\n",
     "g.yaml: cell pmp x FailingPendulum-v0 x seed 0: no synthetic oracle for 'FailingPendulum-v0'"),
    (lambda t: "[1, 2]\n", "g.yaml: expected a mapping with the keys agents, envs, error_rates, seeds, episodes"),
    (lambda t: "",
     "g.yaml: expected a mapping with the keys agents, envs, error_rates, seeds, episodes, got an empty"),
    (lambda t: t.replace("[pmp, ddpg]", "[pmp, ddpg"),
     "g.yaml: not valid YAML (line 2, column 5): expected ',' or ']'"),
])
def test_every_malformed_grid_has_its_own_one_line_error(edit, message):
    with pytest.raises(GridError) as info:
        parse_grid(edit(BASE), Path("g.yaml"))
    text = str(info.value)
    assert text.startswith(message), text
    assert "\n" not in text


def test_bad_grid_on_the_command_line_is_one_line_exit_2_and_starts_nothing(tmp_path):
    path = tmp_path / "bad.yaml"
    path.write_text(BASE.replace("[0.0, 0.1]", "[0.0, 1.5]"))
    store = ["--tracking-uri", f"sqlite:///{tmp_path / 'mlflow.db'}"]
    for args, message in [
        ([str(path)], "bad.yaml: error_rates[1]: expected a number in [0, 1], got 1.5"),
        ([str(tmp_path / "missing.yaml")], "missing.yaml: no such grid file"),
        ([str(path), "--ray-address", "auto"], "--ray-address needs --executor ray"),
        ([str(path), "-j", "0"], "expected a positive integer, got 0"),
    ]:
        proc = run_main("grid", *args, *store)
        lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
        assert proc.returncode == 2 and len(lines) == 1 and message in lines[0], proc.stderr
    assert not (tmp_path / "mlflow.db").exists()


def test_ray_missing_is_a_clear_message(monkeypatch):
    from harness.executors import ExecutorError, make_executor

    monkeypatch.setitem(sys.modules, "ray", None)  # what `import ray` meets where the extra is not installed
    with pytest.raises(ExecutorError, match=r"needs Ray, which is not installed: pip install '\.\[ray\]'"):
        make_executor("ray", 2)


def test_eta_scales_the_remaining_budget_by_what_finished_cells_used():
    from ppmp.cli.grid import Throughput

    t = Throughput(window=60)
    t.sample(0.0, 0)
    assert t.eta(1000) is None  # no rate yet
    t.sample(10.0, 500)  # 50 steps/s
    assert t.upper_bound and t.eta(2000) == pytest.approx(2000 / 50)  # before a cell ends: every step counted
    t.finished(steps=500, budget=1000)  # episodes ended early: half the budget used
    assert t.rate() == pytest.approx(50.0)
    assert not t.upper_bound and t.eta(2000) == pytest.approx(2000 * 0.5 / 50)


def test_a_live_grid_blocks_a_second_one_and_what_dead_grids_left_running_is_killed(store):
    import socket

    from harness.executors import LocalExecutor
    from harness.orchestrator import GridBusyError, _bury, _process_token, run_grid, scan
    from harness.tracking import MlflowTracker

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
    state = scan(tracker.client, tracker.experiment_id)
    assert {r.info.run_id for r in state.stale_parents} == {dead_here.run_id, dead_there.run_id}
    assert [r.info.run_id for r in state.live_grids] == [live_there.run_id]
    assert [r.info.run_id for r in state.stale_children] == [orphan.run_id]
    assert state.status("k1") == "failed" and not state.finished
    _bury(tracker.client, state)
    assert {tracker.client.get_run(r).info.status for r in (dead_here.run_id, dead_there.run_id,
                                                             orphan.run_id)} == {"KILLED"}
    live_there.end("FINISHED")
    live_here = grid_run(here, _process_token(os.getppid()), old)  # pytest's parent: alive, not us
    grid = parse_grid(BASE, Path("g.yaml"))
    with pytest.raises(GridBusyError, match=r"experiment 'busy' has a grid running \(other.yaml, pid"):
        run_grid(grid, LocalExecutor(1), store, "busy")
    assert len(children(runs_of(store, "busy"))) == 1  # nothing started
    live_here.end("FINISHED")
