"""The authors' logged runs on our figures, and the ablation's "effect of each detail" table.

Stores are real: grids run by the orchestrator (tests/tiny_grid.py), ablation variants trained
by ``harness.loop.train`` into a real MlflowTracker and tagged ``variant`` with MlflowClient.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from mlflow.tracking import MlflowClient

from reports.authors import LABEL, SUBSTITUTE_LABEL, TABLE, capped_envs, comparison, load_table
from reports.data import load_frame
from tests.tiny_grid import Budget, Cell, build_grid

SLICE = Path(__file__).parent / "data" / "oracledata_slice.csv.gz"
TINY8 = {"hidden": [8, 8], "batch_size": 8, "learning_starts": 8}


# -- the shipped table -------------------------------------------------------------------------------

def test_shipped_table_rederives_from_a_slice_of_the_authors_file():
    """tests/data holds the authors' rows of Pendulum-v0 PMP at 20% and DDPG, cut from oracledata.csv."""
    from studies.derive.authors_logs import derive, read_source

    raw = read_source(SLICE)
    # The transform's premise: their Reward is a 5-episode mean of integer returns.
    assert np.allclose(raw["Reward"] * 5, np.round(raw["Reward"] * 5))
    mine = derive(raw)
    shipped = load_table()
    shipped = shipped[(shipped["env"] == "Pendulum-v1") & (shipped["agent"].isin(["pmp", "ddpg-authors"]))
                      & ((shipped["agent"] == "ddpg-authors") | np.isclose(shipped["error_rate"], 0.2))]
    pd.testing.assert_frame_equal(mine.reset_index(drop=True), shipped.reset_index(drop=True), check_dtype=False)
    assert mine["episode"].min() == 2 and mine["episode"].max() == 199  # their i = 1..198, ours = i + 1
    assert (mine["episode"] == mine["episode_authors"] + 1).all()
    assert (mine["n_seeds"] == 10).all()
    assert (mine["return_ci_low"] <= mine["return_iqm"]).all() and (mine["return_iqm"] <= mine["return_ci_high"]).all()
    # One point by hand: the IQM over the seeds at their Episode 100 (10 seeds: trim 2 each side).
    pmp = raw[(raw["Algorithm"] == "PMP") & (raw["Episode"] == 100)]["Reward"].sort_values().to_numpy()
    row = mine[(mine["agent"] == "pmp") & (mine["episode"] == 101)].iloc[0]
    assert row["return_iqm"] == pytest.approx(pmp[2:8].mean(), abs=0.01)
    assert set(mine.loc[mine["agent"] == "pmp", "gain_mean"].notna()) == {True}
    assert mine.loc[mine["agent"] == "ddpg-authors", "feedback_mean"].eq(0).all()


def test_shipped_table_covers_what_the_authors_logged():
    table = load_table()
    cells = table.groupby(["env", "agent"])["error_rate"].apply(lambda e: sorted(set(e))).to_dict()
    for env in ("Pendulum-v1", "MountainCarContinuous-v0"):
        for agent in ("pmp", "dcoach"):
            assert cells[(env, agent)] == [0.0, 0.1, 0.2, 0.3]
        assert cells[(env, "ddpg-authors")] == [0.0]
    assert cells[("LunarLanderContinuous-v3", "ppmp")] == [0.0]
    assert table.groupby(["env", "agent", "error_rate"])["episode"].max().to_dict()[
        ("LunarLanderContinuous-v3", "ppmp", 0.0)] == 499
    assert TABLE.stat().st_size < 150_000


def test_a_damaged_authors_table_is_a_one_line_error(tmp_path):
    from reports.data import ReportDataError

    bad = tmp_path / "oracle_logs.csv.gz"
    bad.write_bytes(b"not gzip")
    with pytest.raises(ReportDataError, match=r"cannot read the authors' table .*--no-authors"):
        load_table(bad)
    with pytest.raises(ReportDataError, match="does-not-exist"):
        load_table(tmp_path / "does-not-exist.csv.gz")


