"""Results records: `ppmp report --record` writes one, `ppmp report --from` redraws the same numbers from it."""

from __future__ import annotations

import gzip
import json
from pathlib import Path

import pandas as pd
import pytest

from harness.provenance import CPU, GIT_COMMIT, current_tags
from reports import health
from reports.data import load_frame
from reports.record import PROVENANCE, RECORD_COLUMNS, TABLE, read_record
from tests.conftest import TINY, run_cli, run_main
from tests.tiny_grid import Budget, build_grid, tiny_cells

EXPERIMENT = "rec"
#: The summary files whose every byte a record must reproduce.
NUMBERS = ("summary.csv", "probability_of_improvement.csv", "runs.csv")


@pytest.fixture(scope="module")
def recorded(tmp_path_factory, new_store) -> dict:
    """A tiny real grid (PPMP and DDPG on Pendulum, two seeds, errors 0 and 0.2), reported with --record."""
    root = tmp_path_factory.mktemp("record")
    uri = new_store(root / "mlflow.db")
    cells = tiny_cells(agents=["ppmp", "ddpg"], seeds=(0, 1), error_rates=(0.0, 0.2), partial_seeds=())
    build_grid(uri, EXPERIMENT, cells, Budget(episodes=4, agent_overrides=dict(TINY)))
    out = root / "record"
    res = run_cli("report", "--experiment", EXPERIMENT, "--tracking-uri", uri, "--out", str(out), "--record",
                  "--reps", "200", "--formats", "png", "--no-log")
    assert res.returncode == 0, res.stderr
    return {"uri": uri, "root": root, "out": out, "cells": cells}


def body(summary_md: Path) -> list[str]:
    """summary.md without its first lines (which name the source) and the note naming the cache."""
    lines = summary_md.read_text().splitlines()
    return [line for line in lines[3:] if "(read from the cache)" not in line]


def test_record_holds_every_episode_bit_for_bit(recorded):
    rec = read_record(recorded["out"])
    stored = load_frame(recorded["uri"], EXPERIMENT).frame
    assert list(rec.frame.columns) == RECORD_COLUMNS
    key = ["run_id", "episode"]
    pd.testing.assert_frame_equal(rec.frame.sort_values(key).reset_index(drop=True),
                                  stored[RECORD_COLUMNS].sort_values(key).reset_index(drop=True))
    # The table path works as well as its folder, and rewriting the same runs writes the same bytes.
    assert read_record(recorded["out"] / TABLE).frame.equals(rec.frame)
    with gzip.open(recorded["out"] / TABLE) as f:
        assert f.readline().decode().strip() == ",".join(RECORD_COLUMNS)


def test_provenance_names_the_code_libraries_machine_and_grid(recorded):
    prov = json.loads((recorded["out"] / PROVENANCE).read_text())
    runs = len(recorded["cells"])
    assert prov["runs"] == runs and prov["experiment"] == EXPERIMENT
    assert prov["git_commits"] == {current_tags()[GIT_COMMIT]: runs}
    assert prov["cpu"] == {current_tags()[CPU]: runs}
    assert set(prov["versions"]) >= {"torch", "gymnasium", "mlflow", "numpy", "ppmp-harness"}
    assert all(isinstance(v, str) and v != "not recorded" for v in prov["versions"].values())
    assert prov["grids"] and all(g["grid_file"].endswith(".yaml") and g["command"].startswith("ppmp grid")
                                 and "reconstructed" not in g["command"] for g in prov["grids"])
    assert prov["wall_seconds"] > 0 and prov["run_seconds"] > 0
    assert prov["env_steps"] == sum(read_record(recorded["out"]).frame.groupby("run_id")["env_steps"].max())
    assert len(prov["run_tags"]) == runs


