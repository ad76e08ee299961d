"""Reports: a tiny real grid in a SQLite MLflow store -> frame -> statistics -> figures and tables."""

from __future__ import annotations

import itertools
import re
import sqlite3
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from mlflow.tracking import MlflowClient

from harness.provenance import GIT_COMMIT, GIT_DIRTY, current_commit
from reports import metrics
from reports.data import ReportDataError, load_frame, load_human
from reports.style import AGENT_COLORS, SPARE_COLORS, agent_color
from tests.conftest import TINY, run_cli
from tests.tiny_grid import Budget, Cell, build_grid, rerun_cell, tiny_cells

EXPERIMENT = "grid"
EPISODES = 4
FIGURE_STEMS = ["sample_efficiency", "robustness_curves", "robustness_final", "feedback_efficiency",
                "partial_oracle"]


@pytest.fixture(scope="session")
def grid(tmp_path_factory, new_store) -> dict:
    """A tiny real grid: every agent at two seeds, two error rates, and PPMP on LunarLander with the
    partial and the full oracle; run by the grid orchestrator (one grid file per env)."""
    root = tmp_path_factory.mktemp("reports")
    uri = new_store(root / "mlflow.db")
    cells = tiny_cells(seeds=(0, 1), error_rates=(0.0, 0.2))
    parents, children = build_grid(uri, EXPERIMENT, cells, Budget(episodes=EPISODES, agent_overrides=dict(TINY)))
    return {"uri": uri, "root": root, "parents": parents, "children": children, "cells": cells}


def copy_store(grid: dict, dest: Path) -> str:
    """The grid's store as a separate file (tests that add runs must not change the shared one).

    SQLite's backup, not a file copy: the store is in WAL mode and this process still holds it
    open, so recent writes may be in ``mlflow.db-wal`` rather than in ``mlflow.db``."""
    with sqlite3.connect(grid["root"] / "mlflow.db") as src, sqlite3.connect(dest / "mlflow.db") as dst:
        src.backup(dst)
    return f"sqlite:///{dest / 'mlflow.db'}"


# -- the frame ---------------------------------------------------------------------------------------

def test_frame_has_one_row_per_run_and_episode_and_matches_each_runs_csv(grid, tmp_path):
    loaded = load_frame(grid["uri"], EXPERIMENT, cache_dir=tmp_path)
    frame = loaded.frame
    assert set(frame["run_id"]) == set(grid["children"])  # the parent run is not a training run
    assert len(frame) == len(grid["children"]) * EPISODES
    assert not frame.duplicated(["run_id", "episode"]).any()
    for _, run in frame.groupby("run_id"):
        assert run["episode"].tolist() == list(range(1, EPISODES + 1))
        assert run["eval_return"].notna().tolist() == [False, True, False, True]  # eval_every = 2
        assert run["train_return"].notna().all() and run["env_steps"].is_monotonic_increasing
    cells = {(c.agent, c.env_id, c.error_rate, c.seed, c.teacher) for c in grid["cells"]}
    seen = set(frame[["agent", "env", "error_rate", "seed", "teacher"]].drop_duplicates().itertuples(index=False,
                                                                                                      name=None))
    assert seen == cells
    # Independent path to the same numbers: each run's per-episode CSV artifact.
    client = MlflowClient(grid["uri"])
    for run_id in grid["children"][:3] + grid["children"][-2:]:
        path = client.download_artifacts(run_id, "episodes.csv", str(tmp_path))
        csv = pd.read_csv(path)
        mine = frame[frame["run_id"] == run_id].reset_index(drop=True)
        np.testing.assert_allclose(mine["train_return"], csv["train_return"], rtol=1e-6)
        np.testing.assert_allclose(mine["eval_return"], csv["eval_return"], rtol=1e-6)
        assert mine["feedback_cumulative"].tolist() == csv["feedback_cumulative"].tolist()
        assert mine["env_steps"].tolist() == csv["env_steps"].tolist()


