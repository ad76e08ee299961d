"""``ppmp report`` without ``--experiment``: after ``ppmp grid quick.yaml`` it reports on ``quick``; where that
is ambiguous or there is nothing to report, one line names the experiments. Real grid, real store."""

from __future__ import annotations

import pytest
import yaml

from harness.tracking import MlflowTracker
from ppmp.cli import main

TINY_DDPG = {"hidden": [8, 8], "batch_size": 8, "learning_starts": 8}


def cli(capsys, *args: str) -> tuple[int, str]:
    status = main(list(args))
    return status, capsys.readouterr().err


@pytest.fixture(scope="module")
def quick_store(tmp_path_factory, new_store):
    """``ppmp grid quick.yaml`` (one tiny DDPG cell) into a fresh store: experiment ``quick``."""
    root = tmp_path_factory.mktemp("report-default")
    grid = root / "quick.yaml"
    grid.write_text(yaml.safe_dump({
        "agents": ["ddpg"], "envs": ["Pendulum-v1"], "error_rates": [0.0], "seeds": [0], "episodes": 2,
        "max_episode_steps": 20, "eval_every": 1, "eval_episodes": 1, "checkpoint": False,
        "overrides": {"ddpg": TINY_DDPG}}))
    uri = new_store(root / "mlflow.db")
    assert main(["grid", str(grid), "-j", "1", "--tracking-uri", uri]) == 0
    return uri, root


def tiny_run(uri: str, experiment: str) -> None:
    assert main(["run", "--agent", "ddpg", "--env", "Pendulum-v1", "--episodes", "1", "--max-episode-steps", "10",
                 "--eval-every", "0", "--set", "hidden=[8, 8]", "--experiment", experiment,
                 "--tracking-uri", uri]) == 0


def test_report_without_experiment_finds_the_grids_experiment(quick_store, capsys, tmp_path):
    uri, _ = quick_store
    tiny_run(uri, "sensitivity")  # read beside the main experiment, never chosen as it
    MlflowTracker(uri, "empty")  # an experiment without runs does not count
    capsys.readouterr()
    status, err = cli(capsys, "report", "--tracking-uri", uri, "--out", str(tmp_path / "out"), "--no-log",
                      "--formats", "png", "--reps", "20")
    assert status == 0, err
    assert "report on 1 runs of 'quick'" in err
    assert (tmp_path / "out" / "summary.md").is_file()


def test_with_several_experiments_the_last_grids_is_reported_and_named(quick_store, capsys, tmp_path):
    # after the test above (file order): it adds experiments with runs to the shared store
    uri, root = quick_store
    tiny_run(uri, "default")  # a later single run is not a grid: the grid's experiment is still the one
    capsys.readouterr()
    args = ("report", "--tracking-uri", uri, "--no-log", "--formats", "png", "--reps", "20")
    status, err = cli(capsys, *args, "--out", str(tmp_path / "a"))
    assert status == 0, err
    assert "ppmp report: experiment 'quick', the last grid's (also with runs: default;" in err
    assert "report on 1 runs of 'quick'" in err
    # a later grid into another experiment: that one is now the last grid's
    grid = yaml.safe_load((root / "quick.yaml").read_text())
    (root / "later.yaml").write_text(yaml.safe_dump({**grid, "seeds": [1]}))
    assert main(["grid", str(root / "later.yaml"), "-j", "1", "--tracking-uri", uri]) == 0
    capsys.readouterr()
    status, err = cli(capsys, *args, "--out", str(tmp_path / "b"))
    assert status == 0, err
    assert "experiment 'later', the last grid's (also with runs: default, quick;" in err
    assert "report on 1 runs of 'later'" in err


def test_several_experiments_and_no_grid_are_one_line_naming_them(tmp_path, capsys, new_store):
    uri = new_store(tmp_path / "mlflow.db")
    tiny_run(uri, "default")
    tiny_run(uri, "mine")
    capsys.readouterr()
    status, err = cli(capsys, "report", "--tracking-uri", uri, "--out", str(tmp_path / "out"), "--no-log")
    lines = err.strip().splitlines()
    assert status == 2 and len(lines) == 1, err
    assert lines[0] == (f"ppmp report: error: 2 experiments in {uri} have finished training runs (default, mine) "
                        "and none was written by ppmp grid; pick one with --experiment NAME")
    assert not (tmp_path / "out").exists()


def test_a_store_without_training_runs_is_one_line_naming_its_experiments(tmp_path, capsys, new_store):
    uri = new_store(tmp_path / "mlflow.db")
    MlflowTracker(uri, "empty")
    status, err = cli(capsys, "report", "--tracking-uri", uri, "--out", str(tmp_path / "out"))
    lines = err.strip().splitlines()
    assert status == 2 and len(lines) == 1, err
    assert lines[0] == (f"ppmp report: error: no experiment in {uri} has finished training runs (experiments there: "
                        "Default, empty); run a grid first (ppmp grid studies/quick.yaml) or pass --experiment NAME")
