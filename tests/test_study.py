"""``ppmp study``: a real Optuna storage (SQLite in tmp_path), real training, a real MLflow store."""

from __future__ import annotations

import itertools
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import optuna
import pandas as pd
import pytest
import yaml
from mlflow.tracking import MlflowClient
from optuna.trial import TrialState

from harness.grid.executors import LocalExecutor
from harness.loop import EpisodeRecord, train
from harness.provenance import GIT_COMMIT, current_commit
from harness.study.config import budget_return, load_config
from harness.study.engine import run_study
from harness.study.storage import StudyLock, open_storage, open_study
from harness.tracking import MlflowTracker
from ppmp.cli import main as ppmp
from tests.conftest import ROOT, TINY, run_cli

#: PPMP's N_Q x N_P, scaled to the tiny budgets below (100 steps = 5 episodes of 20).
SPACE = {"n_q": {"values": [30, 60, 90]}, "n_p": {"values": [10, 30, 50]}}


def write_config(path: Path, space=None, study=None, run=None) -> Path:
    body = {
        "study": {"name": "t", "sampler": "grid", "seeds": 2, "pruner": "none", **(study or {})},
        "run": {"env": "Pendulum-v1", "agent": "ppmp", "budget_steps": 100, "max_episode_steps": 20,
                "overrides": dict(TINY), **(run or {})},
        "search_space": SPACE if space is None else space,
    }
    path.write_text(yaml.safe_dump(body))
    return path


def store_args(tmp_path: Path) -> list[str]:
    return ["--storage", f"sqlite:///{tmp_path / 'optuna.db'}", "--tracking-uri", f"sqlite:///{tmp_path / 'mlflow.db'}",
            "--out", str(tmp_path / "out")]


@pytest.fixture
def stores(tmp_path: Path, new_store) -> list[str]:
    """``store_args`` with its MLflow store made first (conftest ``new_store``)."""
    new_store(tmp_path / "mlflow.db")
    return store_args(tmp_path)


def load(tmp_path: Path, name: str = "t") -> optuna.Study:
    return optuna.load_study(study_name=name, storage=f"sqlite:///{tmp_path / 'optuna.db'}")


def mlflow_runs(tmp_path: Path) -> dict[str, list]:
    client = MlflowClient(f"sqlite:///{tmp_path / 'mlflow.db'}")
    exp = client.get_experiment_by_name("sensitivity")
    runs = client.search_runs([exp.experiment_id], max_results=1000)
    out: dict[str, list] = {"study": [], "trial": [], "seed": []}
    for r in runs:
        out[r.data.tags["ppmp.kind"]].append(r)  # the tag the report reads too (harness/names.py KIND)
    return out


