"""Fits of the teacher models recover the parameters they were simulated with; sessions are measured alike."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from harness.config import RunConfig
from harness.human.calibration import fatigue_curve, fit_fatigue, fit_quit, fit_steps, given_before, quit_bounds
from harness.human.feedback_stats import (
    EpisodeLog,
    StepTrace,
    TracingTeacher,
    quit_episode,
    run_lengths,
    trace_session,
    window_means,
)
from harness.human.session import FeedbackEvent, Session, config_to_dict
from harness.human.teach import human_config
from harness.loop import train
from harness.teachers.base import FeedbackContext
from harness.teachers.experts import EXPERTS
from harness.teachers.models import (
    DelayConfig,
    DelayTeacher,
    FatigueConfig,
    FatigueTeacher,
    LapsesConfig,
    LapsesTeacher,
    QuitConfig,
    QuitTeacher,
)
from harness.teachers.oracle import OracleTeacher
from harness.teachers.schedule import RateSchedule
from tests.conftest import TINY

PENDULUM = "Pendulum-v1"
D = np.array([0.5])  # 0.125 of Pendulum's range of 4


class Coin:
    """Feedback +1 with probability p on each step (a teacher that always has something to say, p of the time)."""

    name = "coin"
    last_was_error = False
    last_flips = 0

    def __init__(self, p: float, rng: np.random.Generator) -> None:
        self.p, self.rng = p, rng

    def feedback(self, obs, action, ctx):
        return np.ones(1, np.float32) if self.rng.random() < self.p else None


def simulate(teacher, returns: np.ndarray, steps: int = 200) -> EpisodeLog:
    """Drive a teacher through episodes of ``steps`` steps with the given training returns; log the shares."""
    shares = []
    for e, _ in enumerate(returns, start=1):
        given = sum(teacher.feedback(np.zeros(3), np.zeros(1), FeedbackContext(e, k, 0.0, tuple(returns[:e - 1])))
                    is not None for k in range(steps))
        shares.append(given / steps)
    return EpisodeLog(np.asarray(returns, np.float64), np.asarray(shares), np.full(len(returns), steps))


# -- per-episode statistics ----------------------------------------------------------------------------

def test_quit_episode_and_window_means_follow_the_quit_teachers_rule():
    assert quit_episode(np.array([0.2, 0.0, 0.1, 0.0, 0.0])) == 4
    assert quit_episode(np.array([0.2, 0.0, 0.1])) is None
    assert quit_episode(np.zeros(3)) == 1
    m = window_means(np.array([1.0, 3.0, 5.0, 7.0]), 2)
    assert np.isnan(m[:2]).all() and list(m[2:]) == [2.0, 4.0]  # during episode 3: mean of episodes 1-2


@pytest.mark.parametrize("initial, half_life", [(0.5, 1500.0), (0.3, 400.0), (0.8, 6000.0)])
def test_fatigue_fit_recovers_the_half_life_of_a_fatigue_teacher(initial, half_life):
    rng = np.random.default_rng(1)
    teacher = FatigueTeacher(Coin(initial, np.random.default_rng(2)), FatigueConfig(half_life), rng)
    log = simulate(teacher, np.zeros(60))
    fit = fit_fatigue(log)
    assert fit.episodes == 60 and fit.initial == pytest.approx(initial, abs=0.06)
    assert fit.half_life == pytest.approx(half_life, rel=0.2)
    # the fitted curve is the model's factor at the events given so far
    assert np.allclose(fatigue_curve(given_before(log), fit.initial, fit.half_life)[0], fit.initial)


def test_fatigue_fit_uses_only_the_episodes_before_the_teacher_quit():
    shares = np.r_[0.5 * 0.5 ** (np.arange(20) * 100 / 800), np.zeros(30)]  # N_i = 200 * sum of shares... exact
    log = EpisodeLog(np.zeros(50), shares, np.full(50, 200))
    fit = fit_fatigue(log)
    assert fit.episodes == 20
    exact = EpisodeLog(np.zeros(20), shares[:20], np.full(20, 200))
    assert fit == fit_fatigue(exact)


@pytest.mark.parametrize("threshold, window", [(-300.0, 1), (-250.0, 3)])
def test_quit_fit_recovers_the_threshold_of_quit_teachers(threshold, window):
    rng = np.random.default_rng(3)
    logs = []
    for run in range(24):
        tau = rng.uniform(5, 30)
        returns = -1200 + 1100 * (1 - np.exp(-np.arange(1, 81) / tau)) + rng.normal(0, 60, 80)
        logs.append(simulate(QuitTeacher(Coin(0.4, np.random.default_rng(run)), QuitConfig(threshold, window)),
                             returns, steps=50))
    fit = fit_quit(logs, window)
    assert fit.runs == 24 and fit.consistent == 24  # every simulated run obeys the rule
    bounds = [quit_bounds(log, window) for log in logs]
    assert max(b.low for b in bounds) < threshold <= min(b.high for b in bounds)
    assert fit.threshold == pytest.approx(threshold, abs=40)


def test_a_run_that_never_quit_bounds_the_threshold_from_below_only():
    log = EpisodeLog(np.array([-900.0, -500.0, -100.0]), np.array([0.3, 0.2, 0.1]))
    b = quit_bounds(log, 1)
    assert (b.low, b.high, b.quit_at) == (-500.0, np.inf, None)


# -- per-step statistics -------------------------------------------------------------------------------

def pendulum_states(rng: np.random.Generator, n: int) -> np.ndarray:
    theta = rng.uniform(-np.pi, np.pi, n)
    return np.stack([np.cos(theta), np.sin(theta), rng.uniform(-8, 8, n)], 1).astype(np.float32)


def drive(tracer: TracingTeacher, episodes: int, steps: int, rng: np.random.Generator) -> StepTrace:
    for e in range(1, episodes + 1):
        for k, obs in enumerate(pendulum_states(rng, steps)):
            tracer.feedback(obs, rng.uniform(-2, 2, 1).astype(np.float32), FeedbackContext(e, k))
    return tracer.trace


def oracle(rng: np.random.Generator, amount: float = 1.0, d: np.ndarray = D) -> OracleTeacher:
    return OracleTeacher(EXPERTS[PENDULUM], d, RateSchedule(amount, 1e9, 1.0), 0.0, "vector", rng, act_dim=1)


@pytest.mark.parametrize("k", [0, 6, 11])
def test_step_fit_finds_the_delay_of_a_delay_teacher(k):
    inner = DelayTeacher(oracle(np.random.default_rng(4), 0.5), DelayConfig(k, k), np.random.default_rng(5))
    trace = drive(TracingTeacher(inner, EXPERTS[PENDULUM], D, 1), 20, 200, np.random.default_rng(6))
    fit = fit_steps([trace], max_lag=15)
    assert fit.delay == k and fit.agreement[k] == 1.0
    assert max(a for i, a in enumerate(fit.agreement) if i != k) < 0.8


def test_step_fit_measures_the_lapse_chain_and_its_burst_lengths():
    inner = LapsesTeacher(oracle(np.random.default_rng(7), d=np.zeros(1)), LapsesConfig(on=0.9, off=0.8),
                          np.random.default_rng(8))
    # the oracle always speaks (amount 1, d = 0), so "given" tracks attention
    trace = drive(TracingTeacher(inner, EXPERTS[PENDULUM], np.zeros(1), 1), 60, 200, np.random.default_rng(9))
    fit = fit_steps([trace])
    assert fit.steps == 12_000
    assert fit.on == pytest.approx(0.9, abs=0.015) and fit.off == pytest.approx(0.8, abs=0.02)
    ep, given, _, _ = trace.arrays()
    bursts = run_lengths(given, ep, True)
    assert bursts.size > 500 and bursts.mean() == pytest.approx(1 / (1 - 0.9), rel=0.12)


def test_a_recorded_session_gives_the_same_statistics_as_the_teacher_that_recorded_it():
    """A 'participant' that is a delay+lapses oracle: its session, replayed and traced, measures as it did live."""
    cfg = human_config(RunConfig(env_id=PENDULUM, agent="ppmp", seed=2, episodes=3, agent_overrides=dict(TINY),
                                 max_episode_steps=60, eval_every=0))
    inner = LapsesTeacher(DelayTeacher(oracle(np.random.default_rng(10), 0.6), DelayConfig(4, 4),
                                       np.random.default_rng(11)), LapsesConfig(0.85, 0.7), np.random.default_rng(12))
    live = TracingTeacher(inner, EXPERTS[PENDULUM], D, 1)
    original = train(cfg.resolve(), teacher=live)
    ep, given, h, _ = live.trace.arrays()
    steps = [k for e in range(1, 4) for k in range(int((ep == e).sum()))]
    events = [FeedbackEvent(int(ep[i]), steps[i], tuple(h[i]), steps[i] / 20.0) for i in np.flatnonzero(given)]
    session = Session("sim", config_to_dict(cfg), 1, events, original.train_returns)
    trace, returns = trace_session(Session.from_json(session.to_json()))
    assert returns == original.train_returns
    assert trace.given == live.trace.given
    assert dataclasses.asdict(fit_steps([trace])) == dataclasses.asdict(fit_steps([live.trace]))
    assert fit_steps([trace]).delay == 4


def test_finite_mean_is_nan_only_where_no_trace_has_a_value():
    import warnings

    from harness.human.calibration import finite_mean

    values = np.array([[1.0, np.nan, np.nan], [3.0, 4.0, np.nan]])
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # np.nanmean warns on the all-NaN column; this must not
        out = finite_mean(values)
    np.testing.assert_array_equal(out[:2], [2.0, 4.0])
    assert np.isnan(out[2])
