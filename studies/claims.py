"""The paper's claims, one by one, checked against committed results records (docs/guide/results.md).

The table itself is written by studies/claims_report.py (``python -m studies.claims_report``), which judges
the records by these rules (v1) and by studies/claims_v2.py's (v2).

Reads every record under ``--records`` (``reports.record``: the folders ``ppmp report --record``
writes) and the sensitivity study's trials.csv, and writes a Markdown table, one row per claim:
verdict, the numbers behind it and the figure that shows it, plus claims.csv with every comparison.

The rules, the same for every claim (the superiority rule and the greedy measure were fixed before the
first records; the training-return measure was added after the Pendulum and MountainCar records existed;
the equivalence and consistency rules below were committed before the paper-scale record was run):

- Superiority. A comparison "A vs B on metric m" takes the runs of both in one env and task (teacher,
  error rate; an agent without a teacher stands in at every error rate) and gives the IQM of each with
  a 95% bootstrap CI, and P(A > B) with its 95% CI (reports.metrics). A is *better* when that CI lies
  above 0.5, *worse* when below, else *not separated*. "Not separated" is never support for "no
  effect": claims of no effect use the equivalence rule.
- Equivalence ("hardly affected", "no careful tuning"). The margin is EQUIVALENCE_MARGIN (10%) of the
  env's normalised range R_oracle - R_random (reports/normalization.json, full-length episodes). The
  claim's harmful change (the drop in IQM from perfect to erroneous feedback; the spread of the
  sensitivity trials' means) gets a 95% bootstrap CI: *within the margin* when the CI's upper end is
  below the margin, *beyond the margin* when its lower end is above it, else *inconclusive*.
- Consistency (claim 2). The seed standard deviation of the final return, PPMP's against PMP's, with a
  95% bootstrap CI of their difference: *better* when the CI lies above 0 (PMP spreads more).
- Sample efficiency is the AUC (the curve's mean height over the run); final performance the return
  over the last 10% of episodes; feedback the corrected steps. Each is read through a measure: the
  training return (the paper's), or the greedy one (``greedy_measure``: the deployed policy where every
  run logged it, else the actor alone).
- A claim *holds* when every comparison it rests on supports it, *holds in part* when some do and some
  do not, *does not hold* when none does, *inconclusive* when none fails but some cannot tell, and is
  *not measured* when the records have none of its runs. Every comparison reports its seeds (n).
"""

from __future__ import annotations

import gzip
import json
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from reports import metrics as M
from reports.normalization import read_table
from reports.record import CONFIGS, TABLE, Record, read_record
from reports.style import agent_label
from reports.verdicts import (
    BETTER,
    BEYOND,
    EQUIVALENCE_MARGIN,
    INCONCLUSIVE,
    NOT_MEASURED,
    TIE,
    WITHIN,
    WORSE,
    Comparison,
    Equivalence,
    compare_values,
    fmt,
    verdict,
)

#: The env of the sensitivity study (studies/sensitivity*.yaml).
SENSITIVITY_ENV = "Pendulum-v1"
LUNAR = "LunarLanderContinuous-v3"
ENVS = ("Pendulum-v1", "MountainCarContinuous-v0", LUNAR)
SHORT = {"Pendulum-v1": "Pendulum", "MountainCarContinuous-v0": "MountainCar", LUNAR: "LunarLander"}
#: The paper's claims, in the table's order (both rule versions judge these sentences).
PAPER_CLAIMS = (
    "PPMP and PMP beat DDPG and D-COACH in sample efficiency on every env",
    "The predictor (PPMP vs PMP) improves sample efficiency, consistency and final performance, and reduces the "
    "feedback needed",
    "DDPG needs about 200 episodes on Pendulum and is worse elsewhere",
    "PPMP/PMP's final performance is hardly affected by 30% erroneous feedback",
    "D-COACH fails beyond 10% errors",
    "N_Q and N_P need no careful tuning",
    "With the partial oracle, PPMP learns to land and beats the oracle",
    "PPMP needs less feedback than D-COACH",
)


@dataclass(frozen=True)
class Measure:
    """Which columns of the run summaries a claim about returns reads."""

    name: str
    auc: str
    """Sample efficiency: the curve's mean height over the run."""
    final: str
    """Final performance: the last 10% of episodes."""
    reached: str
    """Whether the run met the env's threshold."""
    episodes: str
    """The first episode at the threshold (the run's length when never)."""