def wait_for(condition, failure: str, timeout: float = 120) -> None:
    """Poll ``condition`` until it is true; the test fails with ``failure`` after ``timeout`` seconds."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        time.sleep(0.1)
        try:
            if condition():
                return
        except Exception:  # the stores (or their tables) may not exist yet
            pass
    pytest.fail(failure)


def records(lengths: list[int], returns: list[float]) -> list[EpisodeRecord]:
    out, total = [], 0
    for i, (n, ret) in enumerate(zip(lengths, returns, strict=True), 1):
        total += n
        out.append(EpisodeRecord(i, ret, n, total, 0, 0, 0))
    return out


def test_budget_return_averages_the_episodes_that_start_within_the_budget():
    recs = records([200] * 80, list(range(80)))
    assert budget_return(recs, 15_000) == pytest.approx(sum(range(75)) / 75)  # the paper's 75 episodes
    assert budget_return(recs, 401) == pytest.approx((0 + 1 + 2) / 3)  # the third starts at step 400
    assert budget_return(records([50, 100, 30], [-1.0, -2.0, -9.0]), 150) == pytest.approx(-1.5)


def test_a_four_trial_study_writes_the_table_and_figures_and_tracks_every_trial(tmp_path, stores):
    config = write_config(tmp_path / "s.yaml", space={"n_q": [30, 80], "n_p": [10, 40]})
    proc = run_cli("study", str(config), "-j", "1", "--set", "study.pruner=none", *stores)
    assert proc.returncode == 0, proc.stderr
    # the dashboard hint repeats what chose the study: the file, its --set values, the storage
    assert f"{config} --set study.pruner=none --storage sqlite:///{tmp_path / 'optuna.db'} --dashboard" in proc.stderr

    study = load(tmp_path)
    trials = study.get_trials()
    assert [t.state for t in trials] == [TrialState.COMPLETE] * 4
    assert {(t.params["n_q"], t.params["n_p"]) for t in trials} == set(itertools.product([30, 80], [10, 40]))

    table = pd.read_csv(tmp_path / "out" / "trials.csv")
    assert sorted(table["number"]) == [0, 1, 2, 3] and set(table["state"]) == {"COMPLETE"}
    for png in ("sensitivity.png", "importances.png", "slice.png"):
        assert (tmp_path / "out" / png).stat().st_size > 10_000, png
    assert (tmp_path / "out" / "sensitivity.pdf").exists()

    runs = mlflow_runs(tmp_path)
    assert len(runs["study"]) == 1 and len(runs["trial"]) == 4 and len(runs["seed"]) == 8
    study_run = runs["study"][0]
    by_id = {r.info.run_id: r for r in runs["trial"]}
    for t in trials:
        run = by_id[t.user_attrs["mlflow_run_id"]]
        assert run.info.status == "FINISHED" and run.data.tags["mlflow.parentRunId"] == study_run.info.run_id
        assert int(run.data.params["n_q"]) == t.params["n_q"] and int(run.data.params["n_p"]) == t.params["n_p"]
        assert run.data.metrics["objective"] == pytest.approx(t.value)
        seeds = t.user_attrs["seed_returns"]
        assert [run.data.metrics[f"return/seed_{s}"] for s in (0, 1)] == pytest.approx(seeds)
        assert t.value == pytest.approx(sum(seeds) / 2)
        row = table[table["number"] == t.number].iloc[0]
        assert [row["seed_0"], row["seed_1"]] == pytest.approx(seeds)
    for seed_run in runs["seed"]:  # each seed's training run sits under its trial's run, with its N_Q, N_P
        trial_run = by_id[seed_run.data.tags["mlflow.parentRunId"]]
        assert seed_run.info.status == "FINISHED" and "train/return" in seed_run.data.metrics
        assert seed_run.data.params["agent.n_q"] == trial_run.data.params["n_q"]
        assert seed_run.data.params["agent.n_p"] == trial_run.data.params["n_p"]
    assert {a.path for a in MlflowClient(f"sqlite:///{tmp_path / 'mlflow.db'}").list_artifacts(
        study_run.info.run_id, "study")} >= {"study/trials.csv", "study/sensitivity.png"}
    # the study, its trials and their seeds' runs all say which code made them
    assert {r.data.tags[GIT_COMMIT] for kind in ("study", "trial", "seed") for r in runs[kind]} == {current_commit()}


def test_two_processes_share_one_study_and_its_cap_with_no_trial_lost_or_duplicated(tmp_path, stores):
    """A 3 x 3 grid capped at 6 trials, run by two `ppmp study` processes started together."""
    config = write_config(tmp_path / "s.yaml", study={"seeds": 1}, run={"budget_steps": 60})
    cmd = [sys.executable, "-m", "ppmp.cli", "study", str(config), "-j", "1", "--trials", "6",
           *stores]
    procs = [subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
             for _ in range(2)]
    outs = [p.communicate(timeout=240) for p in procs]
    for p, (_, err) in zip(procs, outs, strict=True):
        assert p.returncode == 0, err

    trials = load(tmp_path).get_trials()
    assert sorted(t.number for t in trials) == list(range(6))
    assert all(t.state == TrialState.COMPLETE for t in trials)
    points = [(t.params["n_q"], t.params["n_p"]) for t in trials]
    grid = set(itertools.product(SPACE["n_q"]["values"], SPACE["n_p"]["values"]))
    assert len(set(points)) == 6 and set(points) <= grid  # six different grid points, none twice
    assert len({t.user_attrs["worker"] for t in trials}) == 2  # both processes ran trials
    runs = mlflow_runs(tmp_path)
    assert len(runs["study"]) == 1 and len(runs["trial"]) == 6 and len(runs["seed"]) == 6
    assert {r.info.run_id for r in runs["trial"]} == {t.user_attrs["mlflow_run_id"] for t in trials}


#: Put on PYTHONPATH as sitecustomize.py, it makes every Python process of a command (spawned workers
#: included) note its pid, and each SQLite database it connects to, in PPMP_TEST_AUDIT_DIR.
AUDIT_HOOK = """
import os, sys
_DIR = os.environ["PPMP_TEST_AUDIT_DIR"]

