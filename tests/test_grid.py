"""Grid files to cells, and the tiny grid end to end: real worker processes, a real SQLite MLflow store, a real
local Ray. The orchestrator's resume and the executors' failures have files of their own (test_orchestrator.py,
test_executors.py)."""

from __future__ import annotations

import os
import sys
from pathlib import Path

import numpy as np
import pytest
from mlflow.tracking import MlflowClient

from harness.grid.spec import GridError, load_grid, parse_grid
from tests.conftest import ROOT, run_cli, run_main
from tests.grid_store import (
    EPISODES,
    EVAL_EVERY,
    TINY_GRID,
    assert_complete,
    children,
    parents,
    returns_by_cell,
    runs_of,
    write_grid,
)
from tests.sockets import descendants, listening, not_loopback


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
    from harness.grid.executors import LocalExecutor
    from harness.grid.orchestrator import run_grid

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


def test_ray_executor_gives_the_same_result_as_local_on_a_loopback_node(tiny_local):
    """The tiny grid again on a local Ray, in this process: the same numbers, and while its cells run, the
    node's address and every socket this process and its children listen on are loopback (127.0.0.1)."""
    pytest.importorskip("ray", reason="Ray is an optional extra: pip install '.[ray]'")
    from harness.grid.executors import RayExecutor
    from harness.grid.orchestrator import NullObserver, run_grid

    path, store, proc = tiny_local
    assert proc.returncode == 0, proc.stderr

    class WhereRayListens(NullObserver):
        def __init__(self) -> None:
            self.nodes: list[str] = []
            self.addresses: set[tuple[str, int]] = set()

        def cell_started(self, cell, worker) -> None:
            import ray  # the executor's Ray, up while its cells run

            self.nodes += [node["NodeManagerAddress"] for node in ray.nodes()]
            self.addresses |= listening(descendants(os.getpid()))

    seen = WhereRayListens()
    outcome = run_grid(load_grid(path), RayExecutor(2), store, "tiny-ray", seen)
    assert (outcome.finished, outcome.failed) == (8, [])
    (parent,) = parents(runs_of(store, "tiny-ray"))
    assert parent.data.tags["executor"] == "ray" and parent.data.tags["cells_done"] == "8"
    local, remote = returns_by_cell(store, "tiny"), returns_by_cell(store, "tiny-ray")
    assert len(local) == 8 and remote == local
    for r in children(runs_of(store, "tiny-ray")):
        assert_complete(store, r, EPISODES, EVAL_EVERY)
    assert seen.nodes and set(seen.nodes) == {"127.0.0.1"}
    if sys.platform.startswith("linux"):  # sockets from /proc
        assert seen.addresses, "found no listening socket: the check below would pass for nothing"
        assert not_loopback(seen.addresses) == []


def test_vectorised_seeds_log_every_seed_as_its_own_complete_run(tiny_local):
    """--vectorize-seeds 2: the two seeds of each cell train together; the store looks the same."""
    from harness.grid.executors import LocalExecutor
    from harness.grid.orchestrator import run_grid, tasks_for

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
    (lambda t: t.replace("[pmp, ddpg]", "[pmp, ppmq]"),
     "g.yaml: agents[1]: unknown agent 'ppmq' (did you mean ppmp?); expected one of:"),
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
