"""The grid's longest-first order (harness/rates.py) and what it buys (studies/bench/makespan.py), on a real grid."""

from __future__ import annotations

import yaml
from mlflow import MlflowClient

from harness.rates import longest_first, steps_per_s
from studies.bench.makespan import makespan
from tests.conftest import ROOT, TINY, run_main


def test_longest_first_orders_by_the_estimate_and_keeps_ties_in_the_grids_order():
    cells = ["a", "b", "c", "d"]
    assert longest_first(cells, [1.0, 5.0, 1.0, 3.0]) == ["b", "d", "a", "c"]
    assert steps_per_s("no-such-agent") == min(steps_per_s(a) for a in ("ppmp", "pmp", "ddpg", "dcoach"))


def test_a_long_cell_left_to_the_end_lengthens_the_makespan():
    grid_order = [1.0, 1.0, 1.0, 1.0, 4.0]  # four short cells, then the long one: it runs alone at the end
    assert makespan(grid_order, 2) == 6.0
    assert makespan(longest_first(grid_order, grid_order), 2) == 4.0  # the bound max(sum / 2, longest)


def test_the_grid_starts_its_longest_cell_first(tmp_path, store):
    """D-COACH is listed first, but a PPMP step costs five times more (harness/measured_rates.json): with one
    worker, the PPMP cell runs first."""
    grid = {"agents": ["dcoach", "ppmp"], "envs": ["Pendulum-v1"], "error_rates": [0.0], "seeds": [0],
            "episodes": 2, "max_episode_steps": 20, "eval_every": 0, "checkpoint": False,
            "overrides": {"ppmp": dict(TINY), "dcoach": {"hidden": [16, 16], "batch_size": 8}}}
    path = tmp_path / "order.yaml"
    path.write_text(yaml.safe_dump(grid))
    res = run_main("grid", str(path), "-j", "1", "--tracking-uri", store, cwd=ROOT)
    assert res.returncode == 0, res.stderr
    client = MlflowClient(store)
    (exp,) = [e for e in client.search_experiments() if e.name == "order"]
    cells = [r for r in client.search_runs([exp.experiment_id]) if "cell_key" in r.data.tags]
    started = [r.data.tags["agent"] for r in sorted(cells, key=lambda r: r.info.start_time)]
    assert started == ["ppmp", "dcoach"]
