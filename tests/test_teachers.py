"""The synthetic oracle: experts good enough, feedback rule, schedule, error models, CRN."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from harness.envs import make_env
from harness.teachers import FeedbackContext, OracleTeacher, RateSchedule, TeacherConfig, make_teacher
from harness.teachers.experts import EXPERTS, PARTIAL_EXPERTS
from harness.teachers.oracle import oracle_feedback
from harness.teachers.schedule import rate


def roll_out(env_id: str, expert, episodes: int = 20):
    env = make_env(env_id)
    returns, landed = [], 0
    for ep in range(episodes):
        obs, _ = env.reset(seed=1000 + ep)
        total = 0.0
        while True:
            obs, r, term, trunc, _ = env.step(expert(obs))
            total += float(r)
            if term or trunc:
                if env_id.startswith("LunarLander") and term and not env.unwrapped.lander.awake:
                    landed += 1
                break
        returns.append(total)
    env.close()
    return float(np.mean(returns)), landed


@pytest.mark.parametrize("env_id, threshold", [("Pendulum-v1", -200.0), ("MountainCarContinuous-v0", 90.0),
                                               ("LunarLanderContinuous-v3", 200.0)])
def test_expert_mean_return_over_20_episodes(env_id, threshold):
    mean, _ = roll_out(env_id, EXPERTS[env_id])
    assert mean > threshold


def test_partial_lunar_lander_flies_but_never_lands():
    mean, landed = roll_out("LunarLanderContinuous-v3", PARTIAL_EXPERTS["LunarLanderContinuous-v3"])
    assert landed == 0
    full_mean, full_landed = roll_out("LunarLanderContinuous-v3", EXPERTS["LunarLanderContinuous-v3"], 5)
    assert full_landed == 5 and mean < full_mean - 100  # leaves the landing for the agent to learn
    assert mean > -100  # but it flies: no crash, no drifting off


def test_feedback_rule_respects_resolution():
    d = np.array([0.5, 0.5])
    h = oracle_feedback(np.array([1.0, 0.0]), np.array([0.0, 0.2]), d)
    np.testing.assert_array_equal(h, [1.0, 0.0])  # second channel within d
    h = oracle_feedback(np.array([-1.0, 1.0]), np.array([0.0, 0.0]), d)
    np.testing.assert_array_equal(h, [-1.0, 1.0])


def test_schedule_matches_reference_formula():
    s = RateSchedule(0.3, 50, 40)
    assert s(0) == pytest.approx(0.3) and s(10) == pytest.approx(0.3)
    assert s(30) == pytest.approx(0.3 * 20 / 40) and s(50) == 0.0 and s(80) == 0.0
    assert rate(5, 0.3, 100, 90) == pytest.approx(0.3)


def constant_expert(value):
    return lambda obs: np.array(value, dtype=np.float32)


@pytest.mark.parametrize("model, act_dim", [("vector", 1), ("vector", 2), ("per_dim", 1), ("per_dim", 2)])
def test_realised_error_rate_within_0_02(model, act_dim):
    eps = 0.2
    teacher = OracleTeacher(constant_expert([1.0] * act_dim), 0.1, RateSchedule(1.0, 1e9, 1.0), eps, model,
                            np.random.default_rng(7), act_dim=act_dim)
    events = flips = components = 0
    action = np.zeros(act_dim, np.float32)
    while events < 10_000:
        h = teacher.feedback(None, action, FeedbackContext(1, 0))
        assert h is not None
        events += 1
        if model == "vector":
            flips += teacher.last_was_error
            assert teacher.last_was_error == bool((h < 0).all())
        else:
            flips += teacher.last_flips
            components += act_dim
    realised = flips / (events if model == "vector" else components)
    assert abs(realised - eps) < 0.02


def test_realised_feedback_probability_follows_schedule():
    schedule = RateSchedule(0.3, 50, 40)
    teacher = OracleTeacher(constant_expert([1.0]), 0.1, schedule, 0.0, "vector", np.random.default_rng(3), 1)
    for episode in (1, 21, 31, 45, 60):
        given = sum(teacher.feedback(None, np.zeros(1, np.float32), FeedbackContext(episode, k)) is not None
                    for k in range(20_000))
        assert abs(given / 20_000 - schedule(episode - 1)) < 0.01


def test_teachers_with_one_seed_make_the_same_coin_flips_whatever_the_actions():
    """Common random numbers: the teacher's draws do not depend on the agent's actions."""
    space = gym.spaces.Box(-2.0, 2.0, (1,), np.float32)
    cfg = TeacherConfig(error_rate=0.3).resolve("Pendulum-v1")
    a = make_teacher(cfg, space, np.random.default_rng(11))
    b = make_teacher(cfg, space, np.random.default_rng(11))
    obs = np.array([1.0, 0.0, 0.0], np.float32)
    rng = np.random.default_rng(0)
    for k in range(500):
        a.feedback(obs, rng.uniform(-2, 2, 1).astype(np.float32), FeedbackContext(1, k))
        b.feedback(obs, np.zeros(1, np.float32), FeedbackContext(1, k))
        assert a.rng.bit_generator.state == b.rng.bit_generator.state


def test_resolution_is_an_eighth_of_the_action_range_and_zero_for_agents_without_d():
    assert TeacherConfig().filled("Pendulum-v1").resolution == 0.125
    assert TeacherConfig().filled("Pendulum-v1", assumes_resolution=False).resolution == 0.0
    space = gym.spaces.Box(-2.0, 2.0, (1,), np.float32)
    t = make_teacher(TeacherConfig().resolve("Pendulum-v1"), space, np.random.default_rng(0))
    assert t.d[0] == pytest.approx(0.5)


@pytest.mark.parametrize("kwargs, message", [
    ({"kind": "wizard"}, "unknown teacher"),
    ({"error_rate": 1.5}, "error_rate: expected a number in [0, 1], got 1.5"),
    ({"error_model": "gaussian"}, "unknown error model"),
])
def test_bad_teacher_config_names_the_problem(kwargs, message):
    with pytest.raises(ValueError, match=message.replace("[", r"\[").replace("]", r"\]")):
        TeacherConfig(**kwargs).validate("Pendulum-v1")
