"""Aggregate over envs: rliable's statistics (golden, by hand), the R_random / R_oracle table, and the
report's aggregate section on real runs in a SQLite MLflow store."""

from __future__ import annotations

import json
import subprocess
import sys

import matplotlib.colors as mc
import numpy as np
import pandas as pd
import pytest

from reports import metrics
from reports import normalization as norm
from reports.style import agent_color
from tests.conftest import TINY
from tests.tiny_grid import Budget, Cell, build_grid

# -- golden: rliable's definitions, computed by hand -----------------------------------------------------
#
# Two tasks, two runs each: A = [0, 1], B = [2, 4]. A resample of a two-run task is (x, x), (x, y) or
# (y, y) with probability 1/4, 1/2, 1/4 (as multisets). Every A score is below every B score.

A, B = np.array([0.0, 1.0]), np.array([2.0, 4.0])
REPS = 4000


def test_golden_point_estimates_follow_rliables_definitions():
    est = metrics.aggregate_intervals([A, B], reps=10, rng=np.random.default_rng(0))
    # IQM: pooled [0, 1, 2, 4], trim 25% (one run) off each end: mean(1, 2) = 1.5.
    assert est["IQM"].value == pytest.approx(1.5)
    # mean and median over tasks of the task means 0.5 and 3: both 1.75.
    assert est["mean"].value == pytest.approx(1.75) and est["median"].value == pytest.approx(1.75)
    # optimality gap: 1 - mean(min(score, 1)) = 1 - (0 + 1 + 1 + 1) / 4.
    assert est["optimality gap"].value == pytest.approx(0.25)
    assert est["IQM"].n == 4
    # Three tasks, unequal runs: A, B and C = [10]. Task means 0.5, 3, 10: median 3 (the pooled median
    # would be 2), mean 13.5 / 3 = 4.5 (the pooled mean would be 17 / 5 = 3.4). IQM: pooled
    # [0, 1, 2, 4, 10], int(0.25 * 5) = 1 cut per end: mean(1, 2, 4) = 7/3. Gap: 1 - 4/5.
    three = metrics.aggregate_intervals([A, B, np.array([10.0])], reps=10)
    assert three["median"].value == pytest.approx(3.0)
    assert three["mean"].value == pytest.approx(4.5)
    assert three["IQM"].value == pytest.approx(7 / 3)
    assert three["optimality gap"].value == pytest.approx(0.2)
    # rliable's (N runs, M tasks) matrix gives the same as the list of tasks.
    matrix = metrics.aggregate_intervals(np.column_stack([A, B]), reps=200, rng=np.random.default_rng(5))
    listed = metrics.aggregate_intervals([A, B], reps=200, rng=np.random.default_rng(5))
    assert matrix == listed


def test_golden_stratified_bootstrap_percentile_intervals():
    est = metrics.aggregate_intervals([A, B], reps=REPS, rng=np.random.default_rng(3))
    # IQM of a resample = (max of A's two + min of B's two) / 2. max A is 0 w.p. 1/4, 1 w.p. 3/4;
    # min B is 2 w.p. 3/4, 4 w.p. 1/4. So IQM = 1 (3/16), 1.5 (9/16), 2 (1/16), 2.5 (3/16):
    # the 2.5% quantile is 1 and the 97.5% one 2.5. (Resampling the pooled runs instead of within
    # tasks can draw [0, 0, 0, 1], IQM 0, far more often than 2.5% of the time.)
    assert (est["IQM"].low, est["IQM"].high) == (pytest.approx(1.0), pytest.approx(2.5))
    # Mean = (mean A + mean B) / 2 with mean A in {0, .5, 1} and mean B in {2, 3, 4}: ends 1 and 2.5,
    # each with probability 1/16 > 2.5%.
    assert (est["mean"].low, est["mean"].high) == (pytest.approx(1.0), pytest.approx(2.5))
    # Gap = 1 - (a1 + a2 + 2) / 4 (B's runs are all >= 1): 0.5, 0.25, 0 w.p. 1/4, 1/2, 1/4.
    assert (est["optimality gap"].low, est["optimality gap"].high) == (pytest.approx(0.0), pytest.approx(0.5))
    # A 70% interval: the 15% quantile is still 1 (3/16 = 18.75% of the mass), the 85% one 2.5
    # (only 81.25% lies below it): the interval is read off the replicates' percentiles.
    narrow = metrics.aggregate_intervals([A, B], {"IQM": metrics.aggregate_iqm}, reps=REPS, confidence=0.7,
                                   rng=np.random.default_rng(4))["IQM"]
    assert (narrow.low, narrow.high) == (pytest.approx(1.0), pytest.approx(2.5))
    # A 30% interval: 35% and 65% quantiles both inside the 1.5 atom (18.75% .. 75%).
    mid = metrics.aggregate_intervals([A, B], {"IQM": metrics.aggregate_iqm}, reps=REPS, confidence=0.3,
                                rng=np.random.default_rng(4))["IQM"]
    assert (mid.low, mid.high) == (pytest.approx(1.5), pytest.approx(1.5))


