"""The authors' teachers and their LunarLander: the converted networks against TensorFlow's own output, the
expert behind the oracle, the cell key, and the env's difference from v3 (harness/teachers/authors.py,
harness/authors_lander.py)."""

from __future__ import annotations

import hashlib
import json
import math
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from mlflow import MlflowClient

from harness.authors_lander import HEIGHT_RATIO, authors_shaping
from harness.config import RunConfig
from harness.envs import AUTHORS_LANDER
from harness.teachers.authors import AUTHORS_MODELS, WEIGHTS, authors_expert, manifest
from harness.teachers.base import FeedbackContext
from harness.teachers.config import TeacherConfig
from harness.teachers.factory import make_teacher
from harness.teachers.kinds import TeacherConfigError
from harness.teachers.oracle import OracleTeacher
from harness.teachers.schedule import RateSchedule
from tests.conftest import run_main

FIXTURE = Path(__file__).parent / "data" / "authors_oracles_tf.npz"
V3 = "LunarLanderContinuous-v3"


@pytest.mark.parametrize("env_id", ["Pendulum-v1", "MountainCarContinuous-v0", AUTHORS_LANDER])
def test_the_converted_networks_give_tensorflows_actions(env_id):
    """tests/data/authors_oracles_tf.npz holds TensorFlow's Oracle.predict (the mean of the clipped heads) of the
    SavedModels, run once by studies/derive/authors_oracles.py; the numpy networks must give the same to 1e-5."""
    model = AUTHORS_MODELS[env_id]
    with np.load(FIXTURE) as data:
        states, predict = data[f"{model}/states"], data[f"{model}/predict"]
    ours = authors_expert(env_id)(states)
    assert ours.shape == predict.shape and np.abs(ours - predict).max() < 1e-5
    # the fixture is not all saturated: some actions sit inside the bound, where the layers, not the clip, decide
    assert (np.abs(predict) < 0.99 * np.abs(predict).max()).any()


def test_lunarlanders_network_averages_ten_heads_and_the_manifest_matches_the_files():
    lander = authors_expert(AUTHORS_LANDER)
    assert lander.heads == 10 and authors_expert("Pendulum-v1").heads == 1
    obs = np.array([0.1, 0.6, -0.2, -0.3, 0.05, 0.0, 0.0, 0.0], np.float32)
    heads = lander.heads_of(obs)
    assert heads.shape == (10, 2) and np.ptp(heads, axis=0).max() > 0  # the heads disagree; the expert is their mean
    np.testing.assert_allclose(lander(obs), heads.mean(axis=0), atol=1e-7)
    record = manifest()
    assert record["commit"] == "a5a94b827ce89fd54fd0892a79f48b0d68f7d6c2" and "MIT" in record["license"]
    for entry in record["envs"].values():
        assert hashlib.sha256((WEIGHTS / entry["file"]).read_bytes()).hexdigest() == entry["sha256"]
    assert "Copyright (c) 2019 Jan Scholten" in (WEIGHTS / "LICENSE").read_text()


def test_the_authors_oracle_is_the_same_oracle_with_the_network_as_expert():
    """Same d, schedule, error model and random draws: only the expert differs."""
    env = gym.make(AUTHORS_LANDER)
    config = TeacherConfig(kind="oracle", expert="authors", error_rate=0.2).resolve(AUTHORS_LANDER)
    teacher = make_teacher(config, env.action_space, np.random.default_rng(3))
    span = env.action_space.high - env.action_space.low
    twin = OracleTeacher(authors_expert(AUTHORS_LANDER), config.resolution * span,
                         RateSchedule(config.amount, config.end, config.span), 0.2, "vector",
                         np.random.default_rng(3), act_dim=2)
    rng = np.random.default_rng(0)
    given = 0
    for k in range(300):
        obs = rng.uniform(-0.5, 0.5, 8).astype(np.float32)
        action = rng.uniform(-1, 1, 2).astype(np.float32)
        ctx = FeedbackContext(1, k, 0.0, ())
        a, b = teacher.feedback(obs, action, ctx), twin.feedback(obs, action, ctx)
        assert (a is None and b is None) or np.array_equal(a, b)
        assert teacher.last_was_error == twin.last_was_error
        given += a is not None
    assert 30 < given < 300 and teacher.name == "oracle"  # the schedule's coin at 0.3, the same draws


def test_the_expert_joins_the_cell_key_and_the_analytic_default_keeps_it():
    base = dict(agent="ppmp", env_id=V3, seed=0, episodes=5)
    plain = RunConfig(**base, teacher=TeacherConfig(kind="oracle")).cell_key()
    assert RunConfig(**base, teacher=TeacherConfig(kind="oracle", expert="analytic")).cell_key() == plain
    assert RunConfig(**base, teacher=TeacherConfig(kind="oracle", expert="authors")).cell_key() != plain