#: The paper's measure: the training return, exploration and corrections in it; per episode for the mean over
#: the run and the final return, its 5-episode trailing mean for the episode a threshold is first reached.
TRAIN = Measure("training return", "train_auc", "final_train_return", "train_reached", "train_episodes_to_threshold")
#: The greedy actor alone: no noise, no feedback, no predictor (reports.metrics).
EVAL = Measure("greedy eval: the actor alone", "eval_auc", "final_eval_return", "reached", "episodes_to_threshold")
#: The policy the agent would deploy: PPMP's noise-free Q-filter between actor and predictor, no teacher;
#: the actor for every other agent (agents.base.Agent.act_deployed).
DEPLOYED = Measure("greedy eval: the deployed policy", "deployed_auc", "final_deployed_return", "deployed_reached",
                   "deployed_episodes_to_threshold")


def greedy_measure(summaries: pd.DataFrame) -> Measure:
    """The greedy verdicts judge the deployed policy (for PPMP: what it would run without a teacher) when
    every run of the records logged it; records made before it existed are judged on the actor alone.
    Never a mix: one verdict reads one policy for every agent."""
    deployed = summaries["final_deployed_return"].to_numpy(np.float64)
    evals = np.isfinite(summaries["final_eval_return"].to_numpy(np.float64))
    return DEPLOYED if evals.any() and np.isfinite(deployed[evals]).all() else EVAL


def with_training_measures(summaries: pd.DataFrame, frame: pd.DataFrame) -> pd.DataFrame:
    """The run summaries plus TRAIN's columns, computed from the per-episode frame."""
    rows = {}
    for run_id, run in frame.sort_values(["run_id", "episode"]).groupby("run_id"):
        ep, ret = run["episode"].to_numpy(), run["train_return"].to_numpy(np.float64)
        threshold = M.DEFAULT_THRESHOLDS.get(run["env"].iloc[0], math.inf)
        hit = M.first_reaching(ep, M.trailing_mean(ret), threshold)
        rows[run_id] = {"train_auc": float(np.mean(ret)), "train_reached": hit is not None,
                        "train_episodes_to_threshold": float(hit if hit is not None else ep[-1])}
    return summaries.join(pd.DataFrame.from_dict(rows, orient="index"), on="run_id")


def runs_of(summaries: pd.DataFrame, env: str, agent: str, error_rate: float = 0.0,
            teacher: str = "oracle") -> pd.DataFrame:
    """The agent's runs in one env and task; an agent without a teacher stands in at every error rate."""
    mine = summaries[(summaries["env"] == env) & (summaries["agent"] == agent)]
    if (mine["teacher"] == "none").any():
        return mine[mine["teacher"] == "none"]
    return mine[(mine["teacher"] == teacher) & np.isclose(mine["error_rate"], error_rate)]


def compare(summaries: pd.DataFrame, env: str, a: str, b: str, metric: str, *, error_a: float = 0.0,
            error_b: float | None = None, teacher: str = "oracle", lower_is_better: bool = False,
            reps: int = 2000) -> Comparison | None:
    """A's runs against B's in ``env`` (B at ``error_b``, default A's error rate)."""
    error_b = error_a if error_b is None else error_b
    x = runs_of(summaries, env, a, error_a, teacher)[metric].to_numpy(np.float64)
    y = runs_of(summaries, env, b, error_b, teacher)[metric].to_numpy(np.float64)
    task = f" {teacher}" if teacher != "oracle" else ""
    if a == b or error_a or error_b:
        task += f" err {error_a:g} vs {error_b:g}" if a == b else f" err {error_a:g}"
    return compare_values(x, y, env=env, a=a, b=b, metric=metric, task=task,
                          lower_is_better=lower_is_better, reps=reps)


def margin_of(env: str) -> float:
    """EQUIVALENCE_MARGIN of the env's R_oracle - R_random (full-length episodes); NaN for an env without them."""
    ref = read_table().get((env, None))
    return EQUIVALENCE_MARGIN * (ref.oracle - ref.random) if ref is not None else math.nan


