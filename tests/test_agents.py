"""PPMP, PMP, D-COACH and DDPG behind the common interface."""

from __future__ import annotations

import dataclasses

import gymnasium as gym
import numpy as np
import pytest
import torch

from agents import make_agent, resolve_config
from agents.base import Proposal, Transition
from agents.ppmp import PREDICTOR, Q_FILTER, STANDBY
from agents.selector import selector_gain
from harness.config import RunConfig
from harness.envs import PAPER_ENVS
from harness.loop import train
from harness.tracking import MemoryTracker
from tests.conftest import TINY

ALL = ["ppmp", "pmp", "ddpg", "ddpg-authors", "dcoach"]
OBS = gym.spaces.Box(-1.0, 1.0, (3,), np.float32)
ACT = gym.spaces.Box(np.array([-2.0, -1.0], np.float32), np.array([2.0, 1.0], np.float32))


def tiny_overrides(name: str) -> dict:
    return {"hidden": [16, 16], "batch_size": 8} if name == "dcoach" else dict(TINY)


def test_paper_defaults():
    c = resolve_config("ppmp")
    assert (c.heads, c.n_p, c.n_q, c.buffer_corrections, c.batch_size, c.buffer_size) == \
        (10, 1500, 4000, 1600, 64, 10**6)
    assert (c.lr_actor, c.lr_critic, c.lr_predictor, c.tau, c.gamma) == (1e-4, 2e-3, 2e-4, 0.003, 0.99)
    assert (c.ou_sigma, c.ou_theta, c.ou_dt, c.c_s, c.resolution, c.predictor_sigma, c.sigma_hh) == \
        (0.3, 0.15, 0.01, 0.5, 0.125, 0.025, 1e-8)
    assert c.hidden == (400, 300) and resolve_config("pmp").use_predictor is False
    d, a = resolve_config("ddpg"), resolve_config("ddpg-authors")
    assert (d.lr_critic, d.tau) == (2e-3, 0.003) and (a.lr_critic, a.tau) == (1e-3, 1e-3)
    assert dataclasses.is_dataclass(c) and c.__dataclass_params__.frozen


def test_k_heads_shapes_and_spread():
    # Lillicrap's init: its biases make the heads differ even at s = 0 (the authors' zero biases do not).
    agent = make_agent("ppmp", OBS, ACT, rng=np.random.default_rng(0), init="lillicrap", **TINY)
    obs = np.zeros(3, np.float32)
    heads = agent._policy_heads(obs)
    assert heads.shape == (10, 2)
    assert np.all(heads >= ACT.low) and np.all(heads <= ACT.high)
    assert np.ptp(heads, axis=0).min() > 0  # the heads differ from the start
    batch = torch.zeros(5, 3)
    assert agent.actor(batch).shape == (5, 10, 2)
    assert agent.predictor(batch).shape == (5, 2)


def test_head_stored_with_each_transition_is_the_one_used_in_the_critic_target():
    # Lillicrap's init, so that the heads' targets differ clearly at s = 0 (head bookkeeping, not init, is tested).
    agent = make_agent("ppmp", OBS, ACT, rng=np.random.default_rng(1), init="lillicrap", **TINY)
    obs = np.zeros(3, np.float32)
    used = []
    for _ in range(6):
        agent.reset_episode()
        used.append(agent.head)
        for _ in range(3):
            p = agent.propose(obs)
            agent.observe(Transition(obs, p.action, 0.0, obs, False, False, None, p))
    stored = agent.buffer.head[: len(agent.buffer)]
    assert list(stored) == [h for h in used for _ in range(3)]
    assert len(set(used)) > 1
    # The target computed by the agent equals the one built by hand from each row's own head.
    batch = agent.buffer.sample(16, np.random.default_rng(5))
    with torch.no_grad():
        all_heads = agent.actor_target(batch["next_obs"])
        own = all_heads[torch.arange(16), batch["head"]]
        expected = batch["reward"] + 0.99 * (1 - batch["done"]) * agent.critic_target(batch["next_obs"], own)
        wrong = all_heads[torch.arange(16), (batch["head"] + 1) % 10]
        other = batch["reward"] + 0.99 * agent.critic_target(batch["next_obs"], wrong)
    torch.testing.assert_close(agent.td_target(batch), expected)
    assert not torch.allclose(agent.td_target(batch), other)


