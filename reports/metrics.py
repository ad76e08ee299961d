"""Statistics: per-run summaries, then interquartile means with stratified bootstrap CIs.

Definitions follow rliable (Agarwal et al. 2021, "Deep RL at the edge of the
statistical precipice") without depending on the package:

- IQM: the mean of the middle 50% of the scores, ``scipy.stats.trim_mean(x, 0.25)``
  over all runs of all tasks pooled.
- Stratified bootstrap: each replicate resamples the runs *within each task*
  (stratum) with replacement, keeping every task's run count, and recomputes
  the statistic on the pooled resample; the CI is the percentile interval of
  the replicates.
- Probability of improvement P(X > Y): per task, the share of run pairs
  (x_i, y_j) with x_i > y_j, ties counting 1/2 (the Mann-Whitney U statistic
  over N*M); averaged over tasks. Its CI resamples X's and Y's runs
  independently within each task.
- Across tasks (rliable's metrics.py, on normalised scores): IQM and
  optimality gap over the pooled runs, mean and median over the per-task
  means; the performance profile is the pooled fraction of runs with
  score > tau. Array shapes are in each docstring.

Everything here is a pure function of arrays or frames.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd
from scipy.stats import trim_mean

#: Per-env return that counts as solving the task, for "episodes / feedback to reach the threshold".
#: MountainCar and LunarLander: gymnasium's reward_threshold (the authors' LunarLander registers the same 200:
#: the same task, harness/envs.py); Pendulum has none, -300 is the project's learning benchmark's
#: (studies/bench/learning.py): swung up and balanced for most of the episode.
DEFAULT_THRESHOLDS: dict[str, float] = {
    "Pendulum-v1": -300.0,
    "MountainCarContinuous-v0": 90.0,
    "LunarLanderContinuous-v3": 200.0,
    "LunarLanderContinuousAuthors-v2": 200.0,
}
#: A run summary column -> how figures and tables name it.
SCORE_LABELS: dict[str, str] = {"final_eval_return": "final greedy eval return",
                                "final_train_return": "final training return"}
#: The paper's curves: trailing moving average of the training return over 5 episodes.
SMOOTHING_WINDOW = 5
#: "Final return" = the mean over the last 10% of the episodes.
FINAL_FRACTION = 0.1

Statistic = Callable[[np.ndarray], np.ndarray]


@dataclass(frozen=True)
class Estimate:
    """A point estimate with its percentile bootstrap interval."""

    value: float
    low: float
    high: float
    n: int
    """Number of runs (pooled over strata)."""

    @property
    def width(self) -> float:
        return self.high - self.low


# -- aggregates ------------------------------------------------------------------------------------

def iqm(scores: np.ndarray, axis: int | None = None) -> np.ndarray | float:
    """Interquartile mean: drop the lowest and highest 25% and average the rest."""
    return trim_mean(np.asarray(scores, dtype=np.float64), proportiontocut=0.25, axis=axis)


def iqm_rows(samples: np.ndarray) -> np.ndarray:
    """IQM of each row of a (replicates, runs) array; the vectorised statistic for the bootstrap."""
    return trim_mean(samples, proportiontocut=0.25, axis=-1)


def mean_rows(samples: np.ndarray) -> np.ndarray:
    return np.mean(samples, axis=-1)


def _strata(strata: Sequence[np.ndarray] | np.ndarray) -> list[np.ndarray]:
    arrays = [np.asarray(s, dtype=np.float64).ravel() for s in
              (strata if isinstance(strata, (list, tuple)) else [strata])]
    if not arrays or any(a.size == 0 for a in arrays):
        raise ValueError("every stratum needs at least one run")
    return arrays


def stratified_resample(strata: Sequence[np.ndarray], reps: int, rng: np.random.Generator) -> np.ndarray:
    """(reps, total runs): each row resamples every stratum's runs with replacement, then pools them."""
    parts = [s[rng.integers(0, s.size, size=(reps, s.size))] for s in strata]
    return np.concatenate(parts, axis=1)