def drop(summaries: pd.DataFrame, env: str, agent: str, metric: str, error_b: float, reps: int = 2000,
         ) -> Equivalence | None:
    """IQM at error 0 minus IQM at ``error_b`` (the harm erroneous feedback does) against the env's margin."""
    x = runs_of(summaries, env, agent, 0.0)[metric].to_numpy(np.float64)
    y = runs_of(summaries, env, agent, error_b)[metric].to_numpy(np.float64)
    x, y = x[np.isfinite(x)], y[np.isfinite(y)]
    if x.size == 0 or y.size == 0:
        return None
    est = M.difference_interval(x, y, reps=reps, rng=np.random.default_rng(0))
    return Equivalence(env, f"{agent_label(agent)} drop from err 0 to {error_b:g}", f"{x.size}/{y.size}",
                       est.value, est.low, est.high, margin_of(env))


@dataclass(frozen=True)
class Spread:
    """Claim 2's consistency: PPMP's and PMP's seed s.d. of a metric, and the CI of PMP's minus PPMP's."""

    env: str
    metric: str
    n_ppmp: int
    n_pmp: int
    sd_ppmp: float
    sd_pmp: float
    diff: float
    low: float
    high: float

    @property
    def outcome(self) -> str:
        """PPMP more consistent (better) when PMP's s.d. is above PPMP's with the whole CI."""
        return BETTER if self.low > 0 else WORSE if self.high < 0 else TIE

    def text(self, short: str) -> str:
        return (f"{short} seed s.d. of the final return: PPMP {fmt(self.sd_ppmp)} vs PMP {fmt(self.sd_pmp)}, "
                f"PMP - PPMP {fmt(self.diff)} [{fmt(self.low)}, {fmt(self.high)}], n = {self.n_ppmp}/{self.n_pmp}")


def consistency(summaries: pd.DataFrame, env: str, metric: str, reps: int = 2000) -> Spread | None:
    """PPMP's seed spread of ``metric`` against PMP's (None without two runs of each)."""
    x = runs_of(summaries, env, "ppmp")[metric].to_numpy(np.float64)
    y = runs_of(summaries, env, "pmp")[metric].to_numpy(np.float64)
    x, y = x[np.isfinite(x)], y[np.isfinite(y)]
    if x.size < 2 or y.size < 2:
        return None
    d = M.difference_interval(y, x, M.sd_rows, reps=reps, rng=np.random.default_rng(0))
    return Spread(env, metric, x.size, y.size, float(np.std(x, ddof=1)), float(np.std(y, ddof=1)),
                  d.value, d.low, d.high)


@dataclass(frozen=True)
class Test:
    """One test a verdict rests on: its line of evidence (with its outcome) and whether it supports the claim
    (True; False: it does not; None: it cannot tell)."""

    line: str
    support: bool | None
    contradicts: bool = False
    """A test of a universal claim that went the other way (rules v2, G1)."""
    brief: str = ""
    """The test in a few numbers, for the one-row-per-claim table."""


@dataclass(frozen=True)
class Claim:
    """One row of the claims table."""

    claim: str
    verdict: str
    evidence: str
    figure: str
    tests: tuple[Test, ...] = ()
    """The tests one by one (rules v2's rows; v1's rows keep their evidence line only)."""


def v1_outcome(e: Evidence) -> str:
    """Rules v1's reading of a test, as registered: superiority by the CI of P(A > B) alone, whatever n;
    equivalence one-sided (within when the CI's upper end is below the margin, so an improvement of any size
    counts as within); consistency as it is."""
    if isinstance(e, Comparison):
        return e.bootstrap_outcome
    if isinstance(e, Equivalence):
        return WITHIN if e.high < e.margin else BEYOND if e.low > e.margin else INCONCLUSIVE
    return e.outcome


def equivalence_support(e: Equivalence) -> bool | None:
    """Rules v1: within supports, beyond contradicts, inconclusive cannot tell."""
    return {WITHIN: True, BEYOND: False}.get(v1_outcome(e))


Evidence = Comparison | Equivalence | Spread


def rows_of(comparisons: Sequence[Any]) -> list[Any]:
    """The tests that could be made (a comparison without runs on a side is None)."""
    return [c for c in comparisons if c is not None]


def evidence_text(comparisons: Sequence[Evidence], extra: str = "", reading: Callable[[Evidence], str] | None = None,
                  ) -> str:
    """Every test's line and its outcome (``reading``: a rule version's; default the test's own, rules v2)."""
    read = reading or (lambda e: e.outcome)
    body = "; ".join(f"{c.text(SHORT.get(c.env, c.env))} ({read(c)})" for c in comparisons)
    return " ".join(s for s in (body, extra) if s) or "no runs in the records"


