"""Fits of the teacher models (harness/teachers/models.py) to feedback statistics; pure functions.

- Fatigue, from an EpisodeLog: the share of steps with feedback in episode i
  is modelled as s_i = s_0 * 0.5 ** (N_i / half_life), N_i the feedback events
  of episodes 1 .. i-1 (shares times lengths), fitted by least squares on the
  episodes before the teacher quit (a grid over the half-life, s_0 in closed
  form for each).
- Quitting after success, from many EpisodeLogs: QuitTeacher goes silent in
  the first episode e whose mean of the last ``window`` returns reaches the
  threshold, so a run that quit at episode q bounds the threshold to
  (max of the earlier window means, the window mean at q], and a run that never
  quit bounds it from below. The fit is the threshold consistent with the most
  runs (ties: the median of the tied candidates), with how many it explains.
- Lapses, from a StepTrace: on and off as the within-episode transition
  frequencies of "feedback given"; delay: the lag of the peak of
  feedback_stats.lag_agreement.
- Delay, measured: where sessions timed their key presses (a browser's,
  feedback_stats.Latencies), the delay model's k_min and k_max are the 10th
  and 90th percentiles of the steps from the state on screen to the step a
  press reached, and ``fit_steps`` reports their median as the delay instead
  of the agreement's peak. What it measures is the delay of the loop (display,
  network, the next step); the person's reaction before the press is what
  the agreement's peak adds on top, and both are reported.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from harness.human.feedback_stats import (
    EpisodeLog,
    Latencies,
    StepTrace,
    lag_agreement,
    quit_episode,
    transitions,
    window_means,
)

#: The half-lives (in feedback events, or episodes of full feedback without lengths) the fatigue fit tries.
HALF_LIFE_GRID = np.logspace(0, 6, 601)


@dataclass(frozen=True)
class FatigueFit:
    initial: float
    """s_0: the fitted share of steps with feedback before any was given."""
    half_life: float
    """Feedback events after which the share halves (episodes of full feedback if the log has no lengths);
    the grid's largest value means no decay was measurable."""
    episodes: int
    """Episodes the fit used (those before the teacher quit)."""
    rmse: float
    """Root mean squared error of the fitted shares."""


def fatigue_curve(given_before: np.ndarray, initial: float, half_life: float) -> np.ndarray:
    """s_0 * 0.5 ** (N / half_life): the fatigue model's share after N events (FatigueTeacher's factor)."""
    return initial * 0.5 ** (np.asarray(given_before, np.float64) / half_life)


def given_before(log: EpisodeLog) -> np.ndarray:
    """N_i: feedback events before episode i (shares times lengths; shares alone where lengths are unknown)."""
    per = log.shares * (log.lengths if log.lengths is not None else 1.0)
    return np.concatenate([[0.0], np.cumsum(per)[:-1]])


def fit_fatigue(log: EpisodeLog, grid: np.ndarray = HALF_LIFE_GRID) -> FatigueFit:
    """The fatigue model fitted to the episodes before the run's final silence (see the module docstring)."""
    q = quit_episode(log.shares)
    n = len(log.shares) if q is None else q - 1
    if n < 2:
        raise ValueError(f"the fatigue fit needs at least 2 episodes with feedback before the teacher quit, got {n}")
    s = np.asarray(log.shares[:n], np.float64)
    x = given_before(log)[:n]
    f = 0.5 ** (x[None, :] / grid[:, None])  # (grid, episodes)
    a = np.clip((f @ s) / np.maximum((f * f).sum(1), 1e-300), 0.0, 1.0)
    sse = ((a[:, None] * f - s[None, :]) ** 2).sum(1)
    best = int(np.argmin(sse))
    return FatigueFit(float(a[best]), float(grid[best]), n, float(math.sqrt(sse[best] / n)))


@dataclass(frozen=True)
class QuitBounds:
    """What one run says about the quit threshold: low < threshold <= high."""

    low: float
    high: float
    quit_at: int | None
    """The first silent episode, None if the run had feedback to its end."""


def quit_bounds(log: EpisodeLog, window: int = 1) -> QuitBounds:
    """The threshold interval one run allows (an empty interval, low >= high, if the rule cannot explain it)."""
    q = quit_episode(log.shares)
    m = window_means(log.returns, window)
    if q is None:
        before = m[np.isfinite(m)]
        return QuitBounds(float(before.max()) if before.size else -math.inf, math.inf, None)
    if q <= window:  # silent before the window filled: no threshold explains it
        return QuitBounds(math.inf, -math.inf, q)
    earlier = m[: q - 1][np.isfinite(m[: q - 1])]
    return QuitBounds(float(earlier.max()) if earlier.size else -math.inf, float(m[q - 1]), q)


