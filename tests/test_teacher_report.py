"""The report per teacher model: a real grid with a teachers axis in a tmp MLflow store -> figure and table."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from reports import teacher_models as TM
from tests.conftest import TINY, run_cli, run_main

EXPERIMENT = "teachers"
MODELS = ["oracle", "{delay: 3}", "{lapses: {on: 0.5, off: 0.5}}"]


def grid_yaml(seeds: int = 2, episodes: int = 2) -> str:
    overrides = ", ".join(f"{k}: {v}" for k, v in TINY.items())
    return (f"agents: [ppmp, dcoach, ddpg]\nenvs: [Pendulum-v1]\nerror_rates: [0.0]\n"
            f"seeds: [{', '.join(str(s) for s in range(seeds))}]\nepisodes: {episodes}\nmax_episode_steps: 30\n"
            f"eval_every: 1\neval_episodes: 1\ncheckpoint: false\nteachers: [{', '.join(MODELS)}]\n"
            f"overrides: {{ppmp: {{{overrides}}}, dcoach: {{batch_size: 8, hidden: [16, 16]}}, "
            f"ddpg: {{{overrides}}}}}\n")


@pytest.fixture(scope="module")
def store(tmp_path_factory, new_store) -> dict:
    """ppmp and dcoach under three teachers, and ddpg without one, at 2 seeds, by ``ppmp grid``."""
    root = tmp_path_factory.mktemp("teacher_report")
    (root / "grid.yaml").write_text(grid_yaml())
    uri = new_store(root / "mlflow.db")
    proc = run_cli("grid", str(root / "grid.yaml"), "--experiment", EXPERIMENT, "--tracking-uri", uri, "-j", "2",
                   timeout=600)
    assert proc.returncode == 0, proc.stderr
    return {"uri": uri, "root": root}


def test_report_draws_robustness_per_teacher_model_and_keeps_the_other_figures_to_the_oracle(store, tmp_path):
    out = tmp_path / "out"
    proc = run_main("report", "--experiment", EXPERIMENT, "--tracking-uri", store["uri"], "--out", str(out),
                    "--reps", "300", "--formats", "png", "--no-log", "--no-authors")
    assert proc.returncode == 0, proc.stderr
    png = out / "robustness_models.png"
    assert png.is_file() and png.stat().st_size > 10_000 and (out / "robustness_final.png").is_file()
    table = pd.read_csv(out / "teacher_models.csv")
    # 2 agents with a teacher x 3 teachers; ddpg (no teacher) is not a row
    assert sorted(zip(table["agent"], table["model"], strict=True)) == sorted(
        (a, m) for a in ("dcoach", "ppmp") for m in ("oracle", "delay", "lapses"))
    assert (table["runs"] == 2).all()
    assert (table["final_ci_low"] <= table["final_iqm"]).all() and (table["final_iqm"] <= table["final_ci_high"]).all()
    oracle = table[table["model"] == "oracle"].set_index("agent")
    for r in table.itertuples():
        # the drop is the oracle's IQM minus this teacher's, the oracle's own drop 0
        assert r.final_drop == pytest.approx(oracle.loc[r.agent, "final_iqm"] - r.final_iqm)
        assert r.final_drop_low <= r.final_drop <= r.final_drop_high
    assert (oracle["final_drop"] == 0).all()
    summary = (out / "summary.md").read_text()
    assert "## Robustness per teacher model" in summary and "uses the runs without one" in summary
    # the headline table holds the oracle runs only: n = 2 seeds per (agent, teacher), not 6
    agg = pd.read_csv(out / "summary.csv")
    assert (agg.loc[agg["metric"] == "final_eval_return", "n"] == 2).all()
    runs = pd.read_csv(out / "runs.csv")
    assert len(runs) == 2 * 2 + 2  # ppmp and dcoach under the oracle, ddpg


def test_model_labels_carry_settings_only_where_one_model_has_several():
    s = pd.DataFrame({"teacher_model": ["none", "delay", "delay", "lapses"],
                      "teacher_model_params": ["", "delay.k_max=3,delay.k_min=3", "delay.k_max=9,delay.k_min=9",
                                               "lapses.off=0.5,lapses.on=0.5"]})
    assert list(TM.model_labels(s)) == ["oracle", "delay delay.k_max=3 delay.k_min=3",
                                        "delay delay.k_max=9 delay.k_min=9", "lapses"]


def test_drop_interval_covers_a_known_difference():
    rng = np.random.default_rng(0)
    base, mine = rng.normal(10.0, 1.0, 400), rng.normal(7.0, 1.0, 400)
    point, low, high = TM._drop(base, mine, 1000, np.random.default_rng(1))
    assert low < 3.0 < high and high - low < 0.6 and point == pytest.approx(3.0, abs=0.25)


def test_teachers_table_prints_the_reports_numbers_as_markdown(store, tmp_path):
    import subprocess
    import sys

    from tests.conftest import ROOT

    out = tmp_path / "out"
    assert run_main("report", "--experiment", EXPERIMENT, "--tracking-uri", store["uri"], "--out", str(out),
                    "--reps", "300", "--formats", "png", "--no-log", "--no-authors").returncode == 0
    proc = subprocess.run([sys.executable, "-m", "studies.teachers_table", "--experiment", EXPERIMENT,
                           "--tracking-uri", store["uri"], "--reps", "300", "--csv", str(tmp_path / "t.csv")],
                          cwd=ROOT, capture_output=True, text=True, timeout=240)
    assert proc.returncode == 0, proc.stderr
    pd.testing.assert_frame_equal(pd.read_csv(tmp_path / "t.csv"), pd.read_csv(out / "teacher_models.csv"))
    lines = proc.stdout.strip().splitlines()
    assert lines[0] == "| env | agent | teacher | runs | final return | drop | eval AUC | AUC drop |"
    assert len(lines) == 2 + 6
    assert any(ln.startswith("| Pendulum-v1 | PPMP | delay | 2 |") for ln in lines)
    oracle = next(ln for ln in lines if ln.startswith("| Pendulum-v1 | D-COACH | oracle |"))
    assert oracle.split(" | ")[5] == "-"  # the perfect oracle has no drop from itself

    bad = subprocess.run([sys.executable, "-m", "studies.teachers_table", "--experiment", "nope",
                          "--tracking-uri", store["uri"]], cwd=ROOT, capture_output=True, text=True, timeout=240)
    assert bad.returncode == 2 and len(bad.stderr.strip().splitlines()) == 1 and "nope" in bad.stderr