@dataclass(frozen=True)
class ClaimInputs:
    """What every claim function reads: the run summaries (reports.metrics.run_summaries, plus
    ``with_training_measures`` for TRAIN), the sensitivity trials, the teachers' own returns per env,
    the bootstrap's replicates and the measure returns are read through."""

    summaries: pd.DataFrame
    trials: pd.DataFrame | None
    teacher_returns: dict[str, np.ndarray]
    reps: int
    measure: Measure
    partial_kind: str = "partial"
    """The teacher kind of claim 7's cells: the analytic partial oracle, or (the authors' conditions) the oracle,
    whose network flies and seldom lands (rules v2, claim 7)."""

    @property
    def envs(self) -> list[str]:
        """The paper's envs that the records have runs of, in the paper's order."""
        return [e for e in ENVS if e in set(self.summaries["env"])]


#: A claim function: its row of the table and the comparisons it rests on.
Verdict = tuple["Claim", list["Evidence"]]


def _claim(text: str, comps: Sequence[Evidence], supports: Sequence[bool | None], figure: str,
           extra: str = "") -> Verdict:
    return Claim(text, verdict(supports), evidence_text(comps, extra, v1_outcome), figure), list(comps)


def sample_efficiency_claim(x: ClaimInputs) -> Verdict:
    """1. PPMP and PMP against DDPG and D-COACH on the AUC, every env, perfect feedback."""
    comps = rows_of([compare(x.summaries, e, a, b, x.measure.auc, reps=x.reps) for e in x.envs
                   for a in ("ppmp", "pmp") for b in ("ddpg", "dcoach")])
    return _claim("PPMP and PMP beat DDPG and D-COACH in sample efficiency on every env",
                  comps, [v1_outcome(c) == BETTER for c in comps], "sample_efficiency.png")


def predictor_claim(x: ClaimInputs) -> Verdict:
    """2. PPMP vs PMP on efficiency, final return and feedback; consistency as the seed spread."""
    comps = rows_of([compare(x.summaries, e, "ppmp", "pmp", m, reps=x.reps, lower_is_better=(m == "total_feedback"))
                   for e in x.envs for m in (x.measure.auc, x.measure.final, "total_feedback")])
    spreads = rows_of([consistency(x.summaries, e, x.measure.final, reps=x.reps) for e in x.envs])
    return _claim("The predictor (PPMP vs PMP) improves sample efficiency, consistency and final performance, "
                  "and reduces the feedback needed", [*comps, *spreads],
                  [v1_outcome(c) == BETTER for c in [*comps, *spreads]], "sample_efficiency.png")


def ddpg_claim(x: ClaimInputs) -> Verdict:
    """3. DDPG: about 200 episodes on Pendulum (so: not at threshold within our budget), worse elsewhere."""
    supports, notes = [], []
    pend = x.summaries[x.summaries["env"] == "Pendulum-v1"]
    for agent in ("ddpg", "ddpg-authors"):
        runs = pend[pend["agent"] == agent]
        if len(runs):
            reached = runs[runs[x.measure.reached].astype(bool)]
            budget = int(runs["budget_episodes"].max())
            first = ", ".join(str(int(v)) for v in sorted(reached[x.measure.episodes])) or "none"
            notes.append(f"Pendulum {agent_label(agent)}: {len(reached)}/{len(runs)} runs reach "
                         f"{runs['threshold'].iloc[0]:g} within {budget} episodes (at episodes {first})")
            supports.append(len(reached) < len(runs))  # "needs about 200": not there within our budget
    comps = rows_of([compare(x.summaries, e, "ppmp", b, x.measure.final, reps=x.reps)
                   for e in x.envs if e != "Pendulum-v1" for b in ("ddpg", "ddpg-authors")])
    supports += [v1_outcome(c) == BETTER for c in comps]
    return _claim("DDPG needs about 200 episodes on Pendulum and is worse elsewhere", comps, supports,
                  "sample_efficiency.png", "; ".join(notes))


def robustness_claim(x: ClaimInputs) -> Verdict:
    """4. PPMP/PMP: the drop in final return from perfect to 30% erroneous feedback, within the margin."""
    drops = rows_of([drop(x.summaries, e, a, x.measure.final, 0.3, reps=x.reps)
                   for e in x.envs for a in ("ppmp", "pmp")])
    return _claim("PPMP/PMP's final performance is hardly affected by 30% erroneous feedback", drops,
                  [equivalence_support(d) for d in drops], "robustness_final.png",
                  f"(margin: {EQUIVALENCE_MARGIN:.0%} of R_oracle - R_random; an improvement under errors counts "
                  "as within)")