def _hook(event, args):
    if event == "sqlite3.connect":
        with open(os.path.join(_DIR, f"{os.getpid()}.connect"), "a") as fh:
            fh.write(f"{args[0]}\\n")

sys.addaudithook(_hook)
open(os.path.join(_DIR, f"{os.getpid()}.started"), "w").close()
"""


def test_a_study_process_alone_writes_the_stores_its_workers_only_train(tmp_path, stores):
    """`ppmp study -j 2`: the seeds train in two worker processes, and no process but the study's own
    ever connects to the MLflow store or the Optuna storage (a Python audit hook in every process)."""
    config = write_config(tmp_path / "s.yaml", space={"n_q": [30, 60]}, study={"seeds": 2})
    (tmp_path / "hook").mkdir()
    (tmp_path / "hook" / "sitecustomize.py").write_text(AUDIT_HOOK)
    audit = tmp_path / "audit"
    audit.mkdir()
    env = {**os.environ, "PPMP_TEST_AUDIT_DIR": str(audit),
           "PYTHONPATH": os.pathsep.join([str(tmp_path / "hook"), str(ROOT)])}
    proc = subprocess.Popen([sys.executable, "-m", "ppmp.cli", "study", str(config), "-j", "2",
                             *stores], cwd=ROOT, env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    _, err = proc.communicate(timeout=300)
    assert proc.returncode == 0, err

    started = {int(p.stem) for p in audit.glob("*.started")}
    connected = {int(p.stem): p.read_text() for p in audit.glob("*.connect")}
    assert proc.pid in started and proc.pid in connected  # the hook ran in the study process
    runs = mlflow_runs(tmp_path)
    assert len(runs["trial"]) == 2 and len(runs["seed"]) == 4
    workers = {int(r.data.tags["grid_worker"].rsplit(":", 1)[1]) for r in runs["seed"]}
    assert len(workers) == 2 and workers <= started - {proc.pid}  # the seeds trained in two other processes
    writers = {pid for pid, dbs in connected.items() if "mlflow.db" in dbs or "optuna.db" in dbs}
    assert writers == {proc.pid}, {pid: connected[pid] for pid in writers}


def test_a_study_on_ray_gives_each_trial_the_objective_of_its_seed_trained_here(tmp_path, stores):
    """The study's seeds go to whichever executor runs grids: on Ray, each trial's value (read from the events
    its seed's run records) is the objective of the same run trained in this process."""
    pytest.importorskip("ray", reason="Ray is an optional extra: pip install '.[ray]'")
    path = write_config(tmp_path / "s.yaml", space={"n_q": [30, 60]}, study={"seeds": 1})
    proc = run_cli("study", str(path), "--executor", "ray", "-j", "2", *stores)
    assert proc.returncode == 0, proc.stderr
    trials = load(tmp_path).get_trials()
    assert [t.state for t in trials] == [TrialState.COMPLETE] * 2
    config = load_config(path)
    here = {q: budget_return(train(config.run_config(0, {"n_q": q}).resolve()).records, config.budget_steps)
            for q in (30, 60)}
    assert {t.params["n_q"]: t.value for t in trials} == here
    seeds = mlflow_runs(tmp_path)["seed"]
    assert len(seeds) == 2 and all(r.info.status == "FINISHED" for r in seeds)


def test_the_pruner_stops_a_trial_between_seeds(tmp_path, new_store):
    """A recorded trial whose running mean is 0 (Pendulum returns are negative): the next one is pruned.

    DDPG's actor learning rate here: the study searches any agent's config fields.
    """
    config = load_config(write_config(tmp_path / "s.yaml", space={"lr_actor": [1e-4, 1e-3]},
                                        study={"seeds": 3, "pruner": "median", "pruner_startup_trials": 1},
                                        run={"agent": "ddpg", "budget_steps": 40}))
    url = f"sqlite:///{tmp_path / 'optuna.db'}"
    lock = StudyLock(url, config.name)
    study = open_study(config, open_storage(url), url, lock)
    study.add_trial(optuna.trial.create_trial(
        params={"lr_actor": 1e-4}, distributions={"lr_actor": optuna.distributions.FloatDistribution(1e-4, 1e-3)},
        value=0.0, intermediate_values={0: 0.0, 1: 0.0, 2: 0.0}))
    tracker = MlflowTracker(new_store(tmp_path / "mlflow.db"), "sensitivity")
    report = run_study(config, url, tracker, LocalExecutor(1))

    assert report.trials == [(1, "PRUNED", None)]  # the other grid point, pruned after its first seed
    pruned = load(tmp_path).trials[1]
    assert pruned.params == {"lr_actor": 1e-3} and list(pruned.intermediate_values) == [0]
    runs = mlflow_runs(tmp_path)
    (trial_run,) = runs["trial"]
    assert trial_run.data.tags["optuna.state"] == "PRUNED" and "objective" not in trial_run.data.metrics
    assert len(runs["seed"]) == 1


def test_a_failed_grid_point_is_run_again_and_not_counted(tmp_path, new_store):
    config = load_config(write_config(tmp_path / "s.yaml", space={"n_q": [30, 60]}, study={"seeds": 1}))
    url = f"sqlite:///{tmp_path / 'optuna.db'}"
    study = open_study(config, open_storage(url), url, StudyLock(url, config.name))
    study.add_trial(optuna.trial.create_trial(
        state=TrialState.FAIL, params={"n_q": 60}, distributions={"n_q": optuna.distributions.IntDistribution(30, 60)}))
    run_study(config, url, MlflowTracker(new_store(tmp_path / "mlflow.db"), "sensitivity"), LocalExecutor(1))
    trials = load(tmp_path).get_trials()
    assert [t.state for t in trials] == [TrialState.FAIL, TrialState.COMPLETE, TrialState.COMPLETE]
    assert sorted(t.params["n_q"] for t in trials[1:]) == [30, 60]


def test_a_polite_kill_ends_the_open_trial_fail_and_its_runs_killed_at_once(tmp_path, stores):
    """SIGTERM (as Ctrl-C) stops the study at its next safe point: nothing is left RUNNING for the stale check."""
    config = write_config(tmp_path / "s.yaml", space={"n_q": [30, 60]},
                          study={"seeds": 1}, run={"budget_steps": 3000, "max_episode_steps": 100})
    cmd = [sys.executable, "-m", "ppmp.cli", "study", str(config), "-j", "1", *stores]
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:  # until its first seed trains: the seed's run exists
        wait_for(lambda: (tmp_path / "mlflow.db").exists() and mlflow_runs(tmp_path)["seed"],
                 "the study never started a seed")
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=60)
    finally:
        proc.kill()
    assert proc.returncode == 130 and "ppmp study: interrupted" in err, err
    (trial,) = load(tmp_path).get_trials()
    assert trial.state == TrialState.FAIL
    runs = mlflow_runs(tmp_path)
    assert [r.info.status for r in runs["trial"] + runs["seed"]] == ["KILLED", "KILLED"]