def test_cache_is_keyed_by_the_run_set_and_runs_that_did_not_finish_are_left_out(tmp_path, new_store):
    from harness.tracking import MlflowTracker

    uri = new_store(tmp_path / "mlflow.db")
    budget = Budget(episodes=3, agent_overrides=dict(TINY))
    cache = tmp_path / "cache"
    build_grid(uri, "c", [Cell("Pendulum-v1", "ddpg", 0, teacher="none")], budget)
    first = load_frame(uri, "c", cache_dir=cache)
    again = load_frame(uri, "c", cache_dir=cache)
    assert not first.from_cache and again.from_cache
    pd.testing.assert_frame_equal(first.frame, again.frame)

    # A second grid: one new cell; the first cell again (newer, from outside a grid: a grid skips it);
    # one failed and one running run.
    tracker = MlflowTracker(uri, "c")
    _, (new_id,) = build_grid(uri, "c", [Cell("Pendulum-v1", "ddpg", 1, teacher="none")], budget)
    rerun_id = rerun_cell(uri, "c", Cell("Pendulum-v1", "ddpg", 0, teacher="none"), budget)
    with pytest.raises(RuntimeError):
        with tracker.run("broken", tags={"agent": "ddpg", "env": "Pendulum-v1", "seed": "5"}) as run:
            run.log_metrics({"train/return": -1.0}, step=1)
            raise RuntimeError("cell failed")
    tracker.start_run("in flight", tags={"agent": "ddpg", "env": "Pendulum-v1", "seed": "6"})
    third = load_frame(uri, "c", cache_dir=cache)
    assert not third.from_cache  # the run set changed, so did the key
    assert set(third.frame["run_id"]) == {new_id, rerun_id}
    assert third.selection.skipped == {"status FAILED": 1, "status RUNNING": 1,
                                       "superseded by a newer run of the same cell": 1}
    assert len(list(cache.glob("c-*.parquet"))) == 1  # the stale cache file was replaced

    # A damaged cache file is rebuilt, not trusted.
    next(cache.glob("c-*.parquet")).write_bytes(b"not parquet")
    fourth = load_frame(uri, "c", cache_dir=cache)
    assert not fourth.from_cache
    pd.testing.assert_frame_equal(fourth.frame, third.frame)


def test_a_run_with_a_missing_episode_is_dropped_and_said_why(tmp_path, new_store):
    from harness.tracking import MlflowTracker

    uri = new_store(tmp_path / "mlflow.db")
    tracker = MlflowTracker(uri, "gaps")
    with tracker.run("gappy", tags={"agent": "ddpg", "env": "Pendulum-v1", "seed": "0"}) as run:
        run.log_params({"episodes": 4})
        for step in (1, 2, 4):
            run.log_metrics({"train/return": -float(step), "env/steps": 10.0 * step}, step=step)
    loaded = load_frame(uri, "gaps")
    assert loaded.frame.empty
    assert list(loaded.dropped.values()) == ["1 of 4 episodes have no train/return (first missing: 3)"]


def test_study_and_trial_runs_are_not_training_runs_whether_tagged_ppmp_kind_or_the_old_kind(tmp_path, new_store):
    """Studies tagged their runs ``kind`` before ``ppmp.kind``: a store made then must read the same."""
    from harness import names
    from harness.tracking import MlflowTracker

    uri = new_store(tmp_path / "mlflow.db")
    tracker = MlflowTracker(uri, "study")
    run_tags = {"agent": "ppmp", "env": "Pendulum-v1", "seed": "0"}
    ids = {}
    # A trial run with the run tags (as a hand-made or older store might have), tagged the old and the new way,
    # and seed runs (training runs) tagged either way.
    for name, kind_tags in (("old trial", {"kind": "trial"}), ("new trial", {names.KIND: names.KIND_TRIAL}),
                            ("old study", {"kind": "study"}), ("old seed", {"kind": "seed"}),
                            ("new seed", {names.KIND: names.KIND_SEED})):
        seed = str(len(ids))
        with tracker.run(name, tags={**run_tags, "seed": seed, **kind_tags}) as run:
            run.log_params({"episodes": 1})
            run.log_metrics({"train/return": -1.0, "env/steps": 10.0}, step=1)
        ids[name] = run.run_id
    loaded = load_frame(uri, "study", cache_dir=tmp_path)
    assert set(loaded.frame["run_id"]) == {ids["old seed"], ids["new seed"]}
    assert names.run_kind({"kind": "trial"}) == names.run_kind({names.KIND: "trial"}) == "trial"
    assert names.run_kind({names.KIND: "report", "kind": "trial"}) == "report"  # the new tag wins
    assert names.run_kind(run_tags) == ""


