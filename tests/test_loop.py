"""The interaction loop: determinism, evaluation cadence, terminal vs truncated, metrics."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from agents import make_agent
from harness.config import RunConfig, flatten
from harness.loop import Run, Streams, train, train_seeds
from harness.tracking import MemoryTracker
from tests.conftest import TINY


def tiny(agent="ddpg", env="Pendulum-v1", seed=0, episodes=3, **kw):
    return RunConfig(env_id=env, agent=agent, seed=seed, episodes=episodes, agent_overrides=dict(TINY),
                     max_episode_steps=kw.pop("max_episode_steps", 60), **kw)


def test_same_seed_same_curve_different_seed_different_curve():
    a = train(tiny(seed=1).resolve()).train_returns
    b = train(tiny(seed=1).resolve()).train_returns
    c = train(tiny(seed=2).resolve()).train_returns
    assert a == b
    assert a != c


def test_each_consumers_stream_draws_the_same_however_much_the_others_draw():
    """Independent streams, as the loop needs them: the teacher's coin flips at a seed do not move when an agent
    draws more noise or an env more start states (common random numbers across agents), and the reverse."""
    consumers = ("env", "agent", "teacher", "eval")
    alone = {name: getattr(Streams.from_seed(0), name).random(8) for name in consumers}
    for busy in consumers:
        streams = Streams.from_seed(0)
        getattr(streams, busy).random(1000)  # one consumer draws much more than the others
        for name in consumers:
            if name != busy:
                np.testing.assert_array_equal(getattr(streams, name).random(8), alone[name], err_msg=f"{busy}->{name}")
    assert len({tuple(v) for v in alone.values()}) == 4  # four streams, not one handed out four times
    assert not np.array_equal(Streams.from_seed(1).teacher.random(8), alone["teacher"])  # and the seed picks them


def test_eval_cadence_and_per_episode_metrics():
    tracker = MemoryTracker()
    result = train(tiny(episodes=4, eval_every=2).resolve(), tracker)
    assert [e for e, _ in result.eval_returns] == [2, 4]
    assert [s for s, _ in tracker.metrics["train/return"]] == [1, 2, 3, 4]
    assert [s for s, _ in tracker.metrics["eval/return"]] == [2, 4]
    steps = tracker.history("env/steps")
    assert steps == [60, 120, 180, 240]
    assert {"config.yaml", "episodes.csv", "checkpoint.pt"} <= set(tracker.artifacts)
    assert tracker.history("feedback/cumulative") == [0, 0, 0, 0]  # DDPG: no teacher


def test_time_limit_truncation_is_not_stored_as_terminal():
    """Pendulum never terminates: every stored transition must keep bootstrapping."""
    result = train(tiny(episodes=2, max_episode_steps=30).resolve())
    buf = result.agent.buffer
    assert len(buf) == 60
    assert buf.done[: len(buf)].sum() == 0


def test_real_terminal_state_is_stored_as_terminal():
    """MountainCar terminates at the flag: with a push that always reaches it, done is set once."""
    from agents.base import Proposal, Transition
    from harness.envs import make_env

    env = make_env("MountainCarContinuous-v0")
    agent = make_agent("ddpg", env.observation_space, env.action_space, rng=np.random.default_rng(0), **TINY)
    obs, _ = env.reset(seed=0)
    for _ in range(999):
        action = np.array([1.0 if obs[1] >= 0 else -1.0], np.float32)
        nxt, r, term, trunc, _ = env.step(action)
        agent.observe(Transition(obs, action, float(r), nxt, term, trunc, None, Proposal(action, obs)))
        obs = nxt
        if term or trunc:
            break
    assert term
    assert agent.buffer.done[: len(agent.buffer)].sum() == 1 and agent.buffer.done[len(agent.buffer) - 1] == 1


def test_updates_begin_once_a_batch_is_stored_and_losses_are_logged():
    result = train(tiny(episodes=3, max_episode_steps=100).resolve())
    losses = [r.extra["loss/critic"] for r in result.records]
    assert all(np.isfinite(losses))
    assert result.agent.updates == 300 - 8 + 1  # one update per step from the 8th transition on


def test_agent_draws_nothing_from_the_global_torch_rng():
    torch.manual_seed(123)
    before = torch.random.get_rng_state()
    train(tiny(episodes=1, max_episode_steps=20).resolve())
    assert torch.equal(before, torch.random.get_rng_state())


def test_config_validation_messages():
    from harness.config import ConfigError

    with pytest.raises(ConfigError, match="episodes: expected a positive integer, got 0") as info:
        RunConfig("Pendulum-v1", "ddpg", episodes=0).validate()
    assert info.value.path == "episodes"
    with pytest.raises(ConfigError, match="eval_every: expected an integer >= 0, got -1"):
        RunConfig("Pendulum-v1", "ddpg", eval_every=-1).validate()
    with pytest.raises(ConfigError, match="unknown agent"):
        RunConfig("Pendulum-v1", "nope").validate()
    with pytest.raises(ConfigError, match="unknown ddpg config field"):
        RunConfig("Pendulum-v1", "ddpg", agent_overrides={"lr": 1}).validate()


def test_one_train_call_resolves_the_config_once(monkeypatch):
    """The loop, its tags and its params read one ResolvedRun; nothing resolves the agent config again."""
    import agents.registry

    calls = []
    real = agents.registry.resolve_config

    def counting(name, overrides=None):
        calls.append(name)
        return real(name, overrides)

    monkeypatch.setattr(agents.registry, "resolve_config", counting)  # harness.config imports it in resolve()
    config = tiny(seed=4)
    tracker = MemoryTracker()
    result = train(config.resolve(), tracker)
    assert calls == [config.agent]
    resolved = config.resolve()
    assert tracker.tags["cell_key"] == resolved.key == config.cell_key()
    assert tracker.params == flatten(resolved.as_dict())
    again = train(resolved)  # resolved again, the same run
    assert again.train_returns == result.train_returns


def test_the_loop_takes_a_resolved_run_only():
    """A RunConfig is resolved by its caller, once: the loop does not resolve it again."""
    for call in (lambda: train(tiny()), lambda: Run(tiny()), lambda: train_seeds([tiny()])):
        with pytest.raises(TypeError, match=r"takes a ResolvedRun; call RunConfig.resolve\(\) first, got RunConfig"):
            call()


def test_resolved_run_cannot_be_changed_through_its_data():
    resolved = tiny().resolve()
    data = resolved.as_dict()
    data["agent"]["lr_actor"] = 1.0
    data["episodes"] = 999
    assert resolved.as_dict()["episodes"] == tiny().episodes
    assert resolved.as_dict()["agent"]["lr_actor"] != 1.0
    assert resolved.key == tiny().cell_key()


def test_cell_key_is_stable_and_sensitive():
    a, b = tiny(seed=1), tiny(seed=1)
    assert a.cell_key() == b.cell_key()
    assert tiny(seed=2).cell_key() != a.cell_key()
    assert RunConfig("Pendulum-v1", "ddpg").cell_key() != RunConfig("Pendulum-v1", "ddpg-authors").cell_key()
