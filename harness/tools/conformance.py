"""What an agent must do to be compared fairly: the checks behind ``ppmp check-agent`` and the test suite.

Each check takes the agent's registered name and returns None (passed) or one line: what broke and how
to fix it. They run tiny budgets (16x16 networks where the config has ``hidden``, 20-step episodes) on a
real env, the real loop and, for the last, the grid's real executor. tests/test_conformance.py runs every
check over every registered agent, so these checks are the specification.
"""

from __future__ import annotations

import dataclasses
import functools
import tempfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from agents import Agent, Transition, make_agent
from agents.registry import config_fields, get_entry, resolve_config
from harness.checkpoint import read_checkpoint, rebuild_agent, save_checkpoint
from harness.config import ConfigError, RunConfig
from harness.envs import make_env
from harness.fields import field_docs
from harness.grid.executors import Done, LocalExecutor
from harness.grid.orchestrator import tasks_for
from harness.grid.spec import Cell
from harness.loop import train, train_seeds

#: The env the checks run on (its action space is bounded, [-2, 2]).
ENV = "Pendulum-v1"
STEPS = 20
EPISODES = 2


@dataclass(frozen=True)
class Check:
    """One requirement: its name, what it asks, and the function that finds a breach (None: it holds)."""

    name: str
    asks: str
    find: Callable[[str], str | None]


def tiny(name: str) -> dict[str, Any]:
    """Settings that keep a check to a second: small networks and batches where the config has them."""
    fields = config_fields(name)
    small = {"hidden": [16, 16], "batch_size": 8, "learning_starts": 8}
    return {k: v for k, v in small.items() if k in fields}


def _run(name: str, seed: int = 0, episodes: int = EPISODES) -> RunConfig:
    return RunConfig(env_id=ENV, agent=name, seed=seed, episodes=episodes, eval_every=1, eval_episodes=1,
                     max_episode_steps=STEPS, agent_overrides=tiny(name), checkpoint=False)


def _agent(name: str, seed: int = 0) -> tuple[Agent, Any]:
    env = make_env(ENV, max_episode_steps=STEPS)
    return make_agent(name, env.observation_space, env.action_space, seed=seed, **tiny(name)), env


def check_config(name: str) -> str | None:
    cls = get_entry(name).cls.config_cls
    docs = field_docs(cls)
    missing = [f.name for f in dataclasses.fields(cls) if not docs.get(f.name)]
    if missing:
        return (f"{cls.__name__}.{missing[0]} has no docstring; put one in a string right below the field "
                "(ppmp agents and the flags show it)")
    numeric = next((f.name for f in dataclasses.fields(cls)
                    if isinstance(f.default, (int, float)) and not isinstance(f.default, bool)), None)
    if numeric is not None:
        try:
            resolve_config(name, {numeric: "not a number"})
        except ValueError as exc:
            if "\n" in str(exc).strip():
                return f"a bad {numeric} gives a message of several lines; raise ValueError with one line"
        else:
            return f"{numeric}='not a number' was accepted; the config must refuse it (a ValueError of one line)"
    return None


def check_interface(name: str) -> str | None:
    try:
        agent, env = _agent(name)
    except TypeError as exc:
        return f"the agent cannot be built ({exc}); implement every abstract method of agents.base.Agent"
    obs, _ = env.reset(seed=0)
    agent.reset_episode()
    proposal = agent.propose(obs)
    shape = env.action_space.shape
    if np.shape(proposal.action) != shape:
        return f"propose gave an action of shape {np.shape(proposal.action)}; expected {shape}"
    h = np.ones(shape, np.float32) if agent.takes_feedback else None
    action = agent.correct(proposal, h)
    next_obs, reward, term, trunc, _ = env.step(action)
    agent.observe(Transition(obs, np.asarray(action), float(reward), next_obs, term, trunc, h, proposal))
    losses = agent.update()
    if not isinstance(losses, dict) or not all(isinstance(v, float) for v in losses.values()):
        return f"update returned {losses!r}; expected a dict of floats (its losses, possibly empty)"
    teacher = RunConfig(env_id=ENV, agent=name).resolve(check_machine=False).teacher
    if not agent.takes_feedback and teacher.kind != "none":
        return f"takes_feedback is False but its runs get teacher {teacher.kind!r}"
    return None


def check_bounds(name: str) -> str | None:
    agent, env = _agent(name)
    low, high = env.action_space.low, env.action_space.high
    rng = np.random.default_rng(0)
    obs, _ = env.reset(seed=0)
    agent.reset_episode()
    for k in range(3 * STEPS):
        proposal = agent.propose(obs)
        h = rng.integers(-1, 2, env.action_space.shape).astype(np.float32) if agent.takes_feedback else None
        for what, a in (("propose", proposal.action), ("correct", agent.correct(proposal, h)),
                        ("act_greedy", agent.act_greedy(obs))):
            if np.any(np.asarray(a) < low) or np.any(np.asarray(a) > high):
                return (f"{what} gave {np.asarray(a).tolist()} outside the action bounds [{low.tolist()}, "
                        f"{high.tolist()}] at step {k}; clip to the bounds")
        next_obs, reward, term, trunc, _ = env.step(proposal.action)
        agent.observe(Transition(obs, proposal.action, float(reward), next_obs, term, trunc, h, proposal))
        agent.update()
        obs = env.reset(seed=k)[0] if term or trunc else next_obs
    return None


