"""The interaction loop: one run = env x agent x teacher x seed x budget.

Per step: propose -> teacher feedback -> correct -> env step -> observe ->
update. Greedy evaluations (no noise, no feedback)
give the honest learning curve beside the noisy training return.
"""

from __future__ import annotations

import csv
import functools
import io
import json
import logging
import tempfile
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import gymnasium as gym
import numpy as np
import yaml

from agents import Agent, Transition, make_agent
from harness import names
from harness.checkpoint import save_checkpoint
from harness.config import ResolvedRun, flatten
from harness.envs import make_env
from harness.teachers.base import EndSession, FeedbackContext, Teacher
from harness.teachers.config import ANALYTIC
from harness.teachers.factory import make_teacher
from harness.teachers.models import model_label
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
    def from_seed(cls, seed: int) -> Streams:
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
    deployed_return: float | None = None
    """The deployed policy's return (``Agent.act_deployed``) on the same evaluation episodes."""
    wall_seconds: float = 0.0
    extra: dict[str, float] = field(default_factory=dict)
    feedback_events: int = 0
    """Steps with a feedback event, h = 0 included (``zero_feedback`` teachers); >= feedback_count."""

    def metrics(self) -> dict[str, float]:
        m = {
            names.TRAIN_RETURN: self.train_return,
            names.FEEDBACK_RATE: self.feedback_count / max(self.steps, 1),
            names.FEEDBACK_EVENTS: self.feedback_events / max(self.steps, 1),
            names.FEEDBACK_COUNT: self.feedback_count,
            names.FEEDBACK_CUMULATIVE: self.feedback_cumulative,
            names.FEEDBACK_ERRORS: self.feedback_errors,
            names.ENV_STEPS: self.env_steps,
            names.EPISODE_LENGTH: self.steps,
            **self.extra,
        }
        if self.eval_return is not None:
            m[names.EVAL_RETURN] = self.eval_return
        if self.deployed_return is not None:
            m[names.DEPLOYED_RETURN] = self.deployed_return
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


def run_tags(run: ResolvedRun, teacher_name: str | None = None) -> dict[str, str]:
    """The tags every run carries (the schema of harness/tracking.py, docs/guide/cli.md, "What a run records").

    Tags describe the settings, not this machine: resolve with ``check_machine=False`` where a driver without the
    cells' GPU names them.
    """
    teacher = run.teacher
    tags = {
        names.AGENT: run.config.agent,
        names.ENV: run.config.env_id,
        names.ERROR_RATE: str(teacher.error_rate),
        names.SEED: str(run.config.seed),
        names.TEACHER: teacher_name or teacher.kind,
        names.TEACHER_MODEL: model_label(teacher.model),
        names.CELL_KEY: run.key,
    }
    if run.config.preset is not None:
        tags[names.PRESET] = run.config.preset
    if teacher.expert not in (None, ANALYTIC):  # runs taught by the analytic experts keep the tags they had
        tags[names.EXPERT] = str(teacher.expert)
    return tags


def run_name(run: ResolvedRun) -> str:
    """Readable in the MLflow UI, what tells runs apart first (the UI cuts long names):
    ``ppmp err=0.1 seed=3 Pendulum-v1`` (then the teacher model, if any)."""
    settings, teacher = run.config, run.teacher
    name = f"{settings.agent} err={teacher.error_rate:g} seed={settings.seed} {settings.env_id}"
    return name if teacher.model is None else f"{name} {model_label(teacher.model)}"


def evaluate(agent: Agent, env: gym.Env, seeds: np.ndarray, max_steps: int | None,
             policy: Callable[[np.ndarray], np.ndarray] | None = None) -> float:
    """Mean return of ``policy`` (default: the greedy actor) from fixed start states."""
    act = policy or agent.act_greedy
    return float(np.mean([episode_return(env, act, int(s), max_steps) for s in seeds]))


def episode_return(env: gym.Env, act: Callable[[np.ndarray], np.ndarray], seed: int,
                   max_steps: int | None = None) -> float:
    """The return of one episode of ``act`` from ``env.reset(seed=seed)``, cut at ``max_steps`` if given."""
    obs, _ = env.reset(seed=seed)
    total, k = 0.0, 0
    while True:
        obs, r, term, trunc, _ = env.step(act(obs))
        total += float(r)
        k += 1
        if term or trunc or (max_steps is not None and k >= max_steps):
            return total


def records_csv(records: list[EpisodeRecord]) -> str:
    buf = io.StringIO()
    extra_keys = sorted({k for r in records for k in r.extra})
    fields = ["episode", "train_return", "eval_return", "deployed_return", "steps", "env_steps", "feedback_count",
              "feedback_cumulative", "feedback_errors", "feedback_events", "wall_seconds", *extra_keys]
    w = csv.DictWriter(buf, fieldnames=fields)
    w.writeheader()
    for r in records:
        row = {k: getattr(r, k) for k in fields if k not in extra_keys}
        row.update(r.extra)
        w.writerow(row)
    return buf.getvalue()