def test_script_rejects_a_file_that_is_not_theirs_in_one_line(tmp_path, capsys):
    from studies.derive.authors_logs import main

    bad = tmp_path / "x.csv"
    bad.write_text(",a,b\n0,1,2\n")
    assert main([str(bad), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert err.strip().count("\n") == 0 and "missing columns Algorithm" in err
    assert main([str(tmp_path / "none.csv"), "--out", str(tmp_path / "o")]) == 2
    assert not (tmp_path / "o").exists()


# -- the overlay ----------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def full_length(tmp_path_factory, new_store) -> dict:
    """Full-length episodes (as the authors ran them): PMP at 0 and 10% and our DDPG on Pendulum, PMP at 0
    on MountainCar; one seed, three episodes."""
    root = tmp_path_factory.mktemp("authors")
    uri = new_store(root / "mlflow.db")
    pend = [Cell("Pendulum-v1", "pmp", 0, e) for e in (0.0, 0.1)] + [Cell("Pendulum-v1", "ddpg", 0, 0.0, "none")]
    build_grid(uri, "full", pend, Budget(episodes=3, max_episode_steps=None, eval_every=2,
                                         agent_overrides=dict(TINY8)))
    car = [Cell("MountainCarContinuous-v0", "pmp", 0, 0.0)]
    build_grid(uri, "full", car, Budget(episodes=3, max_episode_steps=None, eval_every=0,
                                        agent_overrides=dict(TINY8)))
    return {"uri": uri, "root": root}


def _figure_data(uri: str, experiment: str, authors: bool = True):
    from reports import metrics
    from reports.figures import FigureData

    frame = load_frame(uri, experiment).frame
    return FigureData(frame, metrics.run_summaries(frame), reps=100, authors=load_table() if authors else None)


def _authors_lines(fig) -> dict[str, list]:
    """Panel title -> the dotted lines drawn from the authors' table."""
    out: dict[str, list] = {}
    for ax in fig.axes:
        lines = [ln for ln in ax.get_lines() if ln.get_gid() == "authors"]
        if lines:
            out.setdefault(ax.get_title(), []).extend(lines)
    return out


def test_overlay_on_sample_efficiency_and_robustness_for_pendulum_and_mountaincar(full_length):
    from matplotlib.colors import to_hex

    from reports.figures import robustness_curves, sample_efficiency
    from reports.style import agent_color

    data = _figure_data(full_length["uri"], "full")
    table = load_table()
    for draw in (sample_efficiency, robustness_curves):
        fig = draw(data)
        lines = _authors_lines(fig)
        assert {t.split(" · ")[0] for t in lines} == {"Pendulum-v1", "MountainCarContinuous-v0"}, draw.__name__
        for found in lines.values():
            for ln in found:
                assert ln.get_linestyle() == ":" and ln.get_linewidth() < 1.6  # thinner than our curves
                assert ln.get_xdata().max() <= 3  # only within our runs' episodes (theirs start at 2)
        pmp = [ln for ln in lines["MountainCarContinuous-v0 · error rate 0%"] if ln.get_label().endswith("pmp")]
        assert len(pmp) == 1 and to_hex(pmp[0].get_color()) == agent_color("pmp")
        want = table[(table["env"] == "MountainCarContinuous-v0") & (table["agent"] == "pmp")
                     & (table["error_rate"] == 0.0) & (table["episode"] <= 3)]["return_iqm"]
        np.testing.assert_allclose(pmp[0].get_ydata(), want)
        # Only our ddpg on Pendulum: their DDPG stands in, in its own colour, with its own label.
        sub = [ln for t, found in lines.items() if t.startswith("Pendulum") for ln in found
               if ln.get_label().startswith(SUBSTITUTE_LABEL)]
        assert sub and to_hex(sub[0].get_color()) == agent_color("ddpg-authors")
        legend = [t.get_text() for t in fig.legends[0].get_texts()]
        assert any(t.startswith(LABEL) for t in legend) and SUBSTITUTE_LABEL in legend
        assert "-v0/-v2" in fig.legends[0].get_title().get_text()
        assert "training returns" in fig.legends[0].get_title().get_text()
    fig = robustness_curves(data)  # the overlay sits on the training-return row, never on greedy evals
    for ax in fig.axes:
        if any(ln.get_gid() == "authors" for ln in ax.get_lines()):
            assert "training return" in ax.get_ylabel() or ax.get_ylabel() == ""
    off = _figure_data(full_length["uri"], "full", authors=False)
    assert not _authors_lines(sample_efficiency(off)) and not _authors_lines(robustness_curves(off))




def test_report_compares_ours_with_the_authors_and_no_authors_switches_it_off(full_length, tmp_path, capsys):
    from ppmp.cli import main

    out = tmp_path / "r"
    args = ["report", "--experiment", "full", "--tracking-uri", full_length["uri"], "--formats", "png",
            "--no-log", "--reps", "200"]
    assert main([*args, "--out", str(out)]) == 0, capsys.readouterr().err
    summary = (out / "summary.md").read_text()
    assert "## Ours vs the authors'" in summary
    vs = pd.read_csv(out / "vs_authors.csv")
    # Our runs have 3 episodes; the table's episodes start at 10, so no episode is in both sets ...
    assert vs.empty
    # ... but the overlay is drawn (figures checked above) and the section says why the table is empty.
    assert "has one of episodes 10, 20, 30, 50, 100, 200, 300, 499 in both sets" in summary
    off = tmp_path / "off"
    assert main([*args, "--out", str(off), "--no-authors"]) == 0
    assert "Ours vs the authors'" not in (off / "summary.md").read_text()
    assert not (off / "vs_authors.csv").exists()


def test_comparison_at_fixed_episodes_with_both_cis():
    """A hand-made tidy frame standing in for our runs (no store needed for the join itself)."""
    from reports.summary import authors_section

    episodes = np.arange(1, 31)
    rows = [{"run_id": f"r{s}", "env": "Pendulum-v1", "agent": "pmp", "teacher": "oracle", "error_rate": 0.1,
             "episode": e, "train_return": -1000.0 + 10 * e + s, "max_episode_steps": -1}
            for s in range(3) for e in episodes]
    frame = pd.DataFrame(rows)
    vs = comparison(frame, load_table(), reps=200)
    assert vs["episode"].tolist() == [10, 20, 30]
    theirs = load_table().set_index(["env", "agent", "error_rate", "episode"]).loc[("Pendulum-v1", "pmp", 0.1)]
    np.testing.assert_allclose(vs["iqm_authors"], theirs.loc[[10, 20, 30], "return_iqm"])
    # Ours: IQM of the 5-episode trailing mean (3 runs: the mean); at 10 that is -1000 + 10 * 8 + 1.
    assert vs["iqm"].iloc[0] == pytest.approx(-919.0)
    assert (vs["n"] == 3).all() and (vs["n_authors"] == 10).all()
    assert (vs["ci_low_authors"] <= vs["iqm_authors"]).all()
    text = "\n".join(authors_section(vs, capped=[]))
    assert "| Pendulum-v1 | PMP | oracle | 10% | 10 | −919 [" in text and "(n=3)" in text and "(n=10)" in text


def test_every_env_with_a_registered_reward_threshold_has_it_as_its_report_threshold():
    """The reports spell the thresholds without loading gymnasium; each must be the env's own reward_threshold
    (the authors' LunarLander too, whose feedback-efficiency panel had none)."""
    import gymnasium as gym

    from harness.envs import AUTHORS_LANDER
    from reports.metrics import DEFAULT_THRESHOLDS

    for env in ("MountainCarContinuous-v0", "LunarLanderContinuous-v3", AUTHORS_LANDER):
        assert DEFAULT_THRESHOLDS[env] == gym.spec(env).reward_threshold, env


def test_ours_in_the_authors_lunarlander_meet_their_runs_taught_by_their_network():
    """Their LunarLander runs ran in their env with their network: our oracle runs there are compared with them,
    and in v3 only our partial oracle (standing in for that network) is, never our full analytic oracle."""
    from harness.envs import AUTHORS_LANDER
    from reports import authors

    assert authors.AUTHORS_LANDER == AUTHORS_LANDER  # spelled twice: the reports load no env library
    episodes = np.arange(1, 21)

    def frame(env: str, teacher: str) -> pd.DataFrame:
        return pd.DataFrame([{"run_id": f"r{s}", "env": env, "agent": "ppmp", "teacher": teacher, "error_rate": 0.0,
                              "episode": e, "train_return": -300.0 + 5 * e + s, "max_episode_steps": -1}
                             for s in range(3) for e in episodes])

    theirs = load_table().set_index(["env", "agent", "error_rate", "episode"]).loc[
        ("LunarLanderContinuous-v3", "ppmp", 0.0)]
    vs = comparison(frame("LunarLanderContinuousAuthors-v2", "oracle"), load_table(), reps=200)
    assert vs["episode"].tolist() == [10, 20] and set(vs["env"]) == {"LunarLanderContinuousAuthors-v2"}
    np.testing.assert_allclose(vs["iqm_authors"], theirs.loc[[10, 20], "return_iqm"])
    assert comparison(frame("LunarLanderContinuous-v3", "oracle"), load_table(), reps=200).empty
    assert len(comparison(frame("LunarLanderContinuous-v3", "partial"), load_table(), reps=200)) == 2
    assert comparison(frame("LunarLanderContinuousAuthors-v2", "partial"), load_table(), reps=200).empty


# -- the ablation's variants ------------------------------------------------------------------------------

VARIANTS = {"lr=authors": {"lr_critic": 1e-3}}


@pytest.fixture(scope="module")
def ablation(tmp_path_factory, new_store) -> dict:
    """default: a grid (PMP, two seeds); the other variants trained into the same experiment and tagged."""
    from harness.config import RunConfig
    from harness.loop import run_name, train
    from harness.teachers import TeacherConfig
    from harness.tracking import MlflowTracker

    root = tmp_path_factory.mktemp("ablation")
    uri = new_store(root / "mlflow.db")
    budget = Budget(episodes=3, max_episode_steps=20, eval_every=1, agent_overrides=dict(TINY8))
    _, defaults = build_grid(uri, "abl", [Cell("Pendulum-v1", "pmp", s, 0.0) for s in (0, 1)], budget)
    client = MlflowClient(uri)
    tagged = {}
    for variant, overrides in VARIANTS.items():
        for seed in (0, 1):
            cfg = RunConfig(env_id="Pendulum-v1", agent="pmp", seed=seed, episodes=3, eval_every=1, eval_episodes=1,
                            max_episode_steps=20, checkpoint=False, teacher=TeacherConfig(kind="oracle"),
                            agent_overrides={**TINY8, **overrides})
            resolved = cfg.resolve()
            with MlflowTracker(uri, "abl").run(run_name(resolved)) as run:
                train(resolved, run)
            client.set_tag(run.run_id, "variant", variant)
            tagged[run.run_id] = variant
    return {"uri": uri, "defaults": defaults, "tagged": tagged}


def test_variant_tag_is_read_and_untagged_runs_are_default(ablation):
    frame = load_frame(ablation["uri"], "abl").frame
    per_run = frame.groupby("run_id")["variant"].first().to_dict()
    assert {r: per_run[r] for r in ablation["defaults"]} == dict.fromkeys(ablation["defaults"], "default")
    assert {r: per_run[r] for r in ablation["tagged"]} == ablation["tagged"]


def test_effect_of_each_detail_table_figure_and_default_only_elsewhere(ablation, tmp_path, capsys):
    from ppmp.cli import main

    out = tmp_path / "r"
    status = main(["report", "--experiment", "abl", "--tracking-uri", ablation["uri"], "--out", str(out),
                   "--formats", "png", "--no-log", "--reps", "300"])
    assert status == 0, capsys.readouterr().err
    table = pd.read_csv(out / "variants.csv")
    assert sorted(table["variant"]) == sorted(["default", *VARIANTS])  # one row per variant
    assert (table["runs"] == 2).all()
    default = table[table["variant"] == "default"].iloc[0]
    assert default["poi"] == 0.5  # default against itself: every pair and its mirror
    assert table["poi"].between(0, 1).all() and (table["poi_ci_low"] <= table["poi_ci_high"]).all()
    assert (table["final_ci_low"] <= table["final_iqm"]).all() and (table["final_iqm"] <= table["final_ci_high"]).all()
    # The numbers are those of the variant's own runs.
    from reports import metrics

    frame = load_frame(ablation["uri"], "abl").frame
    s = metrics.run_summaries(frame)
    auth = s[s["variant"] == "lr=authors"]["final_eval_return"].to_numpy()
    assert table.set_index("variant").loc["lr=authors", "final_iqm"] == pytest.approx(metrics.iqm(auth))
    summary = (out / "summary.md").read_text()
    assert "## Effect of each detail" in summary and "| lr=authors |" in summary
    assert (out / "variants.png").stat().st_size > 5000
    # Elsewhere only the default runs count: 2 PMP runs, not 4.
    agg = pd.read_csv(out / "summary.csv")
    assert (agg.loc[agg["agent"] == "pmp", "runs"] == 2).all()
    assert set(pd.read_csv(out / "runs.csv")["run_id"]) == set(ablation["defaults"])


def test_no_overlay_where_our_episodes_were_cut_short(ablation):
    from reports.figures import sample_efficiency

    data = _figure_data(ablation["uri"], "abl")  # Pendulum cut at 20 of its 200 steps
    assert not _authors_lines(sample_efficiency(data))
    assert capped_envs(data.frame) == ["Pendulum-v1"]