def interval(strata: Sequence[np.ndarray] | np.ndarray, statistic: Statistic = iqm_rows, reps: int = 2000,
             confidence: float = 0.95, rng: np.random.Generator | None = None) -> Estimate:
    """Point estimate on the pooled runs and the stratified-bootstrap percentile CI.

    ``strata``: one array of run scores per task (a single array = one task).
    """
    arrays = _strata(strata)
    rng = rng if rng is not None else np.random.default_rng(0)
    pooled = np.concatenate(arrays)
    point = float(statistic(pooled[None, :])[0])
    replicates = statistic(stratified_resample(arrays, reps, rng))
    alpha = (1.0 - confidence) / 2.0
    low, high = np.quantile(replicates, [alpha, 1.0 - alpha])
    return Estimate(point, float(low), float(high), int(pooled.size))


def probability_of_improvement(x: Sequence[np.ndarray] | np.ndarray, y: Sequence[np.ndarray] | np.ndarray) -> float:
    """P(X > Y), averaged over tasks; ``x[m]``, ``y[m]`` are the two algorithms' run scores on task m."""
    xs, ys = _strata(x), _strata(y)
    if len(xs) != len(ys):
        raise ValueError(f"x has {len(xs)} tasks and y has {len(ys)}; they must match")
    return float(np.mean([_poi_rows(a[None, :], b[None, :])[0] for a, b in zip(xs, ys, strict=True)]))