def dcoach_errors_claim(x: ClaimInputs) -> Verdict:
    """5. D-COACH beyond 10% errors: worse than with perfect feedback at 20 and 30%."""
    comps = rows_of([compare(x.summaries, e, "dcoach", "dcoach", x.measure.final, error_a=0.0, error_b=err,
                           reps=x.reps) for e in x.envs for err in (0.2, 0.3)])
    return _claim("D-COACH fails beyond 10% errors", comps, [v1_outcome(c) == BETTER for c in comps],
                  "robustness_final.png",
                  "(err 0 vs err 0.2/0.3: 'better' means perfect feedback ended higher, as the claim says)")


def sensitivity_claim(x: ClaimInputs) -> Verdict:
    """6. N_Q and N_P: the spread of the sensitivity trials' means, within the margin."""
    return _sensitivity_claim(x.trials, x.reps), []


def partial_oracle_claim(x: ClaimInputs) -> Verdict:
    """7. The partial oracle on LunarLander: PPMP learns to land (threshold) and beats the teacher."""
    lunar = LUNAR
    comps: list[Evidence] = []
    supports: list[bool | None] = []
    notes = []
    part = runs_of(x.summaries, lunar, "ppmp", 0.0, "partial")
    if len(part) and lunar in x.teacher_returns:
        c = compare_values(part[x.measure.final].to_numpy(np.float64), x.teacher_returns[lunar], env=lunar,
                           a="ppmp", b="teacher", metric=x.measure.final, task=" partial", reps=x.reps)
        comps = rows_of([c])
        supports.append(c is not None and v1_outcome(c) == BETTER)
        landed = int(part[x.measure.reached].astype(bool).sum())
        notes.append(f"{landed}/{len(part)} PPMP runs reach {part['threshold'].iloc[0]:g} (landing) within "
                     f"{int(part['budget_episodes'].max())} episodes")
        supports.append(landed == len(part))
    return _claim("With the partial oracle, PPMP learns to land and beats the oracle", comps, supports,
                  "partial_oracle.png", "; ".join(notes))


def feedback_claim(x: ClaimInputs) -> Verdict:
    """8. Feedback: PPMP needs fewer corrections than D-COACH."""
    comps = rows_of([compare(x.summaries, e, "ppmp", "dcoach", "total_feedback", lower_is_better=True, reps=x.reps)
                   for e in x.envs])
    return _claim("PPMP needs less feedback than D-COACH", comps, [v1_outcome(c) == BETTER for c in comps],
                  "feedback_efficiency.png")


#: The paper's claims in the table's order, one function each.
CLAIMS: tuple[Callable[[ClaimInputs], Verdict], ...] = (
    sample_efficiency_claim, predictor_claim, ddpg_claim, robustness_claim, dcoach_errors_claim,
    sensitivity_claim, partial_oracle_claim, feedback_claim)


def check_claims(summaries: pd.DataFrame, trials: pd.DataFrame | None, teacher_returns: dict[str, np.ndarray],
                 reps: int = 2000, measure: Measure = EVAL) -> tuple[list[Claim], list[Evidence]]:
    """Every claim's verdict (CLAIMS, in order) and every comparison behind them, reading returns through
    ``measure``."""
    inputs = ClaimInputs(summaries, trials, teacher_returns, reps, measure)
    claims: list[Claim] = []
    every: list[Evidence] = []
    for claim in CLAIMS:
        row, comps = claim(inputs)
        claims.append(row)
        every.extend(comps)
    return claims, every