def test_unknown_experiment_is_a_one_line_error(grid):
    with pytest.raises(ReportDataError, match=r"experiment 'nope' does not exist .*experiments there: .*grid"):
        load_frame(grid["uri"], "nope")


# -- statistics: hand computations -------------------------------------------------------------------

def test_iqm_is_the_mean_of_the_middle_half():
    assert metrics.iqm([100, 1, 2, 3, 4, 5, 6, -50]) == pytest.approx((2 + 3 + 4 + 5) / 4)
    assert metrics.iqm([4, 1, 3, 2]) == pytest.approx(2.5)  # drops 1 and 4
    assert metrics.iqm([1, 2, 9]) == pytest.approx(4.0)  # 3 runs: 25% of 3 rounds down to 0 cut


def test_bootstrap_ci_equals_the_exact_resampling_distribution():
    # Two seeds: a resample of [0, 1] has mean 0, 0.5 or 1 with probability 1/4, 1/2, 1/4,
    # so the 2.5% and 97.5% quantiles are 0 and 1.
    est = metrics.interval(np.array([0.0, 1.0]), reps=4000, rng=np.random.default_rng(1))
    assert (est.value, est.low, est.high, est.n) == (0.5, 0.0, 1.0, 2)
    # Stratified: strata [0, 1] and [10]; every resample keeps one run of the second stratum, so the
    # pooled IQM (= mean of 3) is (a + b + 10) / 3 with a, b drawn from {0, 1}: 10/3, 11/3 or 12/3.
    est = metrics.interval([np.array([0.0, 1.0]), np.array([10.0])], reps=4000, rng=np.random.default_rng(2))
    assert est.value == pytest.approx(11 / 3)
    assert (est.low, est.high) == (pytest.approx(10 / 3), pytest.approx(4.0))


def test_stratified_resampling_never_moves_runs_between_strata():
    a, b = np.zeros(3), np.full(3, 10.0)
    stratified = metrics.interval([a, b], reps=2000, rng=np.random.default_rng(0))
    pooled = metrics.interval(np.concatenate([a, b]), reps=2000, rng=np.random.default_rng(0))
    assert (stratified.low, stratified.value, stratified.high) == (5.0, 5.0, 5.0)  # always 3 zeros, 3 tens
    assert pooled.width > 5.0


def test_ci_shrinks_as_seeds_grow():
    rng = np.random.default_rng(42)
    widths = [metrics.interval(rng.normal(0.0, 1.0, size=n), reps=4000, rng=np.random.default_rng(0)).width
              for n in (4, 16, 64, 256)]
    assert widths == sorted(widths, reverse=True)
    assert widths[-1] < widths[0] / 4  # about 1/sqrt(n)


def test_probability_of_improvement_counts_pairs_with_ties_as_half():
    x, y = np.array([1.0, 2.0, 3.0]), np.array([2.0, 2.0, 0.0])
    # 1 beats only 0; 2 ties twice and beats 0; 3 beats all: (1 + 2 + 3) / 9
    assert metrics.probability_of_improvement(x, y) == pytest.approx(6 / 9)
    # Over two tasks: the mean of the per-task probabilities (second task: a tie, 1/2).
    assert metrics.probability_of_improvement([x, np.array([5.0])], [y, np.array([5.0])]) == pytest.approx(7 / 12)
    est = metrics.poi_interval(x, y, reps=2000, rng=np.random.default_rng(0))
    assert est.value == pytest.approx(6 / 9) and 0.0 <= est.low < est.value < est.high <= 1.0
    separated = metrics.poi_interval(np.array([10.0, 11.0]), np.array([0.0, 1.0, 2.0]), reps=500)
    assert (separated.value, separated.low, separated.high) == (1.0, 1.0, 1.0)
    with pytest.raises(ValueError, match="tasks"):
        metrics.probability_of_improvement([x, x], [y])