@pytest.mark.slow  # two worker processes and a grace period: about a minute on a busy machine
def test_a_killed_workers_trial_goes_stale_and_its_grid_point_is_run_again(tmp_path, stores):
    config = write_config(tmp_path / "s.yaml", space={"n_q": [30, 60]},
                          study={"seeds": 1}, run={"budget_steps": 300, "max_episode_steps": 100})
    env = {**os.environ, "PPMP_STUDY_HEARTBEAT_S": "1"}
    cmd = [sys.executable, "-m", "ppmp.cli", "study", str(config), "-j", "1", *stores]
    victim = subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:  # wait until it trains its first trial
        wait_for(lambda: (tmp_path / "optuna.db").exists() and load(tmp_path).get_trials(states=(TrialState.RUNNING,)),
                 "the first worker never started a trial")
        os.kill(victim.pid, signal.SIGKILL)
    finally:
        victim.wait(timeout=30)
    time.sleep(3.5)  # past the grace period (3 heartbeats)
    proc = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    trials = load(tmp_path).get_trials()
    assert [t.state for t in trials].count(TrialState.FAIL) == 1
    complete = [t for t in trials if t.state == TrialState.COMPLETE]
    assert sorted(t.params["n_q"] for t in complete) == [30, 60]
    runs = mlflow_runs(tmp_path)
    left = [(r.info.run_name, r.data.tags["ppmp.kind"]) for rs in runs.values() for r in rs
            if r.data.tags["ppmp.kind"] != "study" and r.info.status == "RUNNING"]
    assert not left