@pytest.mark.parametrize(("teacher", "env_id", "words"), [
    (TeacherConfig(kind="oracle", expert="autors"), V3, "did you mean authors?"),
    (TeacherConfig(kind="partial", expert="authors"), V3, "teaches as kind oracle"),
    (TeacherConfig(kind="oracle", expert="authors"), "InvertedPendulum-v5", "no oracle network"),
])
def test_a_bad_expert_is_one_line_naming_the_field(teacher, env_id, words):
    with pytest.raises(TeacherConfigError) as caught:
        teacher.resolve(env_id)
    assert caught.value.path == "teacher.expert" and words in str(caught.value) and "\n" not in str(caught.value)


def test_the_authors_lander_differs_from_v3_only_in_the_height_and_the_shaping_it_pays():
    """Same seed, same actions: every observation but the height equal, the height 2/3 of v3's, the same steps
    and ends; each reward v3's with the authors' shaping difference in place of v3's (gym 0.10.5's formula)."""
    ours, v3 = gym.make(AUTHORS_LANDER), gym.make(V3)
    rng = np.random.default_rng(5)
    for seed in range(3):
        a, _ = ours.reset(seed=seed)
        b, _ = v3.reset(seed=seed)
        assert math.isclose(a[1], b[1] * HEIGHT_RATIO, rel_tol=1e-6) and 0.9 < a[1] < 1.0 and 1.35 < b[1] < 1.45
        prev_ours, prev_v3 = authors_shaping(*_shaped(a)), _v3_shaping(b)
        while True:
            action = rng.uniform(-1, 1, 2).astype(np.float32)
            a, ra, ta, ua, _ = ours.step(action)
            b, rb, tb, ub, _ = v3.step(action)
            np.testing.assert_array_equal(np.delete(a, 1), np.delete(b, 1))
            assert math.isclose(a[1], b[1] * HEIGHT_RATIO, rel_tol=1e-5, abs_tol=1e-6)
            assert (ta, ua) == (tb, ub)
            now_ours, now_v3 = authors_shaping(*_shaped(a)), _v3_shaping(b)
            if ta:
                assert ra == rb and abs(ra) == 100  # a terminal step pays the same flat +-100
            else:
                assert math.isclose(ra - rb, (now_ours - prev_ours) - (now_v3 - prev_v3), abs_tol=1e-3)
            prev_ours, prev_v3 = now_ours, now_v3
            if ta or ua:
                break


def _shaped(obs: np.ndarray) -> tuple[float, ...]:
    return tuple(float(obs[i]) for i in (0, 1, 2, 3, 4, 6, 7))


def _v3_shaping(obs: np.ndarray) -> float:
    return authors_shaping(*_shaped(obs))  # the same potential; v3 feeds it v3's height


def test_ppmp_run_teaches_dcoach_with_the_authors_network_in_their_lander(store, tmp_path):
    res = run_main("run", "--agent", "dcoach", "--env", AUTHORS_LANDER, "--teacher", "oracle", "--expert", "authors",
                   "--episodes", "2", "--max-episode-steps", "60", "--eval-every", "0", "--tracking-uri", store,
                   "--json", cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    out = json.loads(res.stdout.strip().splitlines()[-1])
    run = MlflowClient(store).get_run(out["run_id"])
    assert run.data.tags["expert"] == "authors" and run.data.tags["env"] == AUTHORS_LANDER
    assert run.data.params["teacher.expert"] == "authors"


def test_the_authors_lunarlander_part_teaches_every_cell_with_their_network_in_their_env():
    """studies/results-lunarlander-authors.yaml, the record's part under the paper's conditions: 25 cells, every
    teacher the authors' network, every env theirs, no partial cells (the oracle cells are claim 7's)."""
    from harness.grid.spec import load_grid

    cells = load_grid(Path(__file__).parents[1] / "studies" / "results-lunarlander-authors.yaml").cells
    assert len(cells) == 25 and {c.config.env_id for c in cells} == {AUTHORS_LANDER}
    taught = [c for c in cells if c.run.teacher.kind != "none"]
    assert {c.run.teacher.kind for c in taught} == {"oracle"} and {c.run.teacher.expert for c in taught} == {"authors"}
    assert sorted({c.config.agent for c in cells}) == ["dcoach", "dcoach-authors", "ddpg-authors", "pmp", "ppmp"]