def sensitivity_equivalence(trials: pd.DataFrame | None, reps: int = 2000) -> tuple[Equivalence, str] | None:
    """Claim 6's test: the spread (max - min) of the trials' mean training return, with a bootstrap CI over each
    trial's seeds, against the margin; and a note naming the best and worst trial. None without trials."""
    if trials is None or trials.empty:
        return None
    done = trials[trials["state"] == "COMPLETE"]
    seed_cols = [c for c in done.columns if c.startswith("seed_") and c[5:].isdigit()]
    values = [row[np.isfinite(row)] for row in done[seed_cols].to_numpy(np.float64)]
    means = np.array([v.mean() for v in values])
    # the spread's CI: each trial's seeds resampled with replacement, then max - min of the trials' means
    rng = np.random.default_rng(0)
    replicates = np.stack([v[rng.integers(0, v.size, size=(reps, v.size))].mean(axis=1) for v in values])
    spreads = replicates.max(axis=0) - replicates.min(axis=0)
    low, high = np.quantile(spreads, [0.025, 0.975])
    eq = Equivalence(SENSITIVITY_ENV, "spread of the trials' mean training return", f"{len(done)} trials x "
                     f"{len(seed_cols)} seeds", float(means.max() - means.min()), float(low), float(high),
                     margin_of(SENSITIVITY_ENV))
    best, worst = done.iloc[int(np.argmax(means))], done.iloc[int(np.argmin(means))]
    params = [c for c in ("n_q", "n_p") if c in done]

    def label(r: pd.Series) -> str:
        return ", ".join(f"{p}={int(r[p])}" for p in params)

    return eq, f"trial means from {means.min():.0f} ({label(worst)}) to {means.max():.0f} ({label(best)})"


def _sensitivity_claim(trials: pd.DataFrame | None, reps: int = 2000) -> Claim:
    text = PAPER_CLAIMS[5]
    found = sensitivity_equivalence(trials, reps)
    if found is None:
        return Claim(text, NOT_MEASURED, "no sensitivity study in the records", "sensitivity.png")
    eq, note = found
    evidence = f"{eq.text(SHORT[SENSITIVITY_ENV])} ({v1_outcome(eq)}): {note}"
    return Claim(text, verdict([equivalence_support(eq)]), evidence, "sensitivity.png")


@dataclass(frozen=True)
class Records:
    """What the claims are judged on: the records' run summaries, the sensitivity trials, where each figure is."""

    summaries: pd.DataFrame
    trials: pd.DataFrame | None
    figures: dict[str, str]
    parts: list[Record]
    """The records read, in the order read."""
    trials_file: Path | None


def load(records: Path, parts: Sequence[Path] = ()) -> Records:
    """Every record under ``records`` (or the part folders ``parts``, when given) and the sensitivity trials."""
    frames, read = [], []
    # The combined report's figures (make results-report: RECORDS/all/) first, else each record's own.
    figures = {} if parts else {png.name: str(png) for png in sorted((records / "all").glob("*.png"))}
    tables = [p / TABLE for p in parts if (p / TABLE).is_file()] if parts else sorted(records.glob(f"*/{TABLE}"))
    for table in tables:
        rec = read_record(table)
        frames.append(rec.frame)
        read.append(rec)
        for png in table.parent.glob("*.png"):
            figures.setdefault(png.name, str(png))
    if not frames:
        where = ", ".join(map(str, parts)) if parts else str(records)
        raise SystemExit(f"claims: no results records ({TABLE}) in {where}; expected docs/results/<part>/")
    trial_files = [p / "trials.csv" for p in parts if (p / "trials.csv").is_file()] if parts else sorted(
        records.glob("*/trials.csv"))
    trials_file = next(iter(trial_files), None)
    trials = pd.read_csv(trials_file) if trials_file else None
    if trials_file:
        figures.setdefault("sensitivity.png", str(trials_file.parent / "sensitivity.png"))
    frame = pd.concat(frames, ignore_index=True)
    return Records(with_training_measures(M.run_summaries(frame), frame), trials, figures, read, trials_file)


def teachers_of(rec: Record) -> str:
    """The teacher kinds of a record's runs, each with its expert (analytic, or the authors' network)."""
    path = rec.path / CONFIGS
    if path.is_file():
        configs = json.loads(gzip.decompress(path.read_bytes()))
        kinds = {(t.get("kind", "none"), t.get("expert") or "analytic") for t in
                 ((c.get("teacher") or {}) for c in configs.values())}
    else:  # a record from before the configs were kept: before the authors' expert existed too
        kinds = {(kind, "analytic") for kind in set(rec.frame["teacher"])}
    return ", ".join(kind if kind in ("none", "human") else f"{kind} ({expert})" for kind, expert in sorted(kinds))