def test_run_summary_on_a_hand_made_run():
    episodes = np.arange(1, 21)
    run = pd.DataFrame({
        "episode": episodes,
        "train_return": -200.0 + 10 * episodes,
        "eval_return": np.where(episodes % 5 == 0, -200.0 + 10 * episodes, np.nan),  # evals at 5, 10, 15, 20
        "feedback_cumulative": 3 * episodes,
        "env_steps": 100 * episodes,
    })
    s = metrics.summarize_run(run, threshold=-80.0)
    # Trapezoid over (5,-150) (10,-100) (15,-50) (20,0): mean height -75.
    assert s["eval_auc"] == pytest.approx(-75.0)
    assert s["final_eval_return"] == pytest.approx(0.0)  # last 10% = episodes 19, 20: only the eval at 20
    assert s["final_train_return"] == pytest.approx(np.mean([-10.0, 0.0]))
    assert (s["episodes_to_threshold"], s["env_steps_to_threshold"], s["feedback_to_threshold"]) == (15, 1500, 45)
    assert s["reached"] and s["threshold_signal"] == "eval"
    never = metrics.summarize_run(run, threshold=50.0)
    assert not never["reached"]
    assert (never["episodes_to_threshold"], never["feedback_to_threshold"]) == (20, 60)  # the whole budget
    assert metrics.trailing_mean(np.array([1.0, 2.0, 3.0, 4.0, 5.0, 6.0]), 5).tolist() == [1, 1.5, 2, 2.5, 3, 4]


def test_learning_curve_is_the_pointwise_iqm_of_the_runs():
    frame = pd.DataFrame([{"run_id": r, "episode": e, "v": base + e}
                          for r, base in zip("abcd", (0.0, 1.0, 2.0, 100.0), strict=True) for e in (1, 2, 3)])
    cur = metrics.curve(frame, "v", reps=300)
    assert cur["episode"].tolist() == [1, 2, 3]
    assert cur["iqm"].tolist() == pytest.approx([1.5 + e for e in (1, 2, 3)])  # the 100-run is trimmed away
    assert (cur["ci_low"] <= cur["iqm"]).all() and (cur["iqm"] <= cur["ci_high"]).all()


def test_every_agent_has_one_colour_and_unknown_agents_a_stable_spare_one():
    from agents.registry import BUILT_IN, REGISTRY

    # every built-in agent has a fixed colour of its own (plugins a test registered take spare ones)
    known = sorted(name for name, entry in REGISTRY.items() if entry.source == BUILT_IN)
    assert set(known) <= set(AGENT_COLORS)
    assert len({agent_color(a) for a in [*known, "teacher", "oracle"]}) == len(known) + 2
    assert agent_color("my-agent") == agent_color("my-agent") in SPARE_COLORS
    assert not set(SPARE_COLORS) & set(AGENT_COLORS.values())


# -- ppmp report -------------------------------------------------------------------------------------

@pytest.mark.parametrize("agent", ["pmp", "ppmp", "my-new-agent"])
def test_the_study_figure_boxes_are_the_agents_colour_from_style(agent):
    import matplotlib.colors as mc

    from reports.sensitivity import sensitivity_figure

    rows = [{"number": i, "seed": s, "state": "COMPLETE", "n_q": q, "n_p": p, "return": -900.0 + 3 * q + 5 * p + s}
            for i, (q, p) in enumerate(itertools.product((0, 20), (0, 20))) for s in (0, 1)]
    fig = sensitivity_figure(pd.DataFrame(rows), ["n_q", "n_p"], agent=agent, env="Pendulum-v1",
                             budget_steps=400, n_trials=4)
    boxes = {mc.to_hex(patch.get_facecolor()[:3]) for ax in fig.axes[:2] for patch in ax.patches}
    assert boxes == {agent_color(agent)}


def report_in_process(capsys, *args: str) -> tuple[int, str]:
    """``ppmp report`` through the CLI's main() in this process (no interpreter start-up per call)."""
    from ppmp.cli import main

    status = main(["report", *args])
    return status, capsys.readouterr().err