def _check_resolved(what: str, *runs: object) -> None:
    """One resolution per run, by the caller (on the machine that trains it): the loop resolves nothing."""
    for run in runs:
        if not isinstance(run, ResolvedRun):
            raise TypeError(f"{what} takes a ResolvedRun; call RunConfig.resolve() first, got {type(run).__name__}")


class Run:
    """One run's state and its steps, so one seed (``train``) or many in lockstep (``train_seeds``)
    drive the very same code.

    ``teacher`` replaces the configured one (human or replayed sessions); if
    it has an ``attach(env)`` method it is called with the training env.
    ``render_mode`` (e.g. "rgb_array") makes the training env renderable for
    such a teacher; rendering reads the env's state and does not change the
    dynamics (tests check the returns are identical).

    ``run`` is a ResolvedRun (``RunConfig.resolve()``): resolved once, by the caller, on the machine
    that trains it.
    """

    def __init__(self, run: ResolvedRun, tracker: Tracker | None = None,
                 on_episode: Callable[[EpisodeRecord], None] | None = None,
                 teacher: Teacher | None = None, render_mode: str | None = None) -> None:
        _check_resolved("Run()", run)
        self.resolved = resolved = run
        config = resolved.config
        self.config, self.tracker, self.on_episode = config, tracker, on_episode
        self.start = time.perf_counter()
        self.streams = Streams.from_seed(config.seed)
        # The time limit is the env's TimeLimit (gym.make), so it can lengthen episodes too.
        self.env = make_env(config.env_id, render_mode, config.max_episode_steps, config.env_kwargs)
        self.eval_env = make_env(config.env_id, None, config.max_episode_steps, config.env_kwargs)
        self.agent = make_agent(config.agent, self.env.observation_space, self.env.action_space,
                                rng=self.streams.agent, compute=config.compute(), config=resolved.agent_config)
        if teacher is None:
            teacher = make_teacher(resolved.teacher, self.env.action_space, self.streams.teacher)
        self.teacher = teacher
        attach = getattr(teacher, "attach", None)
        if callable(attach):
            attach(self.env)
        self.eval_seeds = self.streams.eval.integers(0, 2**31 - 1, size=config.eval_episodes)
        if tracker is not None:
            tracker.set_tags(run_tags(resolved, teacher.name))
            tracker.log_params(flatten(resolved.as_dict()))
            tracker.log_text(yaml.safe_dump(resolved.as_dict(), sort_keys=False), "config.yaml")
        self.records: list[EpisodeRecord] = []
        self.env_steps = self.cumulative = 0
        self.episode = 0
        self.past_returns: tuple[float, ...] = ()
        self.in_episode = False
        self.ended_by: str | None = None

    @property
    def finished(self) -> bool:
        return self.ended_by is not None or (not self.in_episode and self.episode >= self.config.episodes)

    def begin_episode(self) -> None:
        self.episode += 1
        self.obs, _ = self.env.reset(seed=int(self.streams.env.integers(0, 2**31 - 1)))
        self.agent.reset_episode()
        self.ep_return, self.k, self.given, self.errors, self.events = 0.0, 0, 0, 0, 0
        self.losses: dict[str, list[float]] = {}
        self.in_episode = True

    def act(self) -> bool:
        """propose -> feedback -> correct -> env step -> observe; True when the episode is over."""
        agent, obs = self.agent, self.obs
        proposal = agent.propose(obs)
        h = self.teacher.feedback(obs, proposal.action, FeedbackContext(self.episode, self.k, self.ep_return,
                                                                             self.past_returns))
        if h is not None:
            self.events += 1
            # feedback/rate counts corrections: a zero h (zero_feedback teachers) is an event only.
            if h.any():
                self.given += 1
                self.errors += int(self.teacher.last_was_error)
        action = agent.correct(proposal, h)
        next_obs, reward, term, trunc, _ = self.env.step(action)
        self.k += 1
        limit = self.config.max_episode_steps
        trunc = trunc or (limit is not None and self.k >= limit)
        agent.observe(Transition(obs, action, float(reward), next_obs, bool(term), bool(trunc), h, proposal))
        self.ep_return += float(reward)
        self.obs = next_obs
        return bool(term or trunc)

    def learn(self, losses: dict[str, float]) -> None:
        for name, value in losses.items():
            self.losses.setdefault(name, []).append(value)

    def end_episode(self) -> EpisodeRecord:
        self.in_episode = False
        self.env_steps += self.k
        self.cumulative += self.given
        record = EpisodeRecord(self.episode, self.ep_return, self.k, self.env_steps, self.given, self.cumulative,
                               self.errors, wall_seconds=time.perf_counter() - self.start,
                               feedback_events=self.events)
        record.extra.update({n: float(np.mean(v)) for n, v in self.losses.items()})
        record.extra.update(self.agent.diagnostics())
        c = self.config
        if c.eval_every and c.eval_episodes and self.episode % c.eval_every == 0:
            record.eval_return = evaluate(self.agent, self.eval_env, self.eval_seeds, c.max_episode_steps)
            record.deployed_return = record.eval_return if self.agent.deploys_greedy() else \
                evaluate(self.agent, self.eval_env, self.eval_seeds, c.max_episode_steps, self.agent.act_deployed)
        self.records.append(record)
        self.past_returns = (*self.past_returns, record.train_return)
        if self.tracker is not None:
            self.tracker.log_metrics(record.metrics(), step=self.episode)
        if self.on_episode is not None:
            self.on_episode(record)
        return record

    def step(self) -> None:
        """One env step of a run trained on its own (the update is the agent's own)."""
        if not self.in_episode:
            self.begin_episode()
        done = self.act()
        self.learn(self.agent.update())
        if done:
            self.end_episode()

    def stop(self, reason: str) -> None:
        """A teacher ended the session: drop the unfinished episode, keep the finished ones."""
        self.ended_by = reason
        self.in_episode = False
        log.info("session ended (%s) after %d finished episodes", reason, len(self.records))

    def close(self) -> None:
        """Close the envs and save the per-episode CSV (also after an error)."""
        self.env.close()
        self.eval_env.close()
        if self.tracker is not None and self.records:
            self.tracker.log_text(records_csv(self.records), "episodes.csv")

    def result(self) -> RunResult:
        """The final checkpoint (if tracked) and the run's records."""
        if self.tracker is not None and self.config.checkpoint:
            with tempfile.TemporaryDirectory() as tmp:
                path = Path(tmp) / "checkpoint.pt"
                save_checkpoint(path, self.config.agent, self.resolved.as_dict(), self.agent)
                self.tracker.log_file(path)
        return RunResult(self.records, self.agent, time.perf_counter() - self.start, self.ended_by)


