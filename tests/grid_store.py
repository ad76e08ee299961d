"""A grid's runs in a real MLflow store, as the grid tests read them (tests/test_grid.py, test_orchestrator.py,
test_executors.py, test_ray_cluster.py): the tiny grid's settings, the runs of an experiment, and the check that
a cell's run is complete."""

from __future__ import annotations

import csv
import io
from pathlib import Path

import pytest
import yaml
from mlflow.tracking import MlflowClient

from tests.conftest import TINY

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