def test_report_writes_every_expected_file_and_logs_them_on_a_report_run(grid, tmp_path, capsys):
    out = tmp_path / "figures"
    res = run_cli("report", "--experiment", EXPERIMENT, "--tracking-uri", grid["uri"], "--out", str(out),
                  "--reps", "500")
    assert res.returncode == 0, res.stderr
    for stem, ext in itertools.product(FIGURE_STEMS, ("png", "pdf")):
        path = out / f"{stem}.{ext}"
        assert path.is_file() and path.stat().st_size > 5000, path
        assert path.read_bytes()[:4] == (b"\x89PNG" if ext == "png" else b"%PDF")
    for name in ("summary.md", "summary.csv", "probability_of_improvement.csv", "runs.csv"):
        assert (out / name).stat().st_size > 0, name
    assert not (out / "sensitivity.png").exists() and not (out / "human.png").exists()
    summary = (out / "summary.md").read_text()
    for label in ("PPMP", "PMP", "D-COACH", "DDPG", "DDPG (authors' settings)"):
        assert f"| {label} |" in summary
    assert "Figure *human* skipped" in summary and "`ppmp study` draws it" in summary
    table = pd.read_csv(out / "summary.csv")
    cells = table[table["metric"] == "final_eval_return"]
    assert len(cells) == len({(c.env_id, c.teacher, c.error_rate, c.agent) for c in grid["cells"]})
    assert (cells["ci_low"] <= cells["iqm"]).all() and (cells["iqm"] <= cells["ci_high"]).all()
    assert (cells["n"] == 2).all()
    poi = pd.read_csv(out / "probability_of_improvement.csv")
    assert set(poi["baseline"]) == {"pmp", "dcoach", "ddpg", "ddpg-authors"}
    assert poi["poi"].between(0, 1).all()
    runs = pd.read_csv(out / "runs.csv")
    assert set(runs["run_id"]) == set(grid["children"])

    client = MlflowClient(grid["uri"])
    exp = client.get_experiment_by_name(EXPERIMENT)
    reports = client.search_runs([exp.experiment_id], "tags.`ppmp.kind` = 'report'")
    assert len(reports) == 1 and reports[0].info.status == "FINISHED"
    assert reports[0].data.tags[GIT_COMMIT] == current_commit()
    logged = {a.path for a in client.list_artifacts(reports[0].info.run_id, "figures")}
    assert {f"figures/{s}.png" for s in FIGURE_STEMS} <= logged

    status, err = report_in_process(capsys, "--experiment", EXPERIMENT, "--tracking-uri", grid["uri"],
                                    "--out", str(out), "--formats", "png", "--no-log")
    assert status == 0, err
    assert "read from cache" in err
    assert len(client.search_runs([exp.experiment_id], "tags.`ppmp.kind` = 'report'")) == 1


def test_summary_says_which_cells_come_from_which_commit_when_the_code_versions_mix(grid, tmp_path, capsys):
    uri = copy_store(grid, tmp_path)
    client = MlflowClient(uri)
    children = [client.get_run(rid) for rid in sorted(grid["children"])]
    for run in children:
        client.set_tag(run.info.run_id, GIT_DIRTY, "false")
    old = children[0]
    client.set_tag(old.info.run_id, GIT_COMMIT, "abcdef1234567890" * 2 + "abcdef12")
    out = tmp_path / "out"
    status, err = report_in_process(capsys, "--experiment", EXPERIMENT, "--tracking-uri", uri, "--out", str(out),
                                    "--formats", "png", "--reps", "200", "--no-log")
    assert status == 0, err
    summary = (out / "summary.md").read_text()
    assert "## Code versions" in summary and "from 2 code versions" in summary
    t = old.data.tags
    label = f"{t['agent']} {t['env']} err={t['error_rate']} seed={t['seed']}"
    assert f"| `abcdef123456` | 1 | 0 | {label} |" in summary
    assert f"| `{current_commit()[:12]}` | {len(children) - 1} | 0 | all the others |" in summary
    assert "uncommitted changes" not in summary