def train(run: ResolvedRun, tracker: Tracker | None = None,
          on_episode: Callable[[EpisodeRecord], None] | None = None,
          teacher: Teacher | None = None, render_mode: str | None = None) -> RunResult:
    """Run one resolved configuration (``RunConfig.resolve()``) to the end, logging per episode to ``tracker``.

    If the teacher's ``feedback`` raises EndSession the run ends there,
    keeping every finished episode (``RunResult.ended_by`` says why).
    """
    _check_resolved("train()", run)
    state = Run(run, tracker, on_episode, teacher, render_mode)
    try:
        while not state.finished:
            state.step()
    except EndSession as stop:
        state.stop(stop.reason)
    finally:
        state.close()
    return state.result()


def train_seeds(runs: Sequence[ResolvedRun], trackers: Sequence[Tracker | None] | None = None,
                on_episode: Callable[[int, EpisodeRecord], None] | None = None) -> list[RunResult]:
    """Train several seeds of one cell in one process, in lockstep, their updates batched.

    ``runs`` are ResolvedRuns (``RunConfig.resolve()``) that differ only in their seed.

    Each seed keeps its own env, teacher, buffers and RNG streams and is
    logged to its own tracker exactly as ``train`` would log it; only the
    learning step of actor-critic agents runs batched (``BatchedActorCritic``,
    tested equal to the per-seed update). Other agents update one by one.
    A seed that has used up its episodes stops stepping while the others go on.
    """
    from agents.vectorized import BatchedActorCritic, batchable  # at call time: tests patch batchable

    _check_resolved("train_seeds()", *runs)
    trackers = list(trackers) if trackers is not None else [None] * len(runs)
    if len(trackers) != len(runs):
        raise ValueError(f"{len(runs)} configs but {len(trackers)} trackers")
    if len({json.dumps({**r.as_dict(), "seed": 0}, sort_keys=True, default=str) for r in runs}) > 1:
        raise ValueError("train_seeds needs configs that differ only in their seed")
    states: list[Run] = []
    try:
        for i, (resolved, tracker) in enumerate(zip(runs, trackers, strict=True)):
            callback = None if on_episode is None else functools.partial(on_episode, i)
            states.append(Run(resolved, tracker, callback))
        # Seeds of one cell are agents of one kind: all batchable, or none.
        actor_critics = [r.agent for r in states if batchable(r.agent)]
        batch = BatchedActorCritic(actor_critics) if len(states) > 1 and len(actor_critics) == len(states) else None
        while not all(r.finished for r in states):
            active = [not r.finished for r in states]
            done = [False] * len(states)
            for i, r in enumerate(states):
                if active[i]:
                    if not r.in_episode:
                        r.begin_episode()
                    done[i] = r.act()
            losses = batch.update(active) if batch is not None else \
                [r.agent.update() if on else {} for r, on in zip(states, active, strict=True)]
            for i, r in enumerate(states):
                if active[i]:
                    r.learn(losses[i])
                    if done[i]:
                        r.end_episode()
    finally:
        for r in states:
            r.close()
    return [r.result() for r in states]
