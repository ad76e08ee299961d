"""A run tracked into a real SQLite MLflow store reads back with the full schema."""

from __future__ import annotations

import mlflow
import pytest
from mlflow.tracking import MlflowClient

from harness.config import RunConfig
from harness.loop import run_name, train
from harness.teachers import TeacherConfig
from harness.tracking import MlflowTracker, TrackingError, check_tracking_uri, with_retry
from tests.conftest import TINY

TAGS = {"agent", "env", "error_rate", "seed", "teacher", "cell_key"}
METRICS = {"train/return", "eval/return", "feedback/rate", "feedback/count", "feedback/cumulative",
           "feedback/errors", "env/steps"}


def test_run_reads_back_with_every_tag_and_metric_once_per_episode(store):
    cfg = RunConfig("Pendulum-v1", "ddpg", seed=3, episodes=4, eval_every=1, max_episode_steps=40,
                    teacher=TeacherConfig(kind="oracle", error_rate=0.1), agent_overrides=dict(TINY))
    tracker = MlflowTracker(store, "unit")
    resolved = cfg.resolve()
    with tracker.run(run_name(resolved)) as run:
        train(resolved, run)
    mlflow.set_tracking_uri(store)
    runs = mlflow.search_runs(experiment_names=["unit"], output_format="list")
    assert len(runs) == 1
    r = runs[0]
    assert r.info.status == "FINISHED"
    assert r.info.run_name == "ddpg err=0.1 seed=3 Pendulum-v1"
    assert TAGS <= set(r.data.tags)
    assert r.data.tags["error_rate"] == "0.1" and r.data.tags["teacher"] == "oracle"
    assert r.data.tags["cell_key"] == cfg.cell_key()
    assert r.data.params["agent.lr_critic"] == "0.002" and r.data.params["teacher.resolution"] == "0.125"
    client = MlflowClient(store)
    for key in METRICS:
        history = client.get_metric_history(r.info.run_id, key)
        assert sorted(m.step for m in history) == [1, 2, 3, 4], key
    cumulative = [m.value for m in sorted(client.get_metric_history(r.info.run_id, "feedback/cumulative"),
                                          key=lambda m: m.step)]
    assert cumulative == sorted(cumulative) and cumulative[-1] > 0  # the oracle spoke
    artifacts = {a.path for a in client.list_artifacts(r.info.run_id)}
    assert {"config.yaml", "episodes.csv", "checkpoint.pt"} <= artifacts
    csv_text = mlflow.artifacts.load_text(f"runs:/{r.info.run_id}/episodes.csv")
    assert len(csv_text.strip().splitlines()) == 5  # header + one row per episode


def test_a_run_that_raises_is_failed_with_its_traceback(store):
    tracker = MlflowTracker(store, "unit")
    with pytest.raises(ZeroDivisionError):
        with tracker.run("boom") as run:
            run.log_metrics({"x": 1.0}, step=1)
            raise ZeroDivisionError("boom")
    mlflow.set_tracking_uri(store)
    r = mlflow.search_runs(experiment_names=["unit"], output_format="list")[0]
    assert r.info.status == "FAILED"
    client = MlflowClient(store)
    assert "traceback.txt" in {a.path for a in client.list_artifacts(r.info.run_id)}
    assert [m.value for m in client.get_metric_history(r.info.run_id, "x")] == [1.0]  # flushed before failing


def test_artifacts_live_beside_the_sqlite_store(tmp_path, store):
    tracker = MlflowTracker(store, "where")
    exp = MlflowClient(store).get_experiment(tracker.experiment_id)
    assert exp.artifact_location.startswith((tmp_path / "mlartifacts").as_uri())


def test_unreachable_server_and_missing_folder_fail_fast(tmp_path):
    with pytest.raises(TrackingError, match="cannot reach tracking server"):
        check_tracking_uri("http://127.0.0.1:9")
    with pytest.raises(TrackingError, match="does not exist"):
        check_tracking_uri(f"sqlite:///{tmp_path}/nope/mlflow.db")


def test_retry_gives_up_on_other_errors_and_retries_locks():
    calls = []

    def flaky():
        calls.append(1)
        if len(calls) < 3:
            raise RuntimeError("(sqlite3.OperationalError) database is locked")
        return "ok"

    assert with_retry(flaky, "test") == "ok" and len(calls) == 3
    with pytest.raises(KeyError):
        with_retry(lambda: {}["x"], "test")