def test_ppmp_stages_follow_n_p_and_n_q():
    agent = make_agent("ppmp", OBS, ACT, rng=np.random.default_rng(2), n_p=5, n_q=12, **TINY)
    obs = np.zeros(3, np.float32)
    stages = []
    for k in range(15):
        p = agent.propose(obs)
        stages.append(p.info["stage"])
        h = np.array([1.0, 0.0], np.float32) if k % 3 == 0 else None  # every third step corrected
        a = agent.correct(p, h)
        agent.observe(Transition(obs, a, 0.0, obs, False, False, h, p))
    # 5 uncorrected samples are reached after step 7 (steps 1, 2, 4, 5, 7 uncorrected)
    assert stages[:8] == [STANDBY] * 8
    assert stages[8:12] == [PREDICTOR] * 4 and stages[12:] == [Q_FILTER] * 3
    pmp = make_agent("pmp", OBS, ACT, rng=np.random.default_rng(2), n_p=0, n_q=0, **TINY)
    assert pmp.stage() == STANDBY


def test_q_filter_picks_the_action_the_critic_values_more():
    agent = make_agent("ppmp", OBS, ACT, rng=np.random.default_rng(3), **TINY)
    obs = torch.zeros(1, 3)
    cands = np.array([[-2.0, -1.0], [2.0, 1.0]], np.float32)
    q = agent.q_filter(obs, cands)
    with torch.no_grad():
        direct = agent.critic(obs.expand(2, -1), torch.as_tensor(cands)).view(-1).numpy()
    np.testing.assert_allclose(q, direct, rtol=1e-5)


def test_selector_in_the_agent_moves_the_action_towards_h_and_fills_b_c():
    agent = make_agent("ppmp", OBS, ACT, rng=np.random.default_rng(4), **TINY)
    obs = np.zeros(3, np.float32)
    p = Proposal(np.array([0.0, 0.0], np.float32), obs)
    a = agent.correct(p, np.array([1.0, 0.0], np.float32))
    assert a[0] > 0.5  # at least c_o = 2 d = 0.25 x range = 1.0 with the paper offset
    assert a[1] > 0  # the paper's offset also moves the other channel (1 c_o^T)
    assert len(agent.corrections) == 1
    np.testing.assert_allclose(agent.corrections.action[0], a)
    diag = make_agent("ppmp", OBS, ACT, rng=np.random.default_rng(4), offset_mode="diagonal", **TINY)
    h = np.array([1.0, 0.0])
    b = diag.correct(p, h.astype(np.float32))
    g = selector_gain(diag.policy_covariance(obs), 1e-8)
    span = ACT.high - ACT.low
    by_hand = np.clip(p.action + (g * (0.5 * span)[None, :] + np.diag(0.25 * span)) @ h, ACT.low, ACT.high)
    np.testing.assert_allclose(b, by_hand, rtol=1e-5)
    assert abs(b[1]) < 0.1 * abs(a[1])  # no offset leaks into channel 1, only G's off-diagonal
    assert agent.correct(p, None) is p.action


def test_dcoach_learns_from_corrections_and_executes_its_own_action():
    space = gym.spaces.Box(-2.0, 2.0, (1,), np.float32)
    obs_space = gym.spaces.Box(-1.0, 1.0, (1,), np.float32)
    agent = make_agent("dcoach", obs_space, space, rng=np.random.default_rng(0), hidden=[16, 16], lr=1e-2)
    obs = np.array([0.5], np.float32)
    before = agent.act_greedy(obs)[0]
    for _ in range(30):
        p = agent.propose(obs)
        h = np.array([1.0], np.float32)
        assert agent.correct(p, h) is p.action
        tgt = agent.target(p.action, h)
        assert tgt[0] == pytest.approx(min(p.action[0] + 2.0, 2.0), abs=1e-5)  # e = 1 normalised = half range
        agent.observe(Transition(obs, p.action, 0.0, obs, False, False, h, p))
        agent.update()
    assert agent.act_greedy(obs)[0] > before + 1.0