def test_report_from_the_record_reproduces_the_summary_exactly_without_mlflow(recorded, tmp_path):
    out = tmp_path / "again"
    # No store at all: --tracking-uri points at a file that does not exist, and must not be needed.
    res = run_main("report", "--from", str(recorded["out"]), "--out", str(out), "--reps", "200",
                   "--formats", "png", "--tracking-uri", f"sqlite:///{tmp_path / 'absent.db'}")
    assert res.returncode == 0, res.stderr
    assert not (tmp_path / "absent.db").exists()
    for name in NUMBERS:
        assert (out / name).read_bytes() == (recorded["out"] / name).read_bytes(), name
    assert body(out / "summary.md") == body(recorded["out"] / "summary.md")
    assert f"Record `{recorded['out']}`" in (out / "summary.md").read_text()
    for stem in ("sample_efficiency", "robustness_curves", "robustness_final"):
        assert (out / f"{stem}.png").stat().st_size > 5000


def test_an_experiment_overlays_onto_the_record_under_its_own_label(recorded, tmp_path):
    # The user's own runs of a cell the record holds, in another experiment of the same store.
    mine = tiny_cells(agents=["ppmp"], seeds=(0,), error_rates=(0.0,), partial_seeds=())
    build_grid(recorded["uri"], "mine", mine, Budget(episodes=4, agent_overrides=dict(TINY)))
    out = tmp_path / "overlay"
    res = run_main("report", "--from", str(recorded["out"]), "--experiment", "mine", "--experiment", EXPERIMENT,
                   "--tracking-uri", recorded["uri"], "--out", str(out), "--reps", "100", "--formats", "png",
                   "--no-log")
    assert res.returncode == 0, res.stderr
    runs = pd.read_csv(out / "runs.csv")
    # The user's run is told apart from the record's; the record's own experiment adds nothing twice.
    assert sorted(runs["agent"].unique()) == ["ddpg", "ppmp", "ppmp (mine)"]
    assert len(runs) == len(recorded["cells"]) + 1
    assert (runs["agent"] == "ppmp (mine)").sum() == 1


def test_two_records_of_different_envs_join_without_relabelling(recorded, tmp_path):
    frame = read_record(recorded["out"]).frame
    other = tmp_path / "other"
    other.mkdir()
    moved = frame.assign(env="MountainCarContinuous-v0", run_id=frame["run_id"] + "x")
    moved.to_csv(other / TABLE, index=False)
    out = tmp_path / "both"
    res = run_main("report", "--from", str(recorded["out"]), "--from", str(other), "--out", str(out),
                   "--reps", "100", "--formats", "png")
    assert res.returncode == 0, res.stderr
    runs = pd.read_csv(out / "runs.csv")
    assert sorted(runs["agent"].unique()) == ["ddpg", "ppmp"]
    assert sorted(runs["env"].unique()) == ["MountainCarContinuous-v0", "Pendulum-v1"]


@pytest.mark.parametrize("make, expected", [
    (lambda d: d, "has no episodes.csv.gz"),
    (lambda d: d / "nothing.csv.gz", "does not exist"),
    (lambda d: _write(d / "t.csv", "a,b\n1,2\n"), "missing columns run_id, parent_run_id"),
    (lambda d: _write(d / "t.csv.gz", "not gzip at all"), "not a results record"),
    (lambda d: _write(d / "t.csv", ""), "not a results record"),
])
def test_what_is_not_a_record_is_a_one_line_error(tmp_path, make, expected):
    res = run_main("report", "--from", str(make(tmp_path)), "--out", str(tmp_path / "out"))
    assert res.returncode == 2
    assert expected in res.stderr and len(res.stderr.strip().splitlines()) == 1, res.stderr
    assert "Traceback" not in res.stderr