def test_golden_performance_profile():
    taus = np.array([-1.0, 0.0, 1.0, 1.5, 3.0, 4.0])
    prof = metrics.performance_profile([A, B], taus, reps=REPS, rng=np.random.default_rng(6))
    # Fraction of the 4 runs strictly above tau: all; 3 (0 is not above 0); 2; 2; 1 (the 4); none.
    assert prof.fraction.tolist() == pytest.approx([1.0, 0.75, 0.5, 0.5, 0.25, 0.0])
    # Bands: at tau = 0 the count above is 2 + (ones among A's two): 2, 3 or 4 runs -> [0.5, 1];
    # at tau = 1 and 1.5 exactly B's two are above in every resample -> [0.5, 0.5];
    # at tau = 3, B's 4s: 0, 1 or 2 -> [0, 0.5]; below every run and above every run: no spread.
    assert prof.low.tolist() == pytest.approx([1.0, 0.5, 0.5, 0.5, 0.0, 0.0])
    assert prof.high.tolist() == pytest.approx([1.0, 1.0, 0.5, 0.5, 0.5, 0.0])
    assert prof.n == 4


def test_normalised_score_puts_random_at_0_and_the_oracle_at_1():
    assert metrics.normalized_score([-1200.0, -150.0, -675.0], -1200.0, -150.0).tolist() == pytest.approx([0, 1, 0.5])
    with pytest.raises(ValueError, match="above R_random"):
        metrics.normalized_score(1.0, 5.0, 5.0)


# -- the R_random / R_oracle table ---------------------------------------------------------------------

def test_committed_table_has_the_three_envs_and_the_code_reproduces_it():
    from harness.envs import PAPER_ENVS

    table = norm.read_table()
    assert set(table) == {(env, None) for env in PAPER_ENVS}
    for (env, _), ref in table.items():
        assert ref.episodes == norm.EPISODES == len(ref.random_returns) == len(ref.oracle_returns)
        assert ref.random == pytest.approx(np.mean(ref.random_returns))
        assert ref.oracle > ref.random and ref.source == "table"
        # Episode i depends on i only, so measuring 2 episodes gives the table's first 2.
        assert norm.random_returns(env, 2).tolist() == pytest.approx(ref.random_returns[:2], rel=1e-9)
        assert norm.oracle_returns(env, 2).tolist() == pytest.approx(ref.oracle_returns[:2], rel=1e-9)


