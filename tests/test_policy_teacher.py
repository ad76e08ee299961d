"""A teacher made from a trained policy (harness/teachers/policy.py): a real run's checkpoint as the oracle's expert."""

from __future__ import annotations

import json
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from mlflow import MlflowClient

from harness.checkpoint import read_checkpoint, rebuild_agent
from harness.config import ConfigError, RunConfig
from harness.teachers.base import FeedbackContext
from harness.teachers.config import TeacherConfig
from harness.teachers.factory import make_teacher
from harness.teachers.oracle import OracleTeacher
from harness.teachers.schedule import RateSchedule
from tests.conftest import run_main

TINY = ["--set", "hidden=[16,16]", "--set", "batch_size=8", "--set", "learning_starts=8"]


@pytest.fixture(scope="module")
def trained(tmp_path_factory, new_store):
    """A tiny DDPG run on Pendulum with its checkpoint, as `ppmp run` logs it: (store, run id, checkpoint path)."""
    root = tmp_path_factory.mktemp("policy")
    store = new_store(root / "mlflow.db")
    res = run_main("run", "--agent", "ddpg", "--env", "Pendulum-v1", "--episodes", "2", "--max-episode-steps", "30",
                   "--eval-every", "0", *TINY, "--tracking-uri", store, "--json", cwd=root)
    assert res.returncode == 0, res.stderr
    run_id = json.loads(res.stdout.strip().splitlines()[-1])["run_id"]
    client = MlflowClient(store)
    path = client.download_artifacts(run_id, "checkpoint.pt", str(root))
    return store, run_id, path


def test_the_policy_teacher_is_the_oracle_with_the_checkpoints_greedy_policy_as_expert(trained):
    _, _, path = trained
    env = gym.make("Pendulum-v1")
    config = TeacherConfig(kind="policy", policy=path, error_rate=0.2).resolve("Pendulum-v1")
    teacher = make_teacher(config, env.action_space, np.random.default_rng(7))
    agent = rebuild_agent(read_checkpoint(Path(path)), env.observation_space, env.action_space)
    span = env.action_space.high - env.action_space.low
    twin = OracleTeacher(agent.act_greedy, config.resolution * span, RateSchedule(config.amount, config.end,
                         config.span), 0.2, "vector", np.random.default_rng(7), act_dim=1)
    rng = np.random.default_rng(0)
    given = 0
    for k in range(200):
        obs = env.observation_space.sample() if k % 2 else rng.uniform(-1, 1, 3).astype(np.float32)
        action = rng.uniform(-2, 2, 1).astype(np.float32)
        a, b = (t.feedback(obs, action, FeedbackContext(1, k, 0.0, ())) for t in (teacher, twin))
        assert (a is None and b is None) or np.array_equal(a, b)
        assert teacher.last_was_error == twin.last_was_error
        given += a is not None
    assert 20 < given < 200 and teacher.name == "policy"  # the schedule's coin, the same draws as the oracle's


def test_a_run_taught_by_a_runs_policy_is_keyed_by_the_checkpoints_contents(trained, tmp_path):
    store, run_id, path = trained
    res = run_main("run", "--agent", "ppmp", "--env", "Pendulum-v1", "--episodes", "1", "--max-episode-steps", "20",
                   "--eval-every", "0", "--set", "hidden=[8,8]", "--teacher", "policy", "--teacher-policy", run_id,
                   "--tracking-uri", store, "--json", cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    run = MlflowClient(store).get_run(json.loads(res.stdout.strip().splitlines()[-1])["run_id"])
    assert run.data.tags["teacher"] == "policy" and len(run.data.params["teacher_policy_sha256"]) == 64
    by_path = RunConfig("Pendulum-v1", "ppmp", teacher=TeacherConfig(kind="policy", policy=path)).resolve()
    assert by_path.as_dict()["teacher_policy_sha256"] == run.data.params["teacher_policy_sha256"]
    oracle = RunConfig("Pendulum-v1", "ppmp").resolve()
    assert "teacher_policy_sha256" not in oracle.as_dict() and oracle.key != by_path.key


def test_a_grid_variant_teaches_its_oracle_cells_with_a_policy_and_leaves_the_rest(trained, tmp_path):
    from harness.grid.spec import load_grid

    _, _, path = trained
    grid = tmp_path / "policy.yaml"
    grid.write_text(f"""agents: [ppmp, ddpg]
envs: [Pendulum-v1]
error_rates: [0.0, 0.3]
seeds: [0]
episodes: 2
variants:
  oracle: {{}}
  policy: {{teacher: {{kind: policy, policy: {path}}}, agents: [ppmp]}}
""")
    cells = load_grid(grid).cells
    kinds = {(c.config.agent, c.config.teacher.kind if c.config.teacher else None, c.variant) for c in cells}
    assert kinds == {("ppmp", "oracle", "oracle"), ("ppmp", "policy", "policy"), ("ddpg", "none", "oracle")}
    taught = [c for c in cells if c.variant == "policy" and c.config.agent == "ppmp"]
    assert [c.config.teacher.error_rate for c in taught] == [0.0, 0.3]
    assert all(c.config.teacher.policy == str(path) for c in taught)
    oracle_keys = {c.key for c in cells if c.variant == "oracle"}
    assert not oracle_keys & {c.key for c in taught}  # the checkpoint's contents are part of the key


@pytest.mark.parametrize("teacher, env, message", [
    ({"kind": "policy"}, "Pendulum-v1", "policy: kind policy needs a checkpoint"),
    ({"kind": "oracle", "policy": "x.pt"}, "Pendulum-v1", "policy: kind policy needs a checkpoint"),
    ({"kind": "policy", "policy": "no/such.pt"}, "Pendulum-v1", "policy: no checkpoint file 'no/such.pt'"),
    ({"kind": "policy", "policy": "TRAINED"}, "MountainCarContinuous-v0",
     "holds a policy for Pendulum-v1; the run's env is MountainCarContinuous-v0"),
])
def test_a_policy_teacher_that_cannot_teach_is_one_line(trained, teacher, env, message):
    settings = {k: trained[2] if v == "TRAINED" else v for k, v in teacher.items()}
    with pytest.raises(ConfigError) as err:
        RunConfig(env, "ppmp", teacher=TeacherConfig(**settings)).resolve()
    assert message in str(err.value) and "\n" not in str(err.value) and err.value.path == "teacher.policy"


def test_a_run_id_without_a_checkpoint_is_a_one_line_error(trained, tmp_path):
    store, _, _ = trained
    res = run_main("run", "--agent", "ppmp", "--env", "Pendulum-v1", "--teacher", "policy", "--teacher-policy",
                   "0123456789abcdef", "--tracking-uri", store, cwd=tmp_path)
    assert res.returncode == 2 and res.stderr.strip().startswith("ppmp run: error: --teacher-policy: no run "
                                                                  "'0123456789abcdef'"), res.stderr


def test_the_policy_oracles_rule_is_the_two_sided_equivalence_rule():
    from reports.verdicts import Equivalence
    from studies.policy_teacher_verdict import SAID

    def outcome(low: float, high: float, margin: float) -> str:
        return SAID[Equivalence("Pendulum-v1", "change", "5/5", (low + high) / 2, low, high, margin).outcome]

    assert outcome(-5.0, 5.0, 10.0) == "does not move it"
    assert outcome(12.0, 30.0, 10.0) == "moves it" and outcome(-30.0, -12.0, 10.0) == "moves it"
    assert outcome(-5.0, 20.0, 10.0) == "inconclusive" and outcome(-20.0, 5.0, 10.0) == "inconclusive"
