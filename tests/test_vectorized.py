"""Seeds batched in one process update exactly as each seed would alone."""

from __future__ import annotations

import copy

import gymnasium as gym
import numpy as np
import pytest
import torch

from agents import make_agent
from agents.base import Transition
from agents.vectorized import BatchedActorCritic
from tests.conftest import TINY

OBS = gym.spaces.Box(-1.0, 1.0, (3,), np.float32)
ACT = gym.spaces.Box(np.array([-2.0, -1.0], np.float32), np.array([2.0, 1.0], np.float32))
NETS = ["actor", "critic", "actor_target", "critic_target"]


def filled(name: str, seed: int, steps: int = 40):
    agent = make_agent(name, OBS, ACT, rng=np.random.default_rng(seed), **TINY)
    rng = np.random.default_rng(100 + seed)
    for k in range(steps):
        obs = rng.uniform(-1, 1, 3).astype(np.float32)
        proposal = agent.propose(obs)
        h = np.array([1.0, -1.0], np.float32) if k % 2 else None
        action = agent.correct(proposal, h)
        agent.observe(Transition(obs, action, float(rng.normal()), rng.uniform(-1, 1, 3).astype(np.float32),
                                 bool(k % 7 == 0), False, h, proposal))
    return agent


def assert_same_networks(a, b, names):
    for name in names:
        for (n, p), (_, q) in zip(getattr(a, name).named_parameters(), getattr(b, name).named_parameters()):
            torch.testing.assert_close(p, q, atol=2e-6, rtol=1e-5, msg=f"{name}.{n}")


@pytest.mark.parametrize("name", ["ddpg", "pmp", "ppmp"])
def test_batched_update_equals_each_seed_alone(name):
    alone = [filled(name, 0), filled(name, 1), filled(name, 2)]
    together = [copy.deepcopy(a) for a in alone]
    batch = BatchedActorCritic(together)
    for _ in range(4):
        expected = [a.update() for a in alone]
        got = batch.update([True, True, True])
        for e, g in zip(expected, got):
            assert set(e) == set(g)
            for k in e:
                assert g[k] == pytest.approx(e[k], rel=1e-4, abs=1e-6)
    nets = NETS + (["predictor"] if name == "ppmp" else [])
    for a, b in zip(alone, together):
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
