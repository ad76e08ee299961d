"""D-COACH's switches (the cited code's choices), each against a hand computation."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest
import torch
from torch import nn

from agents.base import Transition
from agents.dcoach import AUTHORS_DCOACH, DCOACHConfig, corrected_target, is_correction, replay_batch_size
from agents.registry import make_agent, resolve_config
from harness.config import RunConfig
from harness.loop import train
from harness.tracking import MemoryTracker
from tests.conftest import run_main

ACT = gym.spaces.Box(np.array([-2.0, 0.0], np.float32), np.array([2.0, 1.0], np.float32))
OBS = gym.spaces.Box(-1.0, 1.0, (3,), np.float32)
TINY = {"hidden": [8, 8]}


def agent(seed: int = 0, **over):
    return make_agent("dcoach", OBS, ACT, rng=np.random.default_rng(seed), **{**TINY, **over})


def step(a, obs: np.ndarray, h: np.ndarray | None) -> dict[str, float]:
    """One propose -> observe -> update cycle; the executed action is the proposal (D-COACH)."""
    p = a.propose(obs)
    a.observe(Transition(obs, p.action, 0.0, obs, False, False, h, p))
    return a.update()


def fill(a, n: int, rng: np.random.Generator) -> None:
    """n stored corrections straight into the buffer (no training), for the replay tests."""
    for _ in range(n):
        a.buffer.add(rng.uniform(-1, 1, 3).astype(np.float32), np.array([0.5, 0.5], np.float32), 0.0,
                     np.zeros(3, np.float32), False)


def test_target_is_clip_of_action_plus_e_h_in_normalised_units():
    a = agent(error_magnitude=0.3)
    # channel 0: range [-2, 2], a = 1.5 -> 0.75 normalised; channel 1: range [0, 1], a = 0.2 -> -0.6
    tgt = a.target(np.array([1.5, 0.2], np.float32), np.array([1.0, -1.0], np.float32))
    # 0.75 + 0.3 = 1.05 clips at 1 -> 2.0; -0.6 - 0.3 = -0.9 -> 0.5 + 0.5 * -0.9 = 0.05
    np.testing.assert_allclose(tgt, [2.0, 0.05], atol=1e-6)
    np.testing.assert_allclose(corrected_target([0.2, -0.95], [-1, -1], 1.0), [-0.8, -1.0], atol=1e-7)


@pytest.mark.parametrize(("stored", "batch", "min_fill", "partial", "n"), [
    (0, 32, 0, False, 0), (31, 32, 0, False, 0), (32, 32, 0, False, 32), (500, 32, 0, False, 32),  # default
    (50, 100, 50, True, 0), (51, 100, 50, True, 13), (99, 100, 50, True, 25), (100, 100, 50, True, 100),
    (1000, 100, 50, True, 100), (3, 100, 0, True, 1), (60, 100, 50, False, 0),  # cited: len // 4 + 1 below 100
])
def test_replay_batch_size(stored, batch, min_fill, partial, n):
    assert replay_batch_size(stored, batch, min_fill, partial) == n


def replay_steps(a, episodes: list[int]) -> list[tuple[int, int]]:
    """(episode, 1-based step) of every periodic replay, over episodes of the given lengths, no feedback."""
    hits = []
    for ep, length in enumerate(episodes, start=1):
        a.reset_episode()
        for k in range(1, length + 1):
            if "loss/replay" in step(a, np.zeros(3, np.float32), None):
                hits.append((ep, k))
    return hits


def test_periodic_replay_on_the_global_clock_and_on_the_episode_clock():
    rng = np.random.default_rng(1)
    glob = agent(batch_size=2, replay_every=10)
    fill(glob, 4, rng)
    # env steps 10 and 20 of the run: episode 1 has 7 steps, so step 10 is episode 2's third
    assert replay_steps(glob, [7, 7, 7]) == [(2, 3), (3, 6)]
    epi = agent(batch_size=2, replay_every=10, replay_episode_clock=True)
    fill(epi, 4, rng)
    # the cited code: t % 10 == 0 with t = 0, 1, ... in each episode -> steps 1, 11, 21 of every episode
    assert replay_steps(epi, [7, 12, 21]) == [(1, 1), (2, 1), (2, 11), (3, 1), (3, 11), (3, 21)]


def test_replay_on_correction_draws_before_the_correction_joins_and_respects_min_fill():
    h = np.array([1.0, 0.0], np.float32)
    obs = np.full(3, 0.1, np.float32)
    a = agent(batch_size=100, partial_batch=True, min_fill=2, replay_on_correction=True, replay_every=10**6)
    seen = []
    for _ in range(5):
        losses = step(a, obs, h)
        seen.append(("loss/replay_correction" in losses, len(a.buffer)))
    # the buffer holds 0, 1, 2, 3, 4 corrections when each replay is due; more than 2 replays
    assert seen == [(False, 1), (False, 2), (False, 3), (True, 4), (True, 5)]
    assert all("loss/policy" in step(a, obs, h) for _ in range(2))
    off = agent(batch_size=1, replay_every=10**6)
    assert not any("loss/replay_correction" in step(off, obs, h) for _ in range(5))


def test_buffer_cleared_after_an_episode_without_feedback_and_not_after_one_with():
    h = np.array([1.0, -1.0], np.float32)
    obs = np.zeros(3, np.float32)
    a = agent(batch_size=1, replay_every=1, clear_after_silent_episode=True)
    a.reset_episode()  # episode 1: two corrections
    assert "loss/replay" in step(a, obs, h) and "loss/replay" in step(a, obs, None)
    a.reset_episode()  # episode 2 follows one with feedback: kept
    assert len(a.buffer) == 1
    step(a, obs, np.zeros(2, np.float32))  # an all-zero h is no feedback: episode 2 is silent
    assert len(a.buffer) == 1
    a.reset_episode()  # episode 3 follows a silent one: emptied, and no replays all episode
    assert len(a.buffer) == 0
    losses = [step(a, obs, h), step(a, obs, None), step(a, obs, h)]
    assert len(a.buffer) == 2 and all("loss/replay" not in x for x in losses)
    assert all("loss/policy" in x for x in losses[::2])  # each correction still trains once
    a.reset_episode()  # episode 4 follows one with feedback: kept, replays again
    assert len(a.buffer) == 2 and "loss/replay" in step(a, obs, None)

    keep = agent(batch_size=1, replay_every=1)  # the switch off: never cleared
    keep.reset_episode()
    step(keep, obs, h)
    keep.reset_episode()
    keep.reset_episode()
    assert len(keep.buffer) == 1 and "loss/replay" in step(keep, obs, None)


def test_all_zero_h_is_exactly_no_feedback():
    assert not is_correction(None) and not is_correction(np.zeros(2)) and is_correction(np.array([0.0, -1.0]))
    rng = np.random.default_rng(3)
    with_zero, with_none = agent(seed=4, batch_size=2, replay_every=3), agent(seed=4, batch_size=2, replay_every=3)
    for a in (with_zero, with_none):
        a.reset_episode()
    for i in range(12):
        obs = rng.uniform(-1, 1, 3).astype(np.float32)
        h = np.array([1.0, -1.0], np.float32) if i % 4 == 0 else None
        lz = step(with_zero, obs, np.zeros(2, np.float32) if h is None else h)
        ln = step(with_none, obs, h)
        assert lz == ln
        assert ("loss/policy" in lz) == (h is not None)
    assert len(with_zero.buffer) == len(with_none.buffer) == 3
    for p, q in zip(with_zero.policy.parameters(), with_none.policy.parameters(), strict=True):
        assert torch.equal(p, q)


def test_sgd_step_and_loss_factor_by_hand():
    a = agent(optimizer="sgd", lr=0.05, loss_factor=0.5)
    assert type(a.opt) is torch.optim.SGD
    group = a.opt.param_groups[0]
    assert group["lr"] == 0.05 and group["momentum"] == 0
    assert type(agent().opt) is torch.optim.Adam and agent().opt.param_groups[0]["lr"] == 3e-4
    obs = np.array([0.3, -0.2, 0.5], np.float32)
    h = np.array([1.0, 1.0], np.float32)
    p = a.propose(obs)
    tgt_norm = corrected_target((p.action - [0.0, 0.5]) / [2.0, 0.5], h, 1.0)
    before = [x.detach().clone() for x in a.policy.parameters()]
    # by hand: loss = 0.5 * mean over channels of (pi_norm(s) - target)^2, theta' = theta - lr * grad
    pred = (a.policy(torch.as_tensor(obs).view(1, -1))[0, 0] - torch.tensor([0.0, 0.5])) / torch.tensor([2.0, 0.5])
    loss = 0.5 * ((pred - torch.as_tensor(tgt_norm)) ** 2).mean()
    grads = torch.autograd.grad(loss, list(a.policy.parameters()))
    a.observe(Transition(obs, p.action, 0.0, obs, False, False, h, p))
    losses = a.update()
    assert losses["loss/policy"] == pytest.approx(float(loss.detach()), rel=1e-6)
    for b, g, after in zip(before, grads, a.policy.parameters(), strict=True):
        torch.testing.assert_close(after.detach(), b - 0.05 * g, rtol=1e-5, atol=1e-7)


def test_replay_without_replacement_takes_the_whole_buffer_when_the_batch_is_its_size():
    rng = np.random.default_rng(5)
    for replace in (False, True):
        a = agent(seed=6, batch_size=6, replay_every=1, sample_with_replacement=replace, loss_factor=0.5)
        fill(a, 6, rng)
        obs = torch.from_numpy(a.buffer.obs[:6])
        with torch.no_grad():
            pred = (a.policy(obs)[:, 0] - torch.tensor([0.0, 0.5])) / torch.tensor([2.0, 0.5])
        whole = float(0.5 * ((pred - torch.tensor([0.25, 0.0])) ** 2).mean())  # the targets (0.5, 0.5), normalised
        got = step(a, np.zeros(3, np.float32), None)["loss/replay"]
        # without replacement the minibatch is the buffer; with it, a draw of 6 from 6 almost never is
        assert (got == pytest.approx(whole, rel=1e-5)) is (not replace)


def test_network_switches_layer_norm_glorot_init_and_activation():
    a = agent(hidden=[16, 12], layer_norm=True, init="glorot", actor_init=0.003)
    linears = [m for m in a.policy.trunk if isinstance(m, nn.Linear)]
    assert [type(m) for m in a.policy.trunk] == [nn.Linear, nn.LayerNorm, nn.ReLU] * 2
    for lin in linears:
        assert torch.count_nonzero(lin.bias) == 0
        assert lin.weight.abs().max() <= math.sqrt(6 / (lin.in_features + lin.out_features))
    assert torch.count_nonzero(a.policy.out.bias) == 0 and a.policy.out.weight.abs().max() <= 0.003
    # each hidden pre-activation is normalised per sample: mean 0, variance 1 (gain 1, bias 0 at init)
    x = torch.as_tensor(np.random.default_rng(0).uniform(-1, 1, (5, 3)), dtype=torch.float32)
    for i in range(0, 6, 3):
        x = a.policy.trunk[i](x)
        y = a.policy.trunk[i + 1](x)
        torch.testing.assert_close(y.mean(-1), torch.zeros(5), atol=1e-5, rtol=0)
        torch.testing.assert_close(y.var(-1, unbiased=False), torch.ones(5), atol=1e-3, rtol=0)
        x = a.policy.trunk[i + 2](y)
    default = agent(hidden=[16, 12])
    assert not any(isinstance(m, nn.LayerNorm) for m in default.policy.modules())
    assert torch.count_nonzero(default.policy.out.bias) > 0  # Lillicrap's init draws the biases too
    tanh = agent(hidden_activation="tanh")
    assert sum(isinstance(m, nn.Tanh) for m in tanh.policy.trunk) == 2
    assert not any(isinstance(m, nn.ReLU) for m in tanh.policy.trunk)


def test_dcoach_authors_is_the_cited_code_and_dcoach_keeps_its_defaults():
    cfg = resolve_config("dcoach-authors")
    assert {k: getattr(cfg, k) for k in AUTHORS_DCOACH} == AUTHORS_DCOACH
    assert resolve_config("dcoach") == DCOACHConfig()
    assert resolve_config("dcoach-authors", {"min_fill": 5}).min_fill == 5  # --set still wins


def test_bad_switch_values_name_the_field_and_what_was_expected(store):
    with pytest.raises(ValueError, match="optimizer must be one of adam, sgd, got 'rmsprop'"):
        resolve_config("dcoach", {"optimizer": "rmsprop"})
    with pytest.raises(ValueError, match="min_fill must be 0 or more"):
        resolve_config("dcoach", {"min_fill": -1})
    proc = run_main("run", "--agent", "dcoach-authors", "--env", "Pendulum-v1", "--set", "init=xavier",
                    "--episodes", "1", "--tracking-uri", store)
    assert proc.returncode != 0 and "Traceback" not in proc.stderr
    assert "init must be one of fan_in, glorot, got 'xavier'" in proc.stderr.strip().splitlines()[-1]


def test_dcoach_authors_learns_through_the_loop_deterministically():
    def go(seed: int) -> tuple[list[float], MemoryTracker]:
        tracker = MemoryTracker()
        cfg = RunConfig("Pendulum-v1", "dcoach-authors", seed=seed, episodes=3, eval_every=3, eval_episodes=1,
                        max_episode_steps=60, agent_overrides={"hidden": [8, 8], "min_fill": 5}, checkpoint=False)
        return train(cfg.resolve(), tracker).train_returns, tracker

    first, tracker = go(2)
    assert first == go(2)[0] and first != go(3)[0]
    assert tracker.params["agent.optimizer"] == "sgd" and tracker.tags["teacher"] == "oracle"
    for key in ("loss/policy", "loss/replay", "loss/replay_correction"):
        assert key in tracker.metrics, key