@functools.lru_cache(maxsize=64)
def _solo_curve(name: str, seed: int) -> tuple[float, ...]:
    """The training returns of the agent alone with ``seed`` (kept: determinism and lockstep both compare with
    it, and the determinism check trains seed 0 once more, uncached, to see that a seed means one curve)."""
    return tuple(train(_run(name, seed).resolve()).train_returns)


def check_determinism(name: str) -> str | None:
    a, c = list(_solo_curve(name, 0)), list(_solo_curve(name, 1))
    b = train(_run(name, 0).resolve()).train_returns
    if a != b:
        first = next(i for i, (x, y) in enumerate(zip(a, b, strict=True), 1) if x != y)
        return (f"two runs with seed 0 differ from episode {first}; draw every random number from the rng the "
                "agent is given (a torch.Generator made from it for torch), never a global RNG")
    if a == c:
        return "seeds 0 and 1 gave the same curve; use the rng the agent is given"
    return None


def check_greedy(name: str) -> str | None:
    agent, env = _agent(name)
    obs, _ = env.reset(seed=3)
    state = agent.rng.bit_generator.state
    first, again = agent.act_greedy(obs), agent.act_greedy(obs)
    if not np.array_equal(first, again):
        return "act_greedy gave two actions for one observation; evaluate without noise"
    if agent.rng.bit_generator.state != state:
        return "act_greedy drew from the agent's rng; greedy evaluation must use no noise and no randomness"
    return None


def check_checkpoint(name: str) -> str | None:
    run = train(_run(name).resolve())
    agent = run.agent
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "checkpoint.pt"
        resolved = _run(name).resolve().as_dict()
        save_checkpoint(path, name, resolved, agent)
        try:
            ckpt = read_checkpoint(path)
        except ValueError as exc:
            return f"the checkpoint does not load with weights_only=True ({exc}); keep tensors and plain data only"
    env = make_env(ENV, max_episode_steps=STEPS)
    try:
        twin = rebuild_agent(ckpt, env.observation_space, env.action_space, seed=99)
    except ValueError as exc:
        return f"ppmp play cannot rebuild it from its checkpoint: {exc}"
    probe = [env.reset(seed=s)[0] for s in range(3)]
    if not all(np.array_equal(agent.act_greedy(o), twin.act_greedy(o)) for o in probe):
        return ("a fresh agent loaded from state_dict() acts differently; state_dict must hold every weight "
                "act_greedy uses, and load_state_dict restore it")
    return None


def check_executor(name: str) -> str | None:
    run = _run(name, episodes=1).resolve(check_machine=False)
    done: list[Done] = []
    # the worker imports the agent's module, as it imports a grid's imports: what registers the agent there
    imports = (get_entry(name).cls.__module__,)
    LocalExecutor(1).run(tasks_for([Cell(run, STEPS)], imports), lambda e: done.append(e) if isinstance(e, Done)
                         else None, lambda: None)
    if not done or done[0].error is not None:
        last = (done[0].error or "").strip().splitlines()[-1:] if done else ["no result"]
        return (f"the cell failed in a grid worker ({last[0] if last else ''}); a worker imports the agent by "
                "name, so register it where the worker can (an entry point, module:Class, or the grid's imports)")
    return None


def check_lockstep(name: str) -> str | None:
    """Two seeds trained in lockstep (``train_seeds``, ``ppmp grid --vectorize-seeds``) each give their own curve:
    batched for DDPG-like and PPMP-like updates (float rounding apart), one by one for any other."""
    together = [r.train_returns for r in train_seeds([_run(name, seed).resolve() for seed in (0, 1)])]
    for seed, curve in enumerate(together):
        alone = list(_solo_curve(name, seed))
        if not np.allclose(curve, alone, rtol=1e-4, atol=1e-3):
            first = next(i for i, (x, y) in enumerate(zip(curve, alone, strict=True), 1) if not np.isclose(
                x, y, rtol=1e-4, atol=1e-3))
            return (f"seed {seed} in lockstep with seed {1 - seed} differs from seed {seed} alone from episode "
                    f"{first} ({curve[first - 1]:.7g} vs {alone[first - 1]:.7g}); an agent that batches its updates "
                    "across seeds must learn as it does alone (agents/vectorized.py batchable)")
    return None


CHECKS: tuple[Check, ...] = (
    Check("config", "a config dataclass with a docstring per field; a bad value is a one-line error", check_config),
    Check("interface", "propose -> correct -> observe -> update; no teacher when takes_feedback is False",
          check_interface),
    Check("bounds", "every action within the env's bounds", check_bounds),
    Check("determinism", "same seed, same curve; another seed, another", check_determinism),
    Check("greedy", "greedy actions without noise or randomness", check_greedy),
    Check("checkpoint", "state_dict round trip, loaded with weights_only as ppmp play does", check_checkpoint),
    Check("executor", "runs in the grid's worker processes", check_executor),
    Check("lockstep", "two seeds in lockstep each give the curve they give alone", check_lockstep),
)


def run_checks(name: str, only: tuple[str, ...] = ()) -> list[tuple[Check, str | None]]:
    """Every check (or those named) on the agent; a check that raises is a failure with the exception's line."""
    get_entry(name)  # an unknown agent is the caller's error, not a failed check
    out = []
    for check in CHECKS:
        if only and check.name not in only:
            continue
        try:
            problem = check.find(name)
        except (ConfigError, ValueError, TypeError, RuntimeError, AttributeError, NotImplementedError) as exc:
            first = str(exc).splitlines()[0] if str(exc) else ""
            problem = f"raised {type(exc).__name__}: {first}"
        out.append((check, problem))
    return out