@pytest.mark.parametrize("space, study, message", [
    ({"n_z": [1, 2]}, {}, "s.yaml: search_space.n_z: not a field of the ppmp config; expected one of: hidden,"),
    ({"n_q": {"low": 4000, "high": 1000}}, {"sampler": "tpe"},
     "s.yaml: search_space.n_q: optuna's IntDistribution(low=4000, high=1000, log=False, step=1) refuses it: "
     "`low <= high` must hold"),
    (None, {"sampler": "annealing"}, "s.yaml: study.sampler: expected 'grid', 'tpe' or 'random', got 'annealing'"),
    ({"n_q": {"type": "float", "values": [1000, 4000]}}, {},
     "s.yaml: search_space.n_q.type: n_q is an int field of the ppmp config; expected int or categorical"),
    ({"n_p": {"values": [500, "many"]}}, {}, "s.yaml: search_space.n_p.values[1]: expected an integer, got 'many'"),
    ({"c_s": {"low": 0.25, "high": 1.0}}, {}, "s.yaml: search_space.c_s: the grid sampler needs grid points"),
    ({"n_q": {"values": [1000], "stride": 2}}, {},
     "s.yaml: search_space.n_q.stride: unknown key; did you mean step?"),
    ({"predictor_sigma": {"low": 0.0, "high": 0.1, "log": True}}, {"sampler": "tpe"},
     "s.yaml: search_space.predictor_sigma: optuna's FloatDistribution(low=0.0, high=0.1, log=True, step=None) "
     "refuses it: `low > 0` must hold for `log=True`"),
    ({"hidden": [[8], [16]]}, {}, "s.yaml: search_space.hidden: hidden holds tuple values; expected an int, float,"),
    ({"heads": [1, 10]}, {}, "s.yaml: search_space.heads=1: PPMP needs at least 2 heads"),
])
def test_a_bad_search_space_is_one_line_before_any_trial(tmp_path, monkeypatch, capsys, space, study, message):
    monkeypatch.chdir(tmp_path)  # the default stores (./optuna.db, ./mlflow.db) must not appear
    config = write_config(tmp_path / "s.yaml", space=space, study=study)
    status = ppmp(["study", str(config)])
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert status != 0 and len(lines) == 1, err
    assert message in lines[0] and "Traceback" not in err
    assert not (tmp_path / "optuna.db").exists() and not (tmp_path / "mlflow.db").exists()


def test_a_study_refuses_another_configuration_and_keeps_its_trials(tmp_path, stores, capsys):
    config = write_config(tmp_path / "s.yaml", space={"n_q": [30]}, study={"seeds": 1})
    assert ppmp(["study", str(config), "-j", "1", *stores]) == 0
    capsys.readouterr()
    status = ppmp(["study", str(config), "-j", "1", "--budget-steps", "60", *stores])
    err = capsys.readouterr().err.strip().splitlines()
    assert status != 0 and len(err) == 1 and "was created with a different budget_steps" in err[0]
    assert len(load(tmp_path).get_trials()) == 1


def test_a_study_kept_in_a_record_folder_resumes_from_that_folder_alone(tmp_path, new_store, capsys):
    """--record DIR: after each trial a consistent copy of the storage and trials.csv; a second machine with
    only the committed files (no live storage, another MLflow store) runs the remaining trial alone."""
    import shutil

    config = write_config(tmp_path / "s.yaml", space={"n_q": [30, 80]}, study={"seeds": 1})
    first, second = tmp_path / "here", tmp_path / "there"
    uri = new_store(tmp_path / "m1.db")
    assert ppmp(["study", str(config), "-j", "1", "--trials", "1", "--record", str(first), "--tracking-uri", uri]) == 0
    table = pd.read_csv(first / "trials.csv")
    assert list(table["state"]) == ["COMPLETE"] and (first / "optuna-live.db").is_file()
    copied = optuna.load_study(study_name="t", storage=f"sqlite:///{first / 'optuna.db'}").get_trials()
    assert [(t.state, t.params, t.value) for t in copied] == [(TrialState.COMPLETE, {"n_q": table["n_q"][0]},
                                                                pytest.approx(table["value"][0]))]
    second.mkdir()
    for name in ("optuna.db", "trials.csv"):  # what a clone of the committed record holds
        shutil.copy(first / name, second / name)
    uri = new_store(tmp_path / "m2.db")
    assert ppmp(["study", str(config), "-j", "1", "--trials", "2", "--record", str(second), "--tracking-uri",
                 uri]) == 0
    table = pd.read_csv(second / "trials.csv").sort_values("number")
    assert list(table["state"]) == ["COMPLETE"] * 2 and sorted(table["n_q"]) == [30, 80]
    assert table["value"].iloc[0] == pytest.approx(copied[0].value)  # kept, not trained again
    runs = MlflowClient(uri).search_runs([MlflowClient(uri).get_experiment_by_name("sensitivity").experiment_id])
    assert sum(r.data.tags["ppmp.kind"] == "trial" for r in runs) == 1  # this machine trained one trial
    capsys.readouterr()
    status = ppmp(["study", str(config), "--record", str(second), "--storage", f"sqlite:///{tmp_path / 'x.db'}"])
    err = capsys.readouterr().err.strip().splitlines()
    assert status == 2 and len(err) == 1 and "--record" in err[0] and "--storage" in err[0]


