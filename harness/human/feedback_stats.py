"""Feedback statistics of a teacher, real or simulated, through one code path.

Two levels, as the data allows:

- per episode (``EpisodeLog``: each episode's return and the share of its steps
  with feedback): what the authors' human logs hold (janscholten/ppmp,
  ``human_analysis/csv/``), and what every run of ours logs
  (``feedback/rate``);
- per step (``StepTrace``: on every step, whether feedback came, the h given,
  and what the oracle would have said about that step's state and action):
  what a recorded ``ppmp teach`` session gives when it is replayed
  (``trace_session``), and what any teacher gives inside ``train``
  (``TracingTeacher``, e.g. around a teacher model);
- per key press (``Latencies``): what a browser session measured, how many
  env steps lay between the state on screen and the step the press reached,
  display to key press, and the round trip (``latencies``).

The fits of harness/human/calibration.py read only these types, so a human
session (window or browser: one format) and a simulated teacher are measured
alike.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from harness.human.controls import COMMANDS
from harness.teachers.base import FeedbackContext, Teacher
from harness.teachers.oracle import oracle_feedback

if TYPE_CHECKING:  # the statistics load no torch; a Session's module does (its config)
    from harness.human.session import Session


@dataclass(frozen=True)
class EpisodeLog:
    """One taught run, per episode (episode 1 first)."""

    returns: np.ndarray
    """Training return of each episode."""
    shares: np.ndarray
    """Share of the episode's steps on which feedback was given, in [0, 1]."""
    lengths: np.ndarray | None = None
    """Steps per episode; None where the log does not say (the authors' Mountain Car logs)."""

    def __post_init__(self) -> None:
        n = len(self.shares)
        if len(self.returns) != n or (self.lengths is not None and len(self.lengths) != n):
            raise ValueError("returns, shares and lengths need one entry per episode")


def quit_episode(shares: np.ndarray) -> int | None:
    """The first episode (from 1) of the silence that lasts to the end of the run; None if the last has feedback."""
    given = np.flatnonzero(np.asarray(shares, np.float64) > 0)
    if len(given) and given[-1] == len(shares) - 1:
        return None
    return int(given[-1]) + 2 if len(given) else 1


def window_means(returns: np.ndarray, window: int) -> np.ndarray:
    """m[e - 1] = mean of the ``window`` returns before episode e (NaN while fewer have finished).

    This is what QuitTeacher compares with its threshold during episode e.
    """
    r = np.asarray(returns, np.float64)
    out = np.full(len(r), np.nan)
    c = np.concatenate([[0.0], np.cumsum(r)])
    for e in range(window + 1, len(r) + 1):
        out[e - 1] = (c[e - 1] - c[e - 1 - window]) / window
    return out


@dataclass
class StepTrace:
    """Every step of a run as the teacher saw it."""

    act_dim: int
    episode: list[int] = field(default_factory=list)
    """Training episode of each step (from 1)."""
    h: list[np.ndarray] = field(default_factory=list)
    """The h given (zeros where no feedback came)."""
    given: list[bool] = field(default_factory=list)
    """Whether feedback came (a nonzero h)."""
    judged: list[np.ndarray] = field(default_factory=list)
    """The resolution-d oracle's h for this step's own state and action (its error-free judgement)."""

    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        shape = (len(self.given), self.act_dim)
        return (np.asarray(self.episode, np.int64), np.asarray(self.given, bool),
                np.asarray(self.h, np.float64).reshape(shape), np.asarray(self.judged, np.float64).reshape(shape))

    def episode_log(self, returns: np.ndarray) -> EpisodeLog:
        """The per-episode view of the trace (its finished episodes)."""
        ep, given, _, _ = self.arrays()
        n = len(returns)
        lengths = np.array([(ep == e).sum() for e in range(1, n + 1)], np.int64)
        shares = np.array([given[ep == e].mean() if lengths[e - 1] else 0.0 for e in range(1, n + 1)])
        return EpisodeLog(np.asarray(returns, np.float64), shares, lengths)


class TracingTeacher:
    """Passes ``inner`` through unchanged and records a StepTrace; draws no random numbers.

    ``expert`` and ``d`` (in action units) give the ``judged`` column: the
    oracle's verdict on the step's own (obs, action), for the delay fit.
    """

    def __init__(self, inner: Teacher, expert, d: np.ndarray, act_dim: int) -> None:
        self.inner, self.expert, self.d = inner, expert, np.broadcast_to(np.asarray(d, np.float64), (act_dim,))
        self.name = inner.name
        self.trace = StepTrace(act_dim)

    @property
    def last_was_error(self) -> bool:
        return self.inner.last_was_error

    @property
    def last_flips(self) -> int:
        return self.inner.last_flips

    def attach(self, env) -> None:
        attach = getattr(self.inner, "attach", None)
        if callable(attach):
            attach(env)

    def feedback(self, obs: np.ndarray, action: np.ndarray, ctx: FeedbackContext) -> np.ndarray | None:
        judged = oracle_feedback(self.expert(obs), action, self.d)
        h = self.inner.feedback(obs, action, ctx)  # may raise EndSession: the step is then not recorded
        given = h is not None and bool(np.any(h))
        t = self.trace
        t.episode.append(ctx.episode)
        t.h.append(np.zeros(t.act_dim) if h is None else np.asarray(h, np.float64))
        t.given.append(given)
        t.judged.append(judged.astype(np.float64))
        return h


