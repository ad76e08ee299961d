"""Seeds batched in one process update exactly as each seed would alone."""

from __future__ import annotations

import copy

import gymnasium as gym
import numpy as np
import pytest
import torch

from agents.vectorized import BatchedActorCritic
from harness.config import RunConfig
from harness.loop import train, train_seeds
from harness.tracking import MemoryTracker
from tests.conftest import TINY
from tests.test_fused import filled as filled_agent

OBS = gym.spaces.Box(-1.0, 1.0, (3,), np.float32)
ACT = gym.spaces.Box(np.array([-2.0, -1.0], np.float32), np.array([2.0, 1.0], np.float32))
NETS = ["actor", "critic", "actor_target", "critic_target"]


def filled(name: str, seed: int, steps: int = 40):
    return filled_agent(name, seed, steps)


def assert_same_networks(a, b, names):
    for name in names:
        pairs = zip(getattr(a, name).named_parameters(), getattr(b, name).named_parameters(), strict=True)
        for (n, p), (_, q) in pairs:
            torch.testing.assert_close(p, q, atol=2e-6, rtol=1e-5, msg=f"{name}.{n}")


@pytest.mark.parametrize("name", ["ddpg", "pmp", "ppmp"])
def test_batched_update_equals_each_seed_alone(name):
    alone = [filled(name, 0), filled(name, 1), filled(name, 2)]
    together = [copy.deepcopy(a) for a in alone]
    batch = BatchedActorCritic(together)
    for _ in range(4):
        expected = [a.update() for a in alone]
        got = batch.update([True, True, True])
        for e, g in zip(expected, got, strict=True):
            assert set(e) == set(g)
            for k in e:
                assert g[k] == pytest.approx(e[k], rel=1e-4, abs=1e-6)
    nets = NETS + (["predictor"] if name == "ppmp" else [])
    for a, b in zip(alone, together, strict=True):
        assert_same_networks(a, b, nets)
        # acting reads the stacked weights: the same proposal from the same state
        obs = np.full(3, 0.2, np.float32)
        np.testing.assert_allclose(a.act_greedy(obs), b.act_greedy(obs), atol=1e-5)


def test_an_inactive_seed_is_left_exactly_as_it_was():
    alone = [filled("ppmp", 0), filled("ppmp", 1)]
    together = [copy.deepcopy(a) for a in alone]
    frozen = copy.deepcopy(alone[1])
    batch = BatchedActorCritic(together)
    alone[0].update()
    out = batch.update([True, False])
    assert out[1] == {} and out[0]
    assert_same_networks(alone[0], together[0], NETS + ["predictor"])
    assert_same_networks(frozen, together[1], NETS + ["predictor"])
    assert together[1].rng.bit_generator.state == frozen.rng.bit_generator.state  # it sampled nothing
    # and when it joins later, it steps as if it had been alone all along
    frozen.update()
    batch.update([False, True])
    assert_same_networks(frozen, together[1], NETS + ["predictor"])


def test_seed_batch_refuses_mixed_configs():
    with pytest.raises(ValueError, match="one kind with one config"):
        BatchedActorCritic([filled("ppmp", 0), filled("pmp", 1)])


# -- the lockstep loop ---------------------------------------------------------------------------
# Batched matmuls round differently from single ones, so over a few hundred updates the curves
# agree to float rounding only: compared with a small tolerance, not bit for bit.
CLOSE = {"rtol": 1e-3, "atol": 1e-2}


def cells(agent: str, env_id: str = "Pendulum-v1", seeds=(0, 1, 2), episodes: int = 3, steps: int = 50):
    over = {"hidden": [16, 16], "batch_size": 8} if agent == "dcoach" else dict(TINY)
    if agent == "ppmp":
        over.update(n_p=20, n_q=60)
    return [RunConfig(env_id, agent, seed=s, episodes=episodes, eval_every=episodes, eval_episodes=1,
                      max_episode_steps=steps, agent_overrides=over) for s in seeds]


@pytest.mark.parametrize("agent", ["ppmp", "ddpg", "dcoach"])
def test_seeds_in_lockstep_log_what_each_seed_logs_alone(agent):
    configs = cells(agent)
    vec_trackers = [MemoryTracker() for _ in configs]
    together = train_seeds([c.resolve() for c in configs], vec_trackers)
    for config, result, vt in zip(configs, together, vec_trackers, strict=True):
        at = MemoryTracker()
        alone = train(config.resolve(), at)
        np.testing.assert_allclose(result.train_returns, alone.train_returns, **CLOSE)
        assert vt.tags == at.tags and vt.params == at.params  # indistinguishable in schema
        assert set(vt.metrics) == set(at.metrics) and set(vt.artifacts) == set(at.artifacts)
        assert [s for s, _ in vt.metrics["train/return"]] == [1, 2, 3]


def test_lockstep_is_deterministic_and_seeds_differ():
    a = [r.train_returns for r in train_seeds([c.resolve() for c in cells("ppmp")])]
    b = [r.train_returns for r in train_seeds([c.resolve() for c in cells("ppmp")])]
    assert a == b
    assert a[0] != a[1]


def test_seeds_whose_episodes_end_at_different_times():
    """LunarLander episodes end when the lander crashes: seeds drift apart and finish apart."""
    configs = cells("pmp", "LunarLanderContinuous-v3", episodes=4, steps=120)
    together = train_seeds([c.resolve() for c in configs])
    lengths = [[r.steps for r in res.records] for res in together]
    assert len({sum(x) for x in lengths}) > 1  # the seeds really did run out of step
    for config, result in zip(configs, together, strict=True):
        np.testing.assert_allclose(result.train_returns, train(config.resolve()).train_returns, **CLOSE)


def test_train_seeds_refuses_cells_that_differ_in_more_than_the_seed():
    a, b = cells("ppmp", seeds=(0, 1))
    with pytest.raises(ValueError, match="differ only in their seed"):
        train_seeds([a.resolve(), RunConfig(b.env_id, "pmp", seed=1).resolve()])


@pytest.mark.slow
def test_vectorised_learning_curves_are_statistically_those_of_single_runs():
    """Pendulum, paper-size networks: the IQM of final returns of 4 lockstep seeds lies in the
    bootstrap 95% CI of the single-seed runs (and vice versa)."""
    from scipy.stats import bootstrap, trim_mean

    configs = [RunConfig("Pendulum-v1", "ddpg", seed=s, episodes=25, eval_every=0, checkpoint=False)
               for s in range(4)]

    def final(res) -> float:
        return float(np.mean(res.train_returns[-5:]))

    def iqm(x, axis=-1):
        return trim_mean(x, 0.25, axis=axis)

    vec = np.array([final(r) for r in train_seeds([c.resolve() for c in configs])])
    one = np.array([final(train(c.resolve())) for c in configs])
    for sample, other in ((one, vec), (vec, one)):
        ci = bootstrap((sample,), iqm, n_resamples=2000, random_state=0).confidence_interval
        assert ci.low - 1e-6 <= iqm(other) <= ci.high + 1e-6