def _poi_rows(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Per row: mean over pairs of 1[a > b] + 0.5 * 1[a == b]; a is (R, N), b is (R, M)."""
    diff = a[:, :, None] - b[:, None, :]
    return ((diff > 0) + 0.5 * (diff == 0)).mean(axis=(1, 2))


def sd_rows(samples: np.ndarray) -> np.ndarray:
    """Sample standard deviation (ddof 1) of each row of a (replicates, runs) array: the seed spread."""
    return np.std(samples, axis=-1, ddof=1)


def difference_interval(x: np.ndarray, y: np.ndarray, statistic: Statistic = iqm_rows, reps: int = 2000,
                        confidence: float = 0.95, rng: np.random.Generator | None = None) -> Estimate:
    """statistic(X) - statistic(Y) with a percentile CI that resamples X's and Y's runs independently.

    ``x`` (N_x,), ``y`` (N_y,): one task each. ``n`` of the result is N_x + N_y.
    """
    a, b = np.asarray(x, np.float64).ravel(), np.asarray(y, np.float64).ravel()
    rng = rng if rng is not None else np.random.default_rng(0)
    point = float(statistic(a[None, :])[0] - statistic(b[None, :])[0])
    replicates = statistic(a[rng.integers(0, a.size, size=(reps, a.size))]) - \
        statistic(b[rng.integers(0, b.size, size=(reps, b.size))])
    alpha = (1.0 - confidence) / 2.0
    low, high = np.quantile(replicates, [alpha, 1.0 - alpha])
    return Estimate(point, float(low), float(high), a.size + b.size)


def poi_interval(x: Sequence[np.ndarray] | np.ndarray, y: Sequence[np.ndarray] | np.ndarray, reps: int = 2000,
                 confidence: float = 0.95, rng: np.random.Generator | None = None) -> Estimate:
    """P(X > Y) with a CI that resamples X's and Y's runs independently within each task."""
    xs, ys = _strata(x), _strata(y)
    if len(xs) != len(ys):
        raise ValueError(f"x has {len(xs)} tasks and y has {len(ys)}; they must match")
    rng = rng if rng is not None else np.random.default_rng(0)
    per_task = []
    for a, b in zip(xs, ys, strict=True):
        ra = a[rng.integers(0, a.size, size=(reps, a.size))]
        rb = b[rng.integers(0, b.size, size=(reps, b.size))]
        per_task.append(_poi_rows(ra, rb))
    replicates = np.mean(per_task, axis=0)
    alpha = (1.0 - confidence) / 2.0
    low, high = np.quantile(replicates, [alpha, 1.0 - alpha])
    return Estimate(probability_of_improvement(xs, ys), float(low), float(high),
                    int(sum(a.size for a in xs)))


# -- across tasks: rliable's aggregate metrics and performance profiles -----------------------------
#
# rliable's library takes ``scores`` as an (N runs, M tasks) matrix; here a task may have its own run
# count, so ``scores`` is that matrix or a list of M arrays, array m of shape (N_m,). Each statistic
# below is vectorised over bootstrap replicates: it takes M arrays of shape (R, N_m) and returns (R,).
# With equal N_m they are rliable's metrics.py definitions exactly.

TaskStatistic = Callable[[Sequence[np.ndarray]], np.ndarray]


def as_tasks(scores: Sequence[np.ndarray] | np.ndarray) -> list[np.ndarray]:
    """(N, M) matrix (rliable's layout, N runs of M tasks) or M arrays (N_m,) -> M float arrays (N_m,)."""
    if isinstance(scores, np.ndarray) and scores.ndim == 2:
        return _strata([scores[:, m] for m in range(scores.shape[1])])
    return _strata(list(scores) if not isinstance(scores, np.ndarray) else scores)


def normalized_score(returns: np.ndarray | float, random: float, oracle: float) -> np.ndarray:
    """(R - R_random) / (R_oracle - R_random): 0 = the random policy, 1 = the oracle expert."""
    if not oracle > random:
        raise ValueError(f"R_oracle {oracle:g} must be above R_random {random:g}")
    return (np.asarray(returns, np.float64) - random) / (oracle - random)


def aggregate_iqm(tasks: Sequence[np.ndarray]) -> np.ndarray:
    """IQM of all runs of all tasks pooled: M arrays (R, N_m) -> (R,). rliable: trim_mean(scores, 0.25, axis=None)."""
    return trim_mean(np.concatenate(tasks, axis=-1), proportiontocut=0.25, axis=-1)


def aggregate_mean(tasks: Sequence[np.ndarray]) -> np.ndarray:
    """Mean over tasks of each task's mean run score: M arrays (R, N_m) -> (R,)."""
    return np.mean([t.mean(axis=-1) for t in tasks], axis=0)


def aggregate_median(tasks: Sequence[np.ndarray]) -> np.ndarray:
    """Median over tasks of each task's mean run score (rliable's aggregate_median): M arrays (R, N_m) -> (R,)."""
    return np.median([t.mean(axis=-1) for t in tasks], axis=0)


def aggregate_optimality_gap(tasks: Sequence[np.ndarray], gamma: float = 1.0) -> np.ndarray:
    """gamma - mean over all runs of min(score, gamma): how far below the oracle (gamma = 1) runs fall.
    M arrays (R, N_m) -> (R,); lower is better."""
    return gamma - np.mean(np.minimum(np.concatenate(tasks, axis=-1), gamma), axis=-1)


#: rliable's four aggregate metrics, in its plots' order.
AGGREGATE_METRICS: dict[str, TaskStatistic] = {
    "median": aggregate_median,
    "IQM": aggregate_iqm,
    "mean": aggregate_mean,
    "optimality gap": aggregate_optimality_gap,
}


def _bootstrap_tasks(tasks: list[np.ndarray], reps: int, rng: np.random.Generator) -> list[np.ndarray]:
    """rliable's StratifiedBootstrap: M arrays (reps, N_m), each task's runs resampled with replacement."""
    return np.split(stratified_resample(tasks, reps, rng), np.cumsum([t.size for t in tasks])[:-1], axis=1)


def _percentiles(replicates: np.ndarray, confidence: float) -> tuple[np.ndarray, np.ndarray]:
    """Percentile interval over axis 0 of the replicates."""
    alpha = (1.0 - confidence) / 2.0
    low, high = np.quantile(replicates, [alpha, 1.0 - alpha], axis=0)
    return low, high


def aggregate_intervals(scores: Sequence[np.ndarray] | np.ndarray,
                        statistics: Mapping[str, TaskStatistic] | None = None, reps: int = 2000,
                        confidence: float = 0.95, rng: np.random.Generator | None = None) -> dict[str, Estimate]:
    """Each statistic on the runs, with a stratified-bootstrap percentile CI (strata = tasks).

    ``scores``: (N, M) or M arrays (N_m,) of normalised run scores. Every statistic is computed on the
    same ``reps`` resamples, as rliable's ``get_interval_estimates`` does with a vector-valued function.
    """
    tasks = as_tasks(scores)
    statistics = AGGREGATE_METRICS if statistics is None else statistics
    rng = rng if rng is not None else np.random.default_rng(0)
    resampled = _bootstrap_tasks(tasks, reps, rng)
    n = int(sum(t.size for t in tasks))
    out = {}
    for name, stat in statistics.items():
        low, high = _percentiles(stat(resampled), confidence)
        out[name] = Estimate(float(stat([t[None, :] for t in tasks])[0]), float(low), float(high), n)
    return out


def score_distribution(tasks: Sequence[np.ndarray], taus: np.ndarray) -> np.ndarray:
    """Fraction of all runs (pooled over tasks) with score > tau: M arrays (R, N_m), taus (T,) -> (R, T).
    rliable's run-score distribution, ``mean(scores > tau)``; strictly above."""
    pooled = np.concatenate(tasks, axis=-1)
    return (pooled[:, :, None] > np.asarray(taus, np.float64)[None, None, :]).mean(axis=1)


@dataclass(frozen=True)
class Profile:
    """A performance profile: at each tau, the fraction of runs above it, with its CI band."""

    taus: np.ndarray
    """(T,) thresholds on the normalised score."""
    fraction: np.ndarray
    """(T,) fraction of runs with score > tau."""
    low: np.ndarray
    """(T,) lower end of the stratified-bootstrap percentile CI."""
    high: np.ndarray
    """(T,) upper end."""
    n: int
    """Runs pooled over tasks."""


def performance_profile(scores: Sequence[np.ndarray] | np.ndarray, taus: np.ndarray, reps: int = 2000,
                        confidence: float = 0.95, rng: np.random.Generator | None = None) -> Profile:
    """rliable's ``create_performance_profile`` (run-score distribution) for one algorithm.

    ``scores``: (N, M) or M arrays (N_m,); ``taus``: (T,). The band resamples runs within tasks.
    """
    tasks = as_tasks(scores)
    taus = np.asarray(taus, np.float64)
    rng = rng if rng is not None else np.random.default_rng(0)
    low, high = _percentiles(score_distribution(_bootstrap_tasks(tasks, reps, rng), taus), confidence)
    point = score_distribution([t[None, :] for t in tasks], taus)[0]
    return Profile(taus, point, low, high, int(sum(t.size for t in tasks)))


# -- per-run summaries -----------------------------------------------------------------------------

def trailing_mean(values: np.ndarray, window: int = SMOOTHING_WINDOW) -> np.ndarray:
    """Mean of the last ``window`` values at each point (fewer at the start), as the paper smooths."""
    return pd.Series(np.asarray(values, np.float64)).rolling(window, min_periods=1).mean().to_numpy()


def normalized_auc(x: np.ndarray, y: np.ndarray) -> float:
    """Trapezoidal area under y(x) divided by the x span: the curve's mean height, in y's units."""
    x, y = np.asarray(x, np.float64), np.asarray(y, np.float64)
    keep = ~np.isnan(y)
    x, y = x[keep], y[keep]
    if y.size == 0:
        return math.nan
    if y.size == 1:
        return float(y[0])
    return float(np.trapezoid(y, x) / (x[-1] - x[0]))


def final_mean(episodes: np.ndarray, values: np.ndarray, fraction: float = FINAL_FRACTION) -> float:
    """Mean of the values logged in the last ``fraction`` of the episodes (at least the last one)."""
    episodes, values = np.asarray(episodes), np.asarray(values, np.float64)
    keep = ~np.isnan(values)
    episodes, values = episodes[keep], values[keep]
    if values.size == 0:
        return math.nan
    n = int(episodes.max())
    cutoff = n - max(1, math.ceil(fraction * n))
    tail = values[episodes > cutoff]
    return float(tail.mean() if tail.size else values[-1])


def first_reaching(episodes: np.ndarray, values: np.ndarray, threshold: float) -> int | None:
    """The first episode whose value is at least ``threshold``, or None."""
    values = np.asarray(values, np.float64)
    hit = np.flatnonzero(values >= threshold)
    return int(np.asarray(episodes)[hit[0]]) if hit.size else None


SUMMARY_COLUMNS = ["eval_auc", "final_eval_return", "final_deployed_return", "final_train_return", "total_feedback",
                   "episodes_to_threshold", "env_steps_to_threshold", "feedback_to_threshold", "reached",
                   "threshold", "threshold_signal", "budget_episodes", "budget_env_steps",
                   "saturated_episodes", "collapsed_episodes", "final_saturated", "deployed_auc", "deployed_reached",
                   "deployed_episodes_to_threshold"]
#: An episode counts as saturated (collapsed) when at least this share of the actor's probe states is
#: saturated (of its steps had G collapsed): agents/actor_critic.py SATURATION_THRESHOLD, agents/ppmp.py.
HEALTH_MAJORITY = 0.5


def share_of_episodes(values: np.ndarray, majority: float = HEALTH_MAJORITY) -> float:
    """Share of the episodes (with a value) whose value is at least ``majority``; NaN if none has one."""
    values = np.asarray(values, np.float64)
    values = values[np.isfinite(values)]
    return float(np.mean(values >= majority)) if values.size else math.nan


def _column(run: pd.DataFrame, name: str) -> np.ndarray:
    """A per-episode column as floats; all NaN for a frame made without it (the authors' logs)."""
    return run[name].to_numpy(np.float64) if name in run else np.full(len(run), math.nan)


def summarize_run(run: pd.DataFrame, threshold: float) -> dict[str, object]:
    """One run's frame (sorted by episode) -> its summary numbers.

    The threshold is met on the greedy-eval return where the run has
    evaluations, else on the 5-episode trailing mean of the training return.
    A run that never meets it counts as the whole budget (episodes, env
    steps, feedback), a lower bound: ``reached`` says which runs did.
    """
    ep = run["episode"].to_numpy()
    evals = run["eval_return"].to_numpy(np.float64)
    has_eval = bool(np.isfinite(evals).any())
    signal = evals if has_eval else trailing_mean(run["train_return"].to_numpy())
    hit = first_reaching(ep, signal, threshold)
    cum = run["feedback_cumulative"].to_numpy(np.float64)
    steps = run["env_steps"].to_numpy(np.float64)
    at = (int(np.flatnonzero(ep == hit)[0]) if hit is not None else len(ep) - 1)
    deployed, saturated = _column(run, "deployed_return"), _column(run, "actor_saturated")
    return {
        "eval_auc": normalized_auc(ep, evals) if has_eval else math.nan,
        "final_eval_return": final_mean(ep, evals) if has_eval else math.nan,
        "final_deployed_return": final_mean(ep, deployed) if np.isfinite(deployed).any() else math.nan,
        "final_train_return": final_mean(ep, run["train_return"].to_numpy()),
        "total_feedback": float(cum[-1]),
        "episodes_to_threshold": float(hit if hit is not None else ep[-1]),
        "env_steps_to_threshold": float(steps[at]),
        "feedback_to_threshold": float(cum[at]),
        "reached": hit is not None,
        "threshold": float(threshold),
        "threshold_signal": "eval" if has_eval else f"train MA{SMOOTHING_WINDOW}",
        "budget_episodes": int(ep[-1]),
        "budget_env_steps": int(steps[-1]),
        "saturated_episodes": share_of_episodes(saturated),
        "collapsed_episodes": share_of_episodes(_column(run, "selector_collapsed")),
        "final_saturated": float(saturated[-1]) if np.isfinite(saturated[-1]) else math.nan,
        **_deployed(ep, deployed, threshold),
    }


def _deployed(ep: np.ndarray, deployed: np.ndarray, threshold: float) -> dict[str, object]:
    """The deployed policy's AUC and threshold episode, as the greedy eval's (NaN/False without it)."""
    if not np.isfinite(deployed).any():
        return {"deployed_auc": math.nan, "deployed_reached": False, "deployed_episodes_to_threshold": math.nan}
    hit = first_reaching(ep, deployed, threshold)
    return {"deployed_auc": normalized_auc(ep, deployed), "deployed_reached": hit is not None,
            "deployed_episodes_to_threshold": float(hit if hit is not None else ep[-1])}


def run_summaries(frame: pd.DataFrame, thresholds: Mapping[str, float] | None = None) -> pd.DataFrame:
    """One row per run: the run's tags and its summary numbers (envs without a threshold: NaN there)."""
    thresholds = {**DEFAULT_THRESHOLDS, **(thresholds or {})}
    meta = ["run_id", "agent", "env", "error_rate", "seed", "teacher", "participant", "variant"]
    rows = []
    for _, run in frame.sort_values(["run_id", "episode"]).groupby("run_id", sort=False):
        first = run.iloc[0]
        row = {k: first.get(k, "default" if k == "variant" else "") for k in meta}
        row.update(summarize_run(run, thresholds.get(first["env"], math.inf)))
        rows.append(row)
    out = pd.DataFrame(rows, columns=meta + SUMMARY_COLUMNS)
    no_threshold = ~out["env"].isin(list(thresholds))
    out.loc[no_threshold, ["episodes_to_threshold", "env_steps_to_threshold", "feedback_to_threshold",
                           "threshold"]] = math.nan
    return out


# -- grouped aggregates ----------------------------------------------------------------------------

GROUP = ["env", "teacher", "error_rate", "agent"]


def aggregate(summaries: pd.DataFrame, metrics: Sequence[str], by: Sequence[str] = GROUP, reps: int = 2000,
              seed: int = 0) -> pd.DataFrame:
    """Long table: per group and metric, IQM over the group's runs (seeds) with a bootstrap 95% CI."""
    rng = np.random.default_rng(seed)
    rows = []
    for key, group in summaries.groupby(list(by), sort=True):
        for metric in metrics:
            values = group[metric].to_numpy(np.float64)
            values = values[np.isfinite(values)]
            if values.size == 0:
                continue
            est = interval(values, reps=reps, rng=rng)
            rows.append({**dict(zip(by, key, strict=True)), "metric": metric, "iqm": est.value, "ci_low": est.low,
                         "ci_high": est.high, "n": est.n, "reached": int(group["reached"].sum()),
                         "runs": len(group)})
    return pd.DataFrame(rows, columns=[*by, "metric", "iqm", "ci_low", "ci_high", "n", "reached", "runs"])


def curve(frame: pd.DataFrame, value: str, reps: int = 500, seed: int = 0,
          smooth: int | None = None) -> pd.DataFrame:
    """Pointwise IQM and bootstrap 95% CI across runs, per episode where every run has a value.

    ``smooth``: apply a trailing moving average of that many episodes to each run first.
    """
    wide = frame.pivot(index="episode", columns="run_id", values=value).sort_index()
    if smooth:
        wide = wide.apply(lambda col: pd.Series(trailing_mean(col.to_numpy(), smooth), index=col.index))
    wide = wide.dropna(how="any")
    if wide.empty:
        return pd.DataFrame(columns=["episode", "iqm", "ci_low", "ci_high", "n"])
    values = wide.to_numpy(np.float64)  # (episodes, runs)
    rng = np.random.default_rng(seed)
    n = values.shape[1]
    idx = rng.integers(0, n, size=(reps, n))  # one resample of runs shared by every episode
    lows, highs = [], []
    for start in range(0, values.shape[0], 256):
        chunk = values[start:start + 256][:, idx]  # (episodes, reps, runs)
        stats = trim_mean(chunk, 0.25, axis=2)
        lo, hi = np.quantile(stats, [0.025, 0.975], axis=1)
        lows.append(lo)
        highs.append(hi)
    return pd.DataFrame({"episode": wide.index.to_numpy(), "iqm": iqm(values, axis=1),
                         "ci_low": np.concatenate(lows), "ci_high": np.concatenate(highs), "n": n})


def final_metric(summaries: pd.DataFrame) -> str:
    """The final return the tables compare on: the greedy eval's where any run has one, else the training
    return (runs without evaluations, or shorter than ``eval_every``)."""
    evals = summaries["final_eval_return"].to_numpy(np.float64)
    return "final_eval_return" if np.isfinite(evals).any() else "final_train_return"


def poi_missing(summaries: pd.DataFrame, reference: str) -> str:
    """Why P(reference > baseline) has no rows, in words a user can act on ("" when it has some)."""
    agents = set(summaries["agent"])
    if reference not in agents:
        return (f"no runs of the reference agent {reference!r} (agents here: {', '.join(sorted(agents))}; "
                "choose one with --reference)")
    ref_envs = set(summaries.loc[summaries["agent"] == reference, "env"])
    others = summaries[(summaries["agent"] != reference) & summaries["env"].isin(ref_envs)]
    if others.empty:
        return f"no other agent has runs on {reference!r}'s env(s) {', '.join(sorted(ref_envs))}"
    return ""


def improvement_table(summaries: pd.DataFrame, reference: str, metric: str = "final_eval_return",
                      reps: int = 2000, seed: int = 0) -> pd.DataFrame:
    """P(reference > baseline) on ``metric`` per (env, teacher, error rate) task and over all tasks.

    A baseline that takes no feedback (teacher ``none``) is the same at every
    error rate, so its runs stand in for it at every error rate of the env.
    """
    rng = np.random.default_rng(seed)
    data = summaries[np.isfinite(summaries[metric].to_numpy(np.float64))]
    ref = data[data["agent"] == reference]
    rows: list[dict[str, Any]] = []
    pooled: dict[Any, list[tuple[np.ndarray, np.ndarray]]] = {}  # baseline agent -> its (x, y) per task
    for (env, teacher, err), ref_task in ref.groupby(["env", "teacher", "error_rate"], sort=True):
        in_env = data[(data["env"] == env) & (data["agent"] != reference)]
        for base, runs in in_env.groupby("agent", sort=True):
            same = runs[(runs["teacher"] == teacher) & (runs["error_rate"] == err)]
            free = runs[runs["teacher"] == "none"]
            task = same if len(same) else free
            if task.empty:
                continue
            x, y = ref_task[metric].to_numpy(), task[metric].to_numpy()
            est = poi_interval(x, y, reps=reps, rng=rng)
            rows.append({"env": env, "teacher": teacher, "error_rate": err, "baseline": base,
                         "metric": metric, "poi": est.value, "ci_low": est.low, "ci_high": est.high,
                         "n_reference": x.size, "n_baseline": y.size})
            pooled.setdefault(base, []).append((x, y))
    for base, pairs in sorted(pooled.items()):
        est = poi_interval([p[0] for p in pairs], [p[1] for p in pairs], reps=reps, rng=rng)
        rows.append({"env": "all tasks", "teacher": "", "error_rate": math.nan, "baseline": base,
                     "metric": metric, "poi": est.value, "ci_low": est.low, "ci_high": est.high,
                     "n_reference": sum(p[0].size for p in pairs), "n_baseline": sum(p[1].size for p in pairs)})
    return pd.DataFrame(rows, columns=["env", "teacher", "error_rate", "baseline", "metric", "poi", "ci_low",
                                       "ci_high", "n_reference", "n_baseline"])