def run_lengths(given: np.ndarray, episode: np.ndarray, value: bool) -> np.ndarray:
    """Lengths of the maximal stretches of ``given == value`` inside each episode (cut at episode ends)."""
    out: list[int] = []
    for e in np.unique(episode):
        g = given[episode == e]
        n = 0
        for x in g:
            if x == value:
                n += 1
            elif n:
                out.append(n)
                n = 0
        if n:
            out.append(n)
    return np.asarray(out, np.int64)


def transitions(given: np.ndarray, episode: np.ndarray) -> tuple[float, float]:
    """(P(given next | given), P(silent next | silent)) over consecutive steps of one episode; NaN if none."""
    same = episode[1:] == episode[:-1]
    a, b = given[:-1][same], given[1:][same]
    on = float((a & b).sum() / a.sum()) if a.any() else float("nan")
    off = float((~a & ~b).sum() / (~a).sum()) if (~a).any() else float("nan")
    return on, off


def lag_agreement(trace: StepTrace, max_lag: int) -> np.ndarray:
    """For k = 0..max_lag: the share of given components whose sign equals the oracle's judgement k steps earlier.

    Only components where that judgement is nonzero count, and only steps with
    a step k earlier in the same episode. A teacher that judges with delay k
    peaks at k.
    """
    ep, given, h, judged = trace.arrays()
    out = np.full(max_lag + 1, np.nan)
    idx = np.flatnonzero(given)
    for k in range(max_lag + 1):
        t = idx[idx >= k]
        t = t[ep[t - k] == ep[t]]
        hk, jk = h[t], judged[t - k]
        counted = (hk != 0) & (jk != 0)
        if counted.any():
            out[k] = float((hk[counted] == jk[counted]).mean())
    return out


def trace_session(session, expert=None) -> tuple[StepTrace, list[float]]:
    """Replay a recorded ``ppmp teach`` session (exactly, as ``ppmp teach --replay``) and trace every step.

    Returns the trace and the replay's training returns (equal to the
    session's when the replay is exact). ``expert`` defaults to the env's
    oracle expert, with the config's resolution d (0.125 of the range).
    """
    # gymnasium and the loop (torch) only for a replay: the statistics, and calibration.py's fits, are numpy
    import gymnasium as gym

    from harness.human.teach import replay_session, replay_teacher  # torch (above)
    from harness.teachers.experts import EXPERTS

    config = session.run_config()
    env = gym.make(config.env_id)
    span = np.asarray(env.action_space.high, np.float64) - np.asarray(env.action_space.low, np.float64)
    env.close()
    if expert is None:
        if config.env_id not in EXPERTS:
            raise ValueError(f"no oracle expert for {config.env_id!r} to judge the session's steps")
        expert = EXPERTS[config.env_id]
    tracer = TracingTeacher(replay_teacher(session), expert, 0.125 * span, span.shape[0])
    result, _ = replay_session(session, None, teacher=tracer)
    return tracer.trace, result.train_returns


@dataclass(frozen=True)
class Latencies:
    """What browser sessions measured, one entry per press of a feedback key made while the env ran."""

    lag: np.ndarray
    """Env steps from the state on screen at the press to the step whose feedback it reached (>= 1; presses
    while paused, which reach the step on screen, and presses across an episode's end are left out)."""
    display_to_key: np.ndarray
    """Seconds from that frame being drawn to the press (the page's clock); NaN where unknown."""
    rtt: np.ndarray
    """The round trip last measured at the press, in seconds; NaN before the first."""

    @property
    def presses(self) -> int:
        return len(self.lag)


def latencies(sessions: Iterable[Session]) -> Latencies:
    """The presses of every session's feedback keys, pooled (window sessions measure none)."""
    lag, shown, rtt = [], [], []
    for session in sessions:
        for k in session.inputs:
            if not k.down or k.key is None or k.key in COMMANDS or k.lag is None or k.lag < 1:
                continue
            lag.append(k.lag)
            shown.append(np.nan if k.display_to_key is None else k.display_to_key)
            rtt.append(np.nan if k.rtt is None else k.rtt)
    return Latencies(np.asarray(lag, np.int64), np.asarray(shown, np.float64), np.asarray(rtt, np.float64))