def test_human_figure_appears_when_sessions_exist(grid, tmp_path, capsys):
    from harness.config import RunConfig
    from harness.loop import Streams, train
    from harness.teachers import OracleTeacher, RateSchedule
    from harness.teachers.experts import pendulum_expert
    from harness.tracking import MlflowTracker

    uri = copy_store(grid, tmp_path)
    # Human sessions: a teacher named "human" (here the oracle stands in for the person) and a participant tag.
    human = MlflowTracker(uri, "human")
    for participant in ("p1", "p2"):
        cfg = RunConfig("Pendulum-v1", "ppmp", seed=0, episodes=3, eval_every=0, max_episode_steps=20,
                        checkpoint=False, agent_overrides=dict(TINY))
        person = OracleTeacher(pendulum_expert, 0.5, RateSchedule(0.5, 50, 40), 0.0, "vector",
                               Streams.from_seed(1).teacher, act_dim=1, name="human")
        with human.run(f"session {participant}", tags={"participant": participant, "phase": "recorded"}) as run:
            train(cfg.resolve(), run, teacher=person)
    # A replay of a session is not another session.
    replay = OracleTeacher(pendulum_expert, 0.5, RateSchedule(0.5, 50, 40), 0.0, "vector",
                           Streams.from_seed(1).teacher, act_dim=1, name="human")
    with human.run("replay p1", tags={"participant": "p1", "replay_of": run.run_id}) as run:
        train(cfg.resolve(), run, teacher=replay)
    sessions = load_human(uri)
    assert sessions["participant"].value_counts().to_dict() == {"p1": 3, "p2": 3}  # 3 episodes each

    out = tmp_path / "out"
    status, err = report_in_process(capsys, "--experiment", EXPERIMENT, "--tracking-uri", uri, "--out", str(out),
                                    "--formats", "png", "--no-log", "--reps", "300")
    assert status == 0, err
    assert (out / "human.png").stat().st_size > 5000
    assert not (out / "sensitivity.png").exists()  # the study's figure (reports/sensitivity.py), not the report's
    # Every figure is drawn but the cross-env PoI, which needs the reference agent on every env (it is not).
    skipped = set(re.findall(r"Figure \*(\w+)\* skipped", (out / "summary.md").read_text()))
    assert skipped == {"aggregate_poi"}


def test_unknown_or_empty_experiment_says_so_in_one_line(grid, tmp_path, capsys):
    from harness.tracking import MlflowTracker

    uri = copy_store(grid, tmp_path)
    out = str(tmp_path / "o")
    status, err = report_in_process(capsys, "--experiment", "nope", "--tracking-uri", uri, "--out", out)
    assert status == 2 and err.strip().count("\n") == 0
    assert "experiment 'nope' does not exist" in err and "grid" in err

    MlflowTracker(uri, "empty")
    status, err = report_in_process(capsys, "--experiment", "empty", "--tracking-uri", uri, "--out", out)
    assert status == 2 and err.strip().count("\n") == 0
    assert "experiment 'empty' has no finished training runs" in err

    MlflowTracker(uri, "busy").start_run("x", tags={"agent": "ppmp", "env": "Pendulum-v1", "seed": "0"})
    status, err = report_in_process(capsys, "--experiment", "busy", "--tracking-uri", uri, "--out", out)
    assert status == 2 and "(1 status RUNNING)" in err
    assert not (tmp_path / "o").exists()  # nothing written for no data


@pytest.mark.parametrize("args, message", [
    (["--threshold", "Pendulum-v1"], "--threshold expects ENV=RETURN"),
    (["--formats", "gif"], "--formats expects"),
    (["--tracking-uri", "sqlite:////nonexistent-dir/mlflow.db"], "does not exist"),
    (["--tracking-uri", "sqlite:////tmp/no-such-store-here.db"], "no tracking store at"),
])
def test_bad_arguments_are_one_line_errors(args, message, capsys):
    status, err = report_in_process(capsys, "--experiment", "x", *args)
    assert status == 2
    assert message in err and err.strip().count("\n") == 0


def test_out_that_is_a_file_is_a_one_line_error(grid, tmp_path, capsys):
    target = tmp_path / "taken"
    target.write_text("keep me")
    status, err = report_in_process(capsys, "--experiment", EXPERIMENT, "--tracking-uri", grid["uri"],
                                    "--out", str(target), "--no-log")
    assert status == 2 and "is a file" in err
    assert target.read_text() == "keep me"


def test_one_run_a_side_prints_no_interval_that_looks_like_evidence():
    """The bootstrap over one run resamples that run alone: P = 1.00 [1.00, 1.00] would read as certainty."""
    from reports.summary import ONE_RUN, poi_markdown

    poi = pd.DataFrame({"env": ["Pendulum-v1"] * 2, "teacher": ["oracle"] * 2, "error_rate": [0.0, 0.0],
                        "baseline": ["ddpg", "dcoach"], "poi": [1.0, 0.8], "ci_low": [1.0, 0.6],
                        "ci_high": [1.0, 1.0], "n_reference": [1, 5], "n_baseline": [1, 5]})
    cells = poi_markdown(poi, "ppmp")["P(PPMP > baseline)"].tolist()
    assert cells == [ONE_RUN, "0.80 [0.60, 1.00]"]