@dataclass(frozen=True)
class QuitFit:
    threshold: float
    """The threshold consistent with the most runs."""
    window: int
    consistent: int
    """Runs whose quitting (or not) the threshold explains."""
    runs: int


def fit_quit(logs: Sequence[EpisodeLog], window: int = 1) -> QuitFit:
    """The quit threshold that explains the most runs (see the module docstring)."""
    bounds = [quit_bounds(log, window) for log in logs]
    candidates = sorted({b.high for b in bounds if math.isfinite(b.high)})
    if not candidates:
        raise ValueError("no run quit after its window filled: nothing to fit the quit threshold to")
    counts = np.array([sum(b.low < t <= b.high for b in bounds) for t in candidates])
    tied = [t for t, c in zip(candidates, counts, strict=True) if c == counts.max()]
    return QuitFit(float(np.median(tied)), window, int(counts.max()), len(bounds))


@dataclass(frozen=True)
class DelayFit:
    """The delay model (harness/teachers/models.py DelayConfig) fitted to measured latencies."""

    k_min: int
    """The 10th percentile of the presses' lags, in env steps."""
    k_max: int
    """The 90th percentile."""
    median: float
    """The median lag, in env steps."""
    presses: int
    """Key presses measured."""
    display_to_key: float
    """Median seconds from the frame on screen being drawn to the press (NaN: none measured)."""
    rtt: float
    """Median round trip, in seconds (NaN: none measured)."""

    def model(self) -> dict[str, dict[str, int]]:
        """The teacher-model spec (``TeacherConfig.model``, ``--teacher-model``) of this delay."""
        return {"delay": {"k_min": self.k_min, "k_max": self.k_max}}


def fit_delay(measured: Latencies, low: float = 10.0, high: float = 90.0) -> DelayFit:
    """The delay model's k range from measured lags: the ``low`` and ``high`` percentiles (module docstring)."""
    if measured.presses == 0:
        raise ValueError("no key presses with measured latency (browser sessions time them; window sessions do not)")
    lag = measured.lag.astype(np.float64)
    k_min, k_max = (int(round(float(np.percentile(lag, q)))) for q in (low, high))

    def median(x: np.ndarray) -> float:
        x = x[np.isfinite(x)]
        return float(np.median(x)) if x.size else float("nan")

    return DelayFit(k_min, max(k_max, k_min), float(np.median(lag)), measured.presses,
                    median(measured.display_to_key), median(measured.rtt))


@dataclass(frozen=True)
class StepFit:
    """Delay and lapses from per-step traces."""

    delay: int
    """The delay in env steps: the measured median lag where latencies were given (``measured``), else the lag
    with the best agreement between the feedback and the oracle's earlier judgement (``agreement``)."""
    agreement: tuple[float, ...]
    """Agreement at lags 0 .. max_lag."""
    on: float
    """P(feedback at the next step | feedback now), within episodes."""
    off: float
    """P(no feedback at the next step | none now)."""
    steps: int
    traces: int
    measured: DelayFit | None = None
    """The delay fitted to the sessions' measured latencies, where they had some."""

    @property
    def delay_source(self) -> str:
        """Where ``delay`` came from: measured (latencies) or agreement (the oracle's judgements)."""
        return "agreement" if self.measured is None else "measured"


def finite_mean(values: np.ndarray) -> np.ndarray:
    """Column means of ``values`` (shape (traces, k)) over the finite entries, shape (k,); NaN in a column no
    trace has a value for (a lag longer than every trace, a transition none made), as meant: np.nanmean would
    warn there."""
    finite = np.isfinite(values)
    count = finite.sum(axis=0)
    total = np.where(finite, values, 0.0).sum(axis=0)
    return np.where(count > 0, total / np.maximum(count, 1), np.nan)


def fit_steps(traces: Sequence[StepTrace], max_lag: int = 20, measured: Latencies | None = None) -> StepFit:
    """Delay and lapses pooled over traces (the agreement and transitions are per-trace means); with
    ``measured`` latencies holding presses, the delay is their median lag (``fit_delay``)."""
    if not traces:
        raise ValueError("no traces: per-step statistics need recorded sessions or traced runs")
    agree = finite_mean(np.vstack([lag_agreement(t, max_lag) for t in traces]))
    trans = np.array([transitions(*_given_episode(t)) for t in traces])
    on, off = finite_mean(trans)
    delay_fit = fit_delay(measured) if measured is not None and measured.presses else None
    delay = int(np.nanargmax(agree)) if delay_fit is None else int(round(delay_fit.median))
    return StepFit(delay, tuple(float(a) for a in agree), float(on), float(off),
                   sum(len(t.given) for t in traces), len(traces), delay_fit)


def _given_episode(trace: StepTrace) -> tuple[np.ndarray, np.ndarray]:
    ep, given, _, _ = trace.arrays()
    return given, ep