def grid_cells(part: str, studies: Path = Path(__file__).parent) -> str:
    """How many cells the part's grid file (studies/<part>.yaml) has, or - without one."""
    from harness.grid.spec import GridError, load_grid  # the grid spec (gymnasium, torch): only for this column

    path = studies / f"{part}.yaml"
    if not path.is_file():
        return "-"
    try:
        return str(len(load_grid(path).cells))
    except GridError:
        return "-"


def records_section(loaded: Records) -> str:
    """Markdown: each part the verdicts rest on, with its runs, seeds, episodes and the commits that made
    them; a warning when the parts' runs come from more than one commit."""
    lines = ["### The records behind the verdicts", "",
             "| part | envs | teachers (expert) | runs | of the grid's cells | seeds per cell | episodes "
             "| commits (runs) |",
             "|---|---|---|---|---|---|---|---|"]
    commits: set[str] = set()
    for rec in loaded.parts:
        runs = rec.frame.groupby("run_id").agg(episodes=("episode", "max"), agent=("agent", "first"),
                                               env=("env", "first"), error_rate=("error_rate", "first"),
                                               teacher=("teacher", "first"))
        per_cell = runs.groupby(["agent", "env", "teacher", "error_rate"]).size()
        seeds = f"{per_cell.min()}" if per_cell.min() == per_cell.max() else f"{per_cell.min()}-{per_cell.max()}"
        made = {str(k): int(v) for k, v in (rec.provenance.get("git_commits") or {}).items()}
        commits |= set(made)
        by = ", ".join(f"`{c[:12]}` ({n})" for c, n in made.items()) or "not recorded"
        eps = f"{runs['episodes'].min()}" if runs["episodes"].nunique() == 1 else \
            f"{runs['episodes'].min()}-{runs['episodes'].max()}"
        lines.append(f"| {rec.name} | {', '.join(sorted(set(runs['env'])))} | {teachers_of(rec)} | {len(runs)} | "
                     f"{grid_cells(rec.name)} | {seeds} | {eps} | {by} |")
    if loaded.trials is not None and loaded.trials_file is not None:
        seed_cols = [c for c in loaded.trials.columns if c.startswith("seed_") and c[5:].isdigit()]
        done = int((loaded.trials["state"] == "COMPLETE").sum())
        lines.append(f"| {loaded.trials_file.parent.name} (sensitivity study) | {SENSITIVITY_ENV} | oracle "
                     f"(analytic) | {done} of {len(loaded.trials)} "
                     f"trials complete | - | {len(seed_cols)} | - | - |")
    lines.append("")
    if len(commits) > 1:
        lines += [f"The records' runs come from {len(commits)} commits: a verdict that compares runs of two parts "
                  "compares two versions of the code (each part's summary.md lists its own).", ""]
    return "\n".join(lines)


#: Each claim's verdict per measure, beside claims.md: what ``--compare`` reads from an earlier record.
VERDICTS = "claims-verdicts.csv"


def verdicts_frame(by_measure: Sequence[tuple[Measure, Sequence[Claim]]]) -> pd.DataFrame:
    """One row per (claim, measure): its verdict."""
    return pd.DataFrame([{"claim": c.claim, "measure": m.name, "verdict": c.verdict}
                         for m, claims in by_measure for c in claims], columns=["claim", "measure", "verdict"])


def changed_section(before: pd.DataFrame, after: pd.DataFrame, before_name: str,
                    title: str = "Which verdicts changed") -> str:
    """Markdown: the claims whose verdict differs between two verdict tables, measure by measure (the greedy
    measures, actor alone or deployed policy, count as one: each record's greedy verdict is judged on what
    its runs logged)."""

    def key(frame: pd.DataFrame) -> pd.Series:
        greedy = frame["measure"].str.startswith("greedy")
        return frame["verdict"].set_axis(pd.MultiIndex.from_arrays(
            [frame["claim"], np.where(greedy, "greedy", frame["measure"])]))

    old, new = key(before), key(after)
    lines = [f"### {title} (against {before_name})", ""]
    rows = [(claim, measure, old.get((claim, measure), NOT_MEASURED), verdict_now)
            for (claim, measure), verdict_now in new.items() if old.get((claim, measure), NOT_MEASURED) != verdict_now]
    if not rows:
        return "\n".join([*lines, "None: every claim has the verdict it had.", ""])
    lines += ["| claim | measure | before | now |", "|---|---|---|---|"]
    lines += [f"| {claim} | {measure} | {was} | **{now}** |" for claim, measure, was, now in rows]
    return "\n".join([*lines, ""])