def test_report_only_needs_an_existing_study(tmp_path, capsys):
    config = write_config(tmp_path / "s.yaml")
    status = ppmp(["study", str(config), "--report-only", *store_args(tmp_path)])
    err = capsys.readouterr().err.strip().splitlines()
    assert status != 0 and len(err) == 1 and "no study 't'" in err[0]


def test_the_shipped_configs_are_valid_and_sized_as_documented():
    quick = load_config(ROOT / "studies" / "sensitivity.yaml")
    assert quick.agent == "ppmp" and quick.param_names == ["n_q", "n_p"] and quick.trial_cap == 9
    paper = load_config(ROOT / "studies" / "sensitivity-paper.yaml")
    assert paper.budget_steps == 15_000 and paper.episodes == 75  # the paper's first 15,000 Pendulum steps
    assert paper.trial_cap == len(paper.grid_points()) == 25 and len(paper.seeds) == 10
    assert {(p["n_q"], p["n_p"]) for p in paper.grid_points()} >= {(4000, 1500)}  # the paper's defaults


def test_random_trials_are_seeded_by_trial_number(tmp_path, new_store):
    """Workers never draw alike (each trial its own stream), and a study is reproducible."""
    space = {"n_q": {"low": 10, "high": 1000}, "predictor_sigma": {"low": 0.01, "high": 0.1, "log": True}}
    drawn = []
    for name in ("a", "b"):
        config = load_config(write_config(tmp_path / f"{name}.yaml", space=space, run={"budget_steps": 20},
                                            study={"name": name, "sampler": "random", "trials": 2, "seeds": 1}))
        run_study(config, f"sqlite:///{tmp_path / 'optuna.db'}",
                  MlflowTracker(new_store(tmp_path / "mlflow.db"), "sensitivity"), LocalExecutor(1))
        drawn.append([t.params for t in load(tmp_path, name).trials])
    assert drawn[0] == drawn[1]
    assert drawn[0][0] != drawn[0][1]
    assert all(0.01 <= p["predictor_sigma"] <= 0.1 for p in drawn[0])


@pytest.mark.parametrize("storage, message", [
    ("sqlite:////no/such/folder/optuna.db", "folder /no/such/folder does not exist"),
    ("not a url", "is not an RDB URL"),
    ("sqlite:///:memory:", "other processes cannot share an in-memory database"),
])
def test_a_bad_storage_is_one_line_and_creates_no_store(tmp_path, monkeypatch, capsys, storage, message):
    monkeypatch.chdir(tmp_path)
    status = ppmp(["study", str(write_config(tmp_path / "s.yaml")), "--storage", storage])
    err = capsys.readouterr().err.strip().splitlines()
    assert status != 0 and len(err) == 1 and message in err[0], err
    assert not (tmp_path / "mlflow.db").exists()


def test_the_old_config_option_still_works_with_a_deprecation_note(tmp_path, capsys):
    config = write_config(tmp_path / "s.yaml")
    status = ppmp(["study", "--config", str(config), "--report-only", *store_args(tmp_path)])
    err = capsys.readouterr().err.strip().splitlines()
    assert status != 0 and len(err) == 2, err  # the note, then the file's own outcome (no study yet)
    assert err[0] == f"ppmp study: --config is deprecated; pass the file as the first argument: ppmp study {config}"
    assert "no study 't'" in err[1]
    status = ppmp(["study", str(config), "--config", str(config), *store_args(tmp_path)])
    err = capsys.readouterr().err.strip().splitlines()
    assert status == 2 and err == [f"ppmp study: error: give the study file once: {config} or --config {config}, "
                                   "not both"]


def test_workers_default_to_the_cpus_as_in_grids_but_never_more_than_trials():
    from harness.grid.executors import default_workers
    from ppmp.cli.study import worker_count

    assert worker_count(None, 1000) == default_workers()
    assert worker_count(None, 1) == 1 and worker_count(5, 3) == 3 and worker_count(2, 9) == 2
