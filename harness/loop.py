"""The interaction loop: one run = env x agent x teacher x seed x budget.

Per step (DESIGN.md section 3): propose -> teacher feedback -> correct ->
env step -> observe -> update. Greedy evaluations (no noise, no feedback)
give the honest learning curve beside the noisy training return.
"""

from __future__ import annotations

import csv
import io
import logging
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch
import yaml

from agents import Agent, Transition, make_agent
from harness.config import RunConfig, flatten
from harness.envs import make_env
from harness.teachers import FeedbackContext, Teacher, make_teacher
from harness.teachers.base import EndSession
from harness.tracking import Tracker

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Streams:
    """Independent RNG streams spawned from one seed: each consumer its own."""

    env: np.random.Generator
    agent: np.random.Generator
    teacher: np.random.Generator
    eval: np.random.Generator

    @classmethod
    def from_seed(cls, seed: int) -> "Streams":
        env, agent, teacher, ev = (np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(4))
        return cls(env, agent, teacher, ev)


@dataclass
class EpisodeRecord:
    """What one training episode produced (one row of the per-episode CSV)."""

    episode: int
    train_return: float
    steps: int
    env_steps: int
    feedback_count: int
    feedback_cumulative: int
    feedback_errors: int
    eval_return: float | None = None
    wall_seconds: float = 0.0
    extra: dict[str, float] = field(default_factory=dict)

    def metrics(self) -> dict[str, float]:
        m = {
            "train/return": self.train_return,
            "feedback/rate": self.feedback_count / max(self.steps, 1),
            "feedback/count": self.feedback_count,
            "feedback/cumulative": self.feedback_cumulative,
            "feedback/errors": self.feedback_errors,
            "env/steps": self.env_steps,
            "episode/length": self.steps,
            **self.extra,
        }
        if self.eval_return is not None:
            m["eval/return"] = self.eval_return
        return m


@dataclass
class RunResult:
    records: list[EpisodeRecord]
    agent: Agent
    wall_seconds: float
    ended_by: str | None = None
    """None when every configured episode ran; else the EndSession reason (e.g. "esc")."""

    @property
    def train_returns(self) -> list[float]:
        return [r.train_return for r in self.records]

    @property
    def eval_returns(self) -> list[tuple[int, float]]:
        return [(r.episode, r.eval_return) for r in self.records if r.eval_return is not None]


def run_tags(config: RunConfig, teacher_name: str | None = None) -> dict[str, str]:
    """The tags every run carries (DESIGN.md tracking schema)."""
    teacher = config.resolved_teacher()
    return {
        "agent": config.agent,
        "env": config.env_id,
        "error_rate": str(teacher.error_rate),
        "seed": str(config.seed),
        "teacher": teacher_name or teacher.kind,
        "cell_key": config.cell_key(),
    }


def run_name(config: RunConfig) -> str:
    """Readable in the MLflow UI: ``ppmp Pendulum-v1 err=0.1 seed=3``."""
    return f"{config.agent} {config.env_id} err={config.resolved_teacher().error_rate:g} seed={config.seed}"


def evaluate(agent: Agent, env: gym.Env, seeds: np.ndarray, max_steps: int | None) -> float:
    """Mean return of the greedy policy from fixed start states."""
    returns = []
    for s in seeds:
        obs, _ = env.reset(seed=int(s))
        total, k = 0.0, 0
        while True:
            obs, r, term, trunc, _ = env.step(agent.act_greedy(obs))
            total += float(r)
            k += 1
            if term or trunc or (max_steps is not None and k >= max_steps):
                break
        returns.append(total)
    return float(np.mean(returns))


def records_csv(records: list[EpisodeRecord]) -> str:
    buf = io.StringIO()
    extra_keys = sorted({k for r in records for k in r.extra})
    fields = ["episode", "train_return", "eval_return", "steps", "env_steps", "feedback_count",
              "feedback_cumulative", "feedback_errors", "wall_seconds", *extra_keys]
    w = csv.DictWriter(buf, fieldnames=fields)
    w.writeheader()
    for r in records:
        row = {k: getattr(r, k) for k in fields if k not in extra_keys}
        row.update(r.extra)
        w.writerow(row)
    return buf.getvalue()