@pytest.mark.parametrize("agent", ["ppmp", "pmp", "ddpg", "dcoach"])
@pytest.mark.parametrize("env_id", PAPER_ENVS)
def test_smoke_every_agent_on_every_env_logs_every_metric(agent, env_id):
    tracker = MemoryTracker()
    over = tiny_overrides(agent)
    if agent == "ppmp":
        over.update(n_p=10, n_q=30)  # reach all three stages within the budget
    result = train(RunConfig(env_id, agent, seed=0, episodes=2, eval_every=1, eval_episodes=1,
                             max_episode_steps=40, agent_overrides=over, checkpoint=False).resolve(), tracker)
    assert len(result.records) == 2
    for key in ["train/return", "eval/return", "feedback/rate", "feedback/count", "feedback/cumulative",
                "feedback/errors", "env/steps"]:
        assert len(tracker.metrics[key]) == 2, key
    if agent in ("ppmp", "pmp", "dcoach"):
        assert tracker.history("feedback/cumulative")[-1] > 0
    if agent == "ppmp":
        assert "loss/predictor" in tracker.metrics and "selector/gain" in tracker.metrics
    if agent == "dcoach":
        assert tracker.tags["teacher"] == "oracle"


@pytest.mark.parametrize("agent", ["ppmp", "pmp", "ddpg", "dcoach"])
def test_determinism_for_every_agent(agent):
    def go(seed):
        over = tiny_overrides(agent)
        if agent == "ppmp":
            over.update(n_p=20, n_q=60)
        cfg = RunConfig("Pendulum-v1", agent, seed=seed, episodes=3, eval_every=3, eval_episodes=1,
                        max_episode_steps=40, agent_overrides=over, checkpoint=False)
        r = train(cfg.resolve())
        return r.train_returns + [v for _, v in r.eval_returns]

    assert go(5) == go(5)
    assert go(5) != go(6)


def test_dcoach_runs_with_d_zero_and_ppmp_with_paper_d():
    assert RunConfig("Pendulum-v1", "dcoach").filled_teacher().resolution == 0.0
    assert RunConfig("Pendulum-v1", "ppmp").filled_teacher().resolution == 0.125
    assert RunConfig("Pendulum-v1", "ddpg").filled_teacher().kind == "none"


def test_checkpoint_roundtrip_restores_the_policy():
    a = make_agent("ppmp", OBS, ACT, rng=np.random.default_rng(0), **TINY)
    b = make_agent("ppmp", OBS, ACT, rng=np.random.default_rng(1), **TINY)
    obs = np.full(3, 0.3, np.float32)
    assert not np.allclose(a.act_greedy(obs), b.act_greedy(obs))
    b.load_state_dict(a.state_dict(include_optimizers=False))
    np.testing.assert_allclose(a.act_greedy(obs), b.act_greedy(obs))
    assert "predictor" in a.state_dict() and "predictor_opt" not in a.state_dict(include_optimizers=False)


@pytest.mark.parametrize("hidden", [(16, 12), (8,), (16, 12, 6)])
def test_q_many_equals_the_critic_on_each_pair(hidden):
    from agents.networks import Critic

    critic = Critic(3, 2, torch.Generator().manual_seed(0), hidden)
    obs = torch.randn(5, 3, generator=torch.Generator().manual_seed(1))
    actions = torch.randn(5, 4, 2, generator=torch.Generator().manual_seed(2))
    many = critic.q_many(critic.state_features(obs), actions)
    pairwise = critic(obs.repeat_interleave(4, 0), actions.reshape(-1, 2)).view(5, 4, 1)
    torch.testing.assert_close(many, pairwise)