def test_a_record_with_a_damaged_value_or_provenance_is_a_one_line_error(recorded, tmp_path):
    frame = read_record(recorded["out"]).frame
    frame.astype({"seed": str}).assign(seed="x").to_csv(tmp_path / TABLE, index=False)
    res = run_main("report", "--from", str(tmp_path), "--out", str(tmp_path / "out"))
    assert res.returncode == 2 and "a value is not what a results record holds" in res.stderr, res.stderr
    frame.to_csv(tmp_path / TABLE, index=False)
    (tmp_path / PROVENANCE).write_text("{not json")
    res = run_main("report", "--from", str(tmp_path), "--out", str(tmp_path / "out"))
    assert res.returncode == 2 and f"{PROVENANCE}: not JSON" in res.stderr, res.stderr
    assert len(res.stderr.strip().splitlines()) == 1


def test_record_needs_exactly_one_experiment(recorded, tmp_path):
    res = run_main("report", "--from", str(recorded["out"]), "--record", "--out", str(tmp_path / "o"))
    assert res.returncode == 2 and "--record writes one experiment's runs" in res.stderr
    assert not (tmp_path / "o").exists()


def _write(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


def test_a_record_from_before_teacher_models_still_reads(recorded, tmp_path):
    from reports.data import LATER_METRICS
    from reports.record import LATER_COLUMNS

    frame = read_record(recorded["out"]).frame
    frame.drop(columns=list(LATER_COLUMNS)).to_csv(tmp_path / TABLE, index=False)
    old = read_record(tmp_path).frame
    assert (old["teacher_model"] == "none").all() and (old["teacher_model_params"] == "").all()
    assert old[list(LATER_METRICS)].isna().all().all()  # a record from before the actor's health was logged
    pd.testing.assert_frame_equal(old.drop(columns=list(LATER_METRICS)), frame.drop(columns=list(LATER_METRICS)))


def test_the_record_has_the_actors_health_and_the_report_its_panel(recorded):
    frame = read_record(recorded["out"]).frame
    for agent in ("ppmp", "ddpg"):
        runs = frame[frame["agent"] == agent]
        assert runs[["actor_saturated", "actor_pre_tanh_max", "actor_share"]].notna().all().all(), agent
        evals = runs[runs["eval_return"].notna()]
        assert len(evals) and (evals["deployed_return"] == evals["eval_return"]).all()  # PPMP still in standby
    assert frame.loc[frame["agent"] == "ppmp", "selector_collapsed"].notna().all()
    assert frame.loc[frame["agent"] == "ddpg", "selector_collapsed"].isna().all()  # no Selector
    summary = (recorded["out"] / "summary.md").read_text()
    assert "## The actor's health" in summary and (recorded["out"] / "health.png").is_file()
    rows = pd.read_csv(recorded["out"] / "health.csv")
    assert set(rows["agent"]) == {"ppmp", "ddpg"} and (rows["runs"] == 2).all()


def test_the_actors_health_keeps_one_agents_teachers_apart():
    """The oracle's and the partial oracle's runs of one agent are two rows of the health table, not one."""
    runs = pd.DataFrame({
        "env": "LunarLanderContinuous-v3", "agent": "ppmp", "variant": "default", "error_rate": 0.0,
        "teacher": ["oracle", "oracle", "partial", "partial"], "final_saturated": [1.0, 0.9, 0.0, 0.1],
        "saturated_episodes": [0.9, 0.8, 0.1, 0.2], "collapsed_episodes": 0.0,
        "final_eval_return": [10.0, 20.0, 200.0, 210.0], "final_deployed_return": [150.0, 160.0, 220.0, 230.0],
        "final_train_return": [180.0, 190.0, 240.0, 250.0]})
    table = health.health_table(runs, reps=50)
    assert list(table["teacher"]) == ["oracle", "partial"] and list(table["runs"]) == [2, 2]
    assert list(table["saturated_runs"]) == [2, 0]
    assert table["final_eval_return_iqm"].tolist() == pytest.approx([15.0, 205.0])
    assert list(health.health_markdown(table)["teacher"]) == ["oracle", "partial"]