def test_the_script_regenerates_a_table_and_refuses_an_env_without_an_oracle(tmp_path):
    out = tmp_path / "t.json"
    cmd = [sys.executable, "-m", "reports.normalization", "--episodes", "3", "--max-episode-steps", "40",
           "--envs", "Pendulum-v1", "LunarLanderContinuous-v3", "--out", str(out)]
    res = subprocess.run(cmd, capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    table = norm.read_table(out)
    assert set(table) == {("Pendulum-v1", 40), ("LunarLanderContinuous-v3", 40)}
    pend = table[("Pendulum-v1", 40)]
    assert pend.random_returns == pytest.approx(norm.random_returns("Pendulum-v1", 3, 40).tolist())
    assert pend.oracle == pytest.approx(np.mean(norm.oracle_returns("Pendulum-v1", 3, 40)))
    assert json.loads(out.read_text())["how"] == norm.HOW
    bad = subprocess.run([*cmd[:3], "--envs", "MountainCar-v0", "--out", str(tmp_path / "b.json")],
                         capture_output=True, text=True)
    assert bad.returncode == 2 and bad.stderr.strip().count("\n") == 0 and "MountainCar-v0" in bad.stderr
    assert not (tmp_path / "b.json").exists()


def test_references_read_the_table_and_measure_and_cache_other_caps(tmp_path):
    refs, missing = norm.references([("Pendulum-v1", None), ("Pendulum-v1", 25), ("MountainCarContinuous-v0", 25)],
                                 cache_dir=tmp_path, episodes=norm.EPISODES)
    assert refs[("Pendulum-v1", None)].source == "table"
    capped = refs[("Pendulum-v1", 25)]
    assert capped.source == "measured" and capped.max_episode_steps == 25 and capped.episodes == norm.EPISODES
    # 25 steps of MountainCar: the expert pays for its pushes and never reaches the flag, so it is no
    # better than random actions and the env gets no normalised score, with the reason.
    assert ("MountainCarContinuous-v0", 25) not in refs
    assert "not above the random policy" in missing["MountainCarContinuous-v0"]
    assert set(norm.read_table(tmp_path / "normalization.json")) == {("Pendulum-v1", 25)}
    again, _ = norm.references([("Pendulum-v1", 25)], cache_dir=tmp_path, table=tmp_path / "none.json")
    assert again[("Pendulum-v1", 25)] == capped


# -- the report ------------------------------------------------------------------------------------------

EPISODES = 4
AGENTS = ("ppmp", "ddpg")
ENVS = ("Pendulum-v1", "LunarLanderContinuous-v3")


def _cells(envs, seeds=(0, 1)) -> list[Cell]:
    return [Cell(env, agent, seed, 0.0, "oracle" if agent != "ddpg" else "none")
            for env in envs for agent in AGENTS for seed in seeds]


BUDGET = Budget(episodes=EPISODES, max_episode_steps=30, eval_every=2, agent_overrides=dict(TINY))


@pytest.fixture(scope="module")
def stores(tmp_path_factory, new_store) -> dict:
    """A real grid: PPMP and DDPG x 2 seeds on Pendulum and LunarLander, episodes cut at 30 steps."""
    root = tmp_path_factory.mktemp("aggregate")
    uri = new_store(root / "mlflow.db")
    build_grid(uri, "two", _cells(ENVS), BUDGET, jobs=2)
    return {"uri": uri, "root": root}


def _report(uri, experiment, out):
    from reports.report import ReportConfig, build_report

    cfg = ReportConfig(experiments=(experiment,), out=out, tracking_uri=uri, reps=300, curve_reps=50,
                       formats=("png",), log_to_mlflow=False, authors=False, teacher_episodes=2)
    return build_report(cfg)


def test_report_over_two_envs_adds_the_aggregate_figures_tables_and_section(stores, tmp_path):
    out = tmp_path / "out"
    result = _report(stores["uri"], "two", out)
    for stem in ("aggregate_intervals", "performance_profile", "aggregate_poi"):
        assert (out / f"{stem}.png").stat().st_size > 5000 and stem not in result.skipped

    refs = json.loads((out / "normalization.json").read_text())
    assert {(r["env"], r["max_episode_steps"]) for r in refs["references"]} == {(e, 30) for e in ENVS}
    assert all(r["episodes"] == norm.EPISODES and r["source"] == "measured" for r in refs["references"])
    ref = {r["env"]: r for r in refs["references"]}

    # Scores: each run's final greedy return from runs.csv, normalised with its env's references.
    runs = pd.read_csv(out / "runs.csv").set_index("run_id")
    scores = pd.read_csv(out / "normalized_scores.csv")
    assert len(scores) == len(runs) == len(ENVS) * len(AGENTS) * 2
    for _, r in scores.iterrows():
        assert r["return"] == pytest.approx(runs.loc[r["run_id"], "final_eval_return"])
        lo, hi = ref[r["env"]]["random"], ref[r["env"]]["oracle"]
        assert r["score"] == pytest.approx((r["return"] - lo) / (hi - lo))

    # Aggregates per agent, recomputed here from the scores by rliable's definitions.
    table = pd.read_csv(out / "aggregate.csv")
    for agent in AGENTS:
        mine = scores[scores["agent"] == agent]
        got = table[table["agent"] == agent].set_index("metric")
        sorted_scores = np.sort(mine["score"].to_numpy())  # 4 runs: one cut per end
        assert got.loc["IQM", "value"] == pytest.approx(sorted_scores[1:-1].mean())
        per_env = mine.groupby("env")["score"].mean()
        assert got.loc["mean", "value"] == pytest.approx(per_env.mean())
        assert got.loc["median", "value"] == pytest.approx(per_env.median())
        assert got.loc["optimality gap", "value"] == pytest.approx(np.mean(1 - np.minimum(mine["score"], 1)))
        assert (got["ci_low"] <= got["value"] + 1e-12).all() and (got["value"] <= got["ci_high"] + 1e-12).all()
        assert (got["runs"] == 4).all() and (got["envs"] == 2).all()

    # P(PPMP > DDPG): per env the share of pairs PPMP wins (ties half), averaged over the two envs.
    poi = pd.read_csv(out / "aggregate_poi.csv")
    assert poi["baseline"].tolist() == ["ddpg"]
    shares = []
    for env in ENVS:
        x = scores[(scores["env"] == env) & (scores["agent"] == "ppmp")]["score"].to_numpy()
        y = scores[(scores["env"] == env) & (scores["agent"] == "ddpg")]["score"].to_numpy()
        shares.append(np.mean([(a > b) + 0.5 * (a == b) for a in x for b in y]))
    assert poi["poi"].iloc[0] == pytest.approx(np.mean(shares))
    assert poi["ci_low"].iloc[0] <= poi["poi"].iloc[0] <= poi["ci_high"].iloc[0]

    summary = (out / "summary.md").read_text()
    assert "## Aggregate over envs" in summary
    assert "| PPMP | 4 |" in summary and "| DDPG | 4 |" in summary
    assert "P(PPMP > baseline) over the 2 envs" in summary and "measured at the runs' cap" in summary


def test_aggregate_figures_keep_each_agents_colour(stores, tmp_path):
    from reports import aggregate as AG
    from reports.data import load_frame
    from reports.figures import aggregate_intervals_figure, performance_profile_figure, poi_figure

    frame = load_frame(stores["uri"], "two").frame
    agg = AG.build(metrics.run_summaries(frame), frame, list(ENVS), reps=100, cache_dir=tmp_path)
    fig = aggregate_intervals_figure(agg)
    for ax in fig.axes:
        bars = [mc.to_hex(p.get_facecolor()[:3]) for p in ax.patches]
        assert bars == [agent_color(a) for a in AGENTS]  # top to bottom: the legend order
    lines = {mc.to_hex(line.get_color()) for line in performance_profile_figure(agg).axes[0].lines
             if line.get_linestyle() == "-"}
    assert lines == {agent_color(a) for a in AGENTS}
    poi_bars = [mc.to_hex(p.get_facecolor()[:3]) for p in poi_figure(agg).axes[0].patches]
    assert poi_bars == [agent_color("ddpg")]


def test_one_env_adds_nothing_and_an_env_without_a_score_is_named(stores, tmp_path):
    import sqlite3

    from mlflow.tracking import MlflowClient

    from reports.figures import Skipped, aggregate_intervals_figure

    # A copy of the store (SQLite's backup: the store is in WAL mode) without the LunarLander runs.
    with sqlite3.connect(stores["root"] / "mlflow.db") as src, sqlite3.connect(tmp_path / "mlflow.db") as dst:
        src.backup(dst)
    uri = f"sqlite:///{tmp_path / 'mlflow.db'}"
    client = MlflowClient(uri)
    exp = client.get_experiment_by_name("two")
    for run in client.search_runs([exp.experiment_id], "tags.env = 'LunarLanderContinuous-v3'"):
        client.delete_run(run.info.run_id)
    out = tmp_path / "one"
    _report(uri, "two", out)
    assert "Aggregate over envs" not in (out / "summary.md").read_text()
    for name in ("aggregate_intervals.png", "performance_profile.png", "aggregate_poi.png", "normalization.json",
                 "aggregate.csv"):
        assert not (out / name).exists(), name

    # Pendulum and MountainCar cut at 30 steps: MountainCar's expert is no better than random there.
    from reports import aggregate as AG
    from reports.data import load_frame
    from reports.summary import aggregate_section

    build_grid(uri, "two", _cells(("MountainCarContinuous-v0",), seeds=(0,)), BUDGET, jobs=2)
    frame = load_frame(uri, "two").frame
    agg = AG.build(metrics.run_summaries(frame), frame, ["Pendulum-v1", "MountainCarContinuous-v0"], reps=50,
                   cache_dir=tmp_path / "cache")
    assert agg is not None and agg.table.empty and agg.envs == ["Pendulum-v1"]
    section = "\n".join(aggregate_section(agg))
    assert "MountainCarContinuous-v0: no normalised score" in section
    assert "No aggregate over envs: only 1 env(s) with a normalised score (Pendulum-v1)" in section
    with pytest.raises(Skipped, match="no agent has runs on every env"):
        aggregate_intervals_figure(agg)