def train(config: RunConfig, tracker: Tracker | None = None,
          on_episode: Callable[[EpisodeRecord], None] | None = None,
          teacher: Teacher | None = None, render_mode: str | None = None) -> RunResult:
    """Run one configuration to the end, logging per episode to ``tracker``.

    ``teacher`` replaces the configured one (human or replayed sessions); if
    it has an ``attach(env)`` method it is called with the training env, and
    if its ``feedback`` raises EndSession the run ends there, keeping every
    finished episode. ``render_mode`` (e.g. "rgb_array") makes the training
    env renderable for such a teacher; rendering reads the env's state and
    does not change the dynamics (tests check the returns are identical).
    """
    config.validate()
    start = time.perf_counter()
    streams = Streams.from_seed(config.seed)
    env = make_env(config.env_id, render_mode=render_mode)
    eval_env = make_env(config.env_id)
    agent = make_agent(config.agent, env.observation_space, env.action_space, rng=streams.agent,
                       **config.agent_overrides)
    teacher_cfg = config.resolved_teacher()
    if teacher is None:
        teacher = make_teacher(teacher_cfg, config.env_id, env.action_space, streams.teacher)
    attach = getattr(teacher, "attach", None)
    if callable(attach):
        attach(env)
    eval_seeds = streams.eval.integers(0, 2**31 - 1, size=config.eval_episodes)
    if tracker is not None:
        tracker.set_tags(run_tags(config, teacher.name))
        tracker.log_params(flatten(config.resolved()))
        tracker.log_text(yaml.safe_dump(config.resolved(), sort_keys=False), "config.yaml")

    records: list[EpisodeRecord] = []
    env_steps = cumulative = 0
    ended_by: str | None = None
    try:
        for episode in range(1, config.episodes + 1):
            obs, _ = env.reset(seed=int(streams.env.integers(0, 2**31 - 1)))
            agent.reset_episode()
            total, k, given, errors = 0.0, 0, 0, 0
            losses: dict[str, list[float]] = {}
            while True:
                proposal = agent.propose(obs)
                h = teacher.feedback(obs, proposal.action, FeedbackContext(episode, k, total))
                if h is not None:
                    given += 1
                    errors += int(teacher.last_was_error)
                action = agent.correct(proposal, h)
                next_obs, reward, term, trunc, _ = env.step(action)
                k += 1
                trunc = trunc or (config.max_episode_steps is not None and k >= config.max_episode_steps)
                agent.observe(Transition(obs, action, float(reward), next_obs, bool(term), bool(trunc),
                                         h, proposal))
                for name, value in agent.update().items():
                    losses.setdefault(name, []).append(value)
                total += float(reward)
                obs = next_obs
                if term or trunc:
                    break
            env_steps += k
            cumulative += given
            record = EpisodeRecord(episode, total, k, env_steps, given, cumulative, errors,
                                   wall_seconds=time.perf_counter() - start)
            record.extra.update({n: float(np.mean(v)) for n, v in losses.items()})
            record.extra.update(agent.diagnostics())
            if config.eval_every and config.eval_episodes and episode % config.eval_every == 0:
                record.eval_return = evaluate(agent, eval_env, eval_seeds, config.max_episode_steps)
            records.append(record)
            if tracker is not None:
                tracker.log_metrics(record.metrics(), step=episode)
            if on_episode is not None:
                on_episode(record)
    except EndSession as stop:
        ended_by = stop.reason
        log.info("session ended (%s) after %d finished episodes", stop.reason, len(records))
    finally:
        env.close()
        eval_env.close()
        if tracker is not None and records:
            tracker.log_text(records_csv(records), "episodes.csv")
    if tracker is not None and config.checkpoint:
        with tempfile.TemporaryDirectory() as tmp:
            path = Path(tmp) / "checkpoint.pt"
            torch.save({"agent": config.agent, "config": config.resolved(),
                        "state": agent.state_dict(include_optimizers=False)}, path)
            tracker.log_file(path)
    return RunResult(records, agent, time.perf_counter() - start, ended_by)


def resolved_summary(config: RunConfig) -> dict[str, Any]:
    return flatten(config.resolved())
