"""The paper's claims, one by one, checked against committed results records (README, "Results").

    python -m studies.claims [--records docs/results] [--out docs/results/claims.md]

Reads every record under ``--records`` (``reports.record``: the folders ``ppmp report --record``
writes) and the sensitivity study's trials.csv, and writes a Markdown table, one row per claim:
verdict, the numbers behind it and the figure that shows it, plus claims.csv with every comparison.

The rules were fixed before the records existed and are the same for every claim:

- A comparison "A vs B on metric m" takes the runs of both in one env and task (teacher, error rate;
  an agent without a teacher stands in at every error rate) and gives the IQM of each with a 95%
  bootstrap CI, and P(A > B) with its 95% CI (reports.metrics). A is *better* when that CI lies
  above 0.5, *worse* when below, else *not separated*. With 3 seeds a side, only a consistent
  difference separates: "not separated" is weak evidence of no effect, and the table says n.
- Sample efficiency is the eval AUC (the greedy-eval curve's mean height over the run); final
  performance the greedy-eval return over the last 10% of episodes; feedback the corrected steps.
- A claim *holds* when every comparison it rests on supports it, *holds in part* when some do,
  *does not hold* when none does, and is *not measured* when the records have none of its runs.
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from reports import metrics as M
from reports.record import TABLE, read_record
from reports.style import agent_label

HOLDS, PART, NOT_HOLD, NOT_MEASURED = "holds", "holds in part", "does not hold", "not measured"
BETTER, WORSE, TIE = "better", "worse", "not separated"
ENVS = ("Pendulum-v1", "MountainCarContinuous-v0", "LunarLanderContinuous-v3")
SHORT = {"Pendulum-v1": "Pendulum", "MountainCarContinuous-v0": "MountainCar",
         "LunarLanderContinuous-v3": "LunarLander"}
#: Sensitivity: N_Q x N_P "need no tuning" when the spread of the trials' means stays within this many
#: pooled per-seed standard deviations (the spread one gets from seeds alone).
SENSITIVITY_SPREAD = 2.0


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


#: The paper's measure: the training return (5-episode trailing mean), exploration and corrections in it.
TRAIN = Measure("training return", "train_auc", "final_train_return", "train_reached", "train_episodes_to_threshold")
#: The greedy policy alone: no noise, no feedback, no predictor (reports.metrics).
EVAL = Measure("greedy eval", "eval_auc", "final_eval_return", "reached", "episodes_to_threshold")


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


@dataclass(frozen=True)
class Comparison:
    """A vs B on one metric in one env and task; IQMs with 95% CIs and P(A > B) with its 95% CI."""

    env: str
    a: str
    b: str
    metric: str
    task: str
    n_a: int
    n_b: int
    a_iqm: float
    a_low: float
    a_high: float
    b_iqm: float
    b_low: float
    b_high: float
    poi: float
    poi_low: float
    poi_high: float
    lower_is_better: bool = False

    @property
    def outcome(self) -> str:
        """Whether A is better than B (for a lower-is-better metric, better = lower)."""
        up = self.poi_low > 0.5
        down = self.poi_high < 0.5
        if self.lower_is_better:
            up, down = down, up
        return BETTER if up else WORSE if down else TIE

    def text(self) -> str:
        """One line of evidence; a lower-is-better metric shows P(A < B), the chance that A needs less."""
        op = "<" if self.lower_is_better else ">"
        p = f"P({agent_label(self.a)}{op}{agent_label(self.b)})" if self.a != self.b else f"P(first{op}second)"
        poi, low, high = self.poi, self.poi_low, self.poi_high
        if self.lower_is_better:
            poi, low, high = 1 - poi, 1 - high, 1 - low
        return (f"{SHORT.get(self.env, self.env)}{self.task}: {_fmt(self.a_iqm)} [{_fmt(self.a_low)}, "
                f"{_fmt(self.a_high)}] vs {_fmt(self.b_iqm)} [{_fmt(self.b_low)}, {_fmt(self.b_high)}], "
                f"{p} = {poi:.2f} [{low:.2f}, {high:.2f}], n = {self.n_a}/{self.n_b}")


def _fmt(x: float) -> str:
    return "n/a" if not math.isfinite(x) else f"{x:.0f}" if abs(x) >= 10 else f"{x:.2f}"


def runs_of(summaries: pd.DataFrame, env: str, agent: str, error_rate: float = 0.0,
            teacher: str = "oracle") -> pd.DataFrame:
    """The agent's runs in one env and task; an agent without a teacher stands in at every error rate."""
    mine = summaries[(summaries["env"] == env) & (summaries["agent"] == agent)]
    if (mine["teacher"] == "none").any():
        return mine[mine["teacher"] == "none"]
    return mine[(mine["teacher"] == teacher) & np.isclose(mine["error_rate"], error_rate)]


def compare_values(x: np.ndarray, y: np.ndarray, *, env: str, a: str, b: str, metric: str, task: str = "",
                   lower_is_better: bool = False, reps: int = 2000, seed: int = 0) -> Comparison | None:
    """The comparison of two sets of run values (None when either side has no finite value)."""
    x, y = x[np.isfinite(x)], y[np.isfinite(y)]
    if x.size == 0 or y.size == 0:
        return None
    rng = np.random.default_rng(seed)
    ia, ib = M.interval(x, reps=reps, rng=rng), M.interval(y, reps=reps, rng=rng)
    p = M.poi_interval(x, y, reps=reps, rng=rng)
    return Comparison(env, a, b, metric, task, x.size, y.size, ia.value, ia.low, ia.high, ib.value, ib.low,
                      ib.high, p.value, p.low, p.high, lower_is_better)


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


@dataclass(frozen=True)
class Claim:
    """One row of the claims table."""

    claim: str
    verdict: str
    evidence: str
    figure: str


def verdict(supports: Sequence[bool]) -> str:
    """holds / holds in part / does not hold / not measured from each comparison's support."""
    if not supports:
        return NOT_MEASURED
    if all(supports):
        return HOLDS
    return PART if any(supports) else NOT_HOLD


def _rows(comparisons: Sequence[Comparison | None]) -> list[Comparison]:
    return [c for c in comparisons if c is not None]


def _evidence(comparisons: Sequence[Comparison], extra: str = "") -> str:
    body = "; ".join(f"{c.text()} ({c.outcome})" for c in comparisons)
    return " ".join(s for s in (body, extra) if s) or "no runs in the records"


def check_claims(summaries: pd.DataFrame, trials: pd.DataFrame | None, teacher_returns: dict[str, np.ndarray],
                 reps: int = 2000, measure: Measure = EVAL) -> tuple[list[Claim], list[Comparison]]:
    """Every claim's verdict from the records' run summaries (reports.metrics.run_summaries, plus
    ``with_training_measures`` for TRAIN), reading returns through ``measure``."""
    auc, final = measure.auc, measure.final
    envs = [e for e in ENVS if e in set(summaries["env"])]
    claims: list[Claim] = []
    every: list[Comparison] = []

    def add(text: str, comps: list[Comparison], supports: list[bool], figure: str, extra: str = "",
            forced: str | None = None) -> None:
        every.extend(comps)
        claims.append(Claim(text, forced or verdict(supports), _evidence(comps, extra), figure))

    # 1. Sample efficiency: PPMP and PMP against DDPG and D-COACH, every env, perfect feedback.
    comps = _rows([compare(summaries, e, a, b, auc, reps=reps) for e in envs
                   for a in ("ppmp", "pmp") for b in ("ddpg", "dcoach")])
    add("PPMP and PMP beat DDPG and D-COACH in sample efficiency on every env",
        comps, [c.outcome == BETTER for c in comps], "sample_efficiency.png")

    # 2. The predictor: PPMP vs PMP on efficiency, final return, feedback; consistency as the seed spread.
    comps = _rows([compare(summaries, e, "ppmp", "pmp", m, reps=reps, lower_is_better=(m == "total_feedback"))
                   for e in envs for m in (auc, final, "total_feedback")])
    spread = []
    for e in envs:
        sd = {a: runs_of(summaries, e, a)[final].std() for a in ("ppmp", "pmp")}
        if all(math.isfinite(v) for v in sd.values()):
            spread.append(f"{SHORT[e]} seed s.d. of final return PPMP {sd['ppmp']:.0f} vs PMP {sd['pmp']:.0f}")
    add("The predictor (PPMP vs PMP) improves sample efficiency, consistency and final performance, and "
        "reduces the feedback needed", comps, [c.outcome == BETTER for c in comps], "sample_efficiency.png",
        "; ".join(spread))

    # 3. DDPG: about 200 episodes on Pendulum (so: not at threshold within our budget), worse elsewhere.
    supports, notes, comps = [], [], []
    pend = summaries[summaries["env"] == "Pendulum-v1"]
    for agent in ("ddpg", "ddpg-authors"):
        runs = pend[pend["agent"] == agent]
        if len(runs):
            reached = runs[runs[measure.reached].astype(bool)]
            budget = int(runs["budget_episodes"].max())
            first = ", ".join(str(int(v)) for v in sorted(reached[measure.episodes])) or "none"
            notes.append(f"Pendulum {agent_label(agent)}: {len(reached)}/{len(runs)} runs reach "
                         f"{runs['threshold'].iloc[0]:g} within {budget} episodes (at episodes {first})")
            supports.append(len(reached) < len(runs))  # "needs about 200": not there within our budget
    comps = _rows([compare(summaries, e, "ppmp", b, final, reps=reps)
                   for e in envs if e != "Pendulum-v1" for b in ("ddpg", "ddpg-authors")])
    supports += [c.outcome == BETTER for c in comps]
    add("DDPG needs about 200 episodes on Pendulum and is worse elsewhere", comps, supports,
        "sample_efficiency.png", "; ".join(notes))

    # 4. Robustness of PPMP/PMP: final return at 30% errors not separated from (or above) perfect feedback.
    comps = _rows([compare(summaries, e, a, a, final, error_a=0.0, error_b=0.3, reps=reps)
                   for e in envs for a in ("ppmp", "pmp")])
    add("PPMP/PMP's final performance is hardly affected by 30% erroneous feedback", comps,
        [c.outcome != BETTER for c in comps], "robustness_final.png",
        "(err 0 vs err 0.3: 'better' means perfect feedback ended higher)")

    # 5. D-COACH beyond 10% errors: worse than with perfect feedback at 20 and 30%.
    comps = _rows([compare(summaries, e, "dcoach", "dcoach", final, error_a=0.0, error_b=err,
                           reps=reps) for e in envs for err in (0.2, 0.3)])
    add("D-COACH fails beyond 10% errors", comps, [c.outcome == BETTER for c in comps], "robustness_final.png",
        "(err 0 vs err 0.2/0.3: 'better' means perfect feedback ended higher, as the claim says)")

    # 6. N_Q and N_P: the spread of the trials' means against the spread from seeds alone.
    claims.append(_sensitivity_claim(trials))

    # 7. The partial oracle on LunarLander: PPMP learns to land (threshold) and beats the teacher.
    lunar = "LunarLanderContinuous-v3"
    comps, supports, notes = [], [], []
    part = runs_of(summaries, lunar, "ppmp", 0.0, "partial")
    if len(part) and lunar in teacher_returns:
        c = compare_values(part[final].to_numpy(np.float64), teacher_returns[lunar], env=lunar,
                           a="ppmp", b="teacher", metric=final, task=" partial", reps=reps)
        comps = _rows([c])
        supports.append(c is not None and c.outcome == BETTER)
        landed = int(part[measure.reached].astype(bool).sum())
        notes.append(f"{landed}/{len(part)} PPMP runs reach {part['threshold'].iloc[0]:g} (landing) within "
                     f"{int(part['budget_episodes'].max())} episodes")
        supports.append(landed == len(part))
    add("With the partial oracle, PPMP learns to land and beats the oracle", comps, supports,
        "partial_oracle.png", "; ".join(notes))

    # 8. Feedback: PPMP needs fewer corrections than D-COACH.
    comps = _rows([compare(summaries, e, "ppmp", "dcoach", "total_feedback", lower_is_better=True, reps=reps)
                   for e in envs])
    add("PPMP needs less feedback than D-COACH", comps, [c.outcome == BETTER for c in comps],
        "feedback_efficiency.png")
    return claims, every


def _sensitivity_claim(trials: pd.DataFrame | None) -> Claim:
    text = "N_Q and N_P need no careful tuning"
    if trials is None or trials.empty:
        return Claim(text, NOT_MEASURED, "no sensitivity study in the records", "sensitivity.png")
    done = trials[trials["state"] == "COMPLETE"]
    seed_cols = [c for c in done.columns if c.startswith("seed_") and c[5:].isdigit()]
    values = done[seed_cols].to_numpy(np.float64)
    means = np.nanmean(values, axis=1)
    pooled = float(np.sqrt(np.nanmean(np.nanvar(values, axis=1, ddof=1))))
    spread = float(means.max() - means.min())
    ok = spread <= SENSITIVITY_SPREAD * pooled
    best, worst = done.iloc[int(np.argmax(means))], done.iloc[int(np.argmin(means))]
    params = [c for c in ("n_q", "n_p") if c in done]

    def label(r: pd.Series) -> str:
        return ", ".join(f"{p}={int(r[p])}" for p in params)

    evidence = (f"{len(done)} trials x {len(seed_cols)} seeds: trial means from {worst['value']:.0f} "
                f"({label(worst)}) to {best['value']:.0f} ({label(best)}), a spread of {spread:.0f} against "
                f"a per-seed s.d. of {pooled:.0f} within trials (rule: spread <= {SENSITIVITY_SPREAD:g} s.d.)")
    return Claim(text, HOLDS if ok else NOT_HOLD, evidence, "sensitivity.png")


def markdown(train: Sequence[Claim], greedy: Sequence[Claim], figures: dict[str, str]) -> str:
    """The README's claims table: each claim's verdict on the training return (the paper's measure)
    with its numbers, and its verdict on the greedy policy (numbers in claims-greedy.md);
    ``figures`` maps a figure name to its path (relative to the table's file)."""
    lines = ["| claim | verdict (training return, as the paper) | verdict (greedy eval) "
             "| numbers: training return or feedback, IQM [95% CI], P(A>B) [95% CI] | figure |",
             "|---|---|---|---|---|"]
    for c, g in zip(train, greedy, strict=True):
        fig = f"[{c.figure}]({figures[c.figure]})" if c.figure in figures else c.figure
        lines.append(f"| {c.claim} | **{c.verdict}** | **{g.verdict}** | {c.evidence} | {fig} |")
    return "\n".join(lines) + "\n"


def markdown_one(claims: Sequence[Claim], measure: Measure) -> str:
    """One measure's table with its numbers (claims-greedy.md)."""
    lines = [f"| claim | verdict ({measure.name}) | numbers | figure |", "|---|---|---|---|"]
    lines += [f"| {c.claim} | **{c.verdict}** | {c.evidence} | {c.figure} |" for c in claims]
    return "\n".join(lines) + "\n"


def load(records: Path) -> tuple[pd.DataFrame, pd.DataFrame | None, dict[str, str]]:
    """Run summaries of every record under ``records``, the sensitivity trials, and where each figure is."""
    frames = []
    # The combined report's figures (make results-report: RECORDS/all/) first, else each record's own.
    figures = {png.name: str(png) for png in sorted((records / "all").glob("*.png"))}
    for table in sorted(records.glob(f"*/{TABLE}")):
        rec = read_record(table)
        frames.append(rec.frame)
        for png in table.parent.glob("*.png"):
            figures.setdefault(png.name, str(png))
    if not frames:
        raise SystemExit(f"claims: no results records ({TABLE}) under {records}; expected docs/results/<profile>/")
    trials_file = next(iter(sorted(records.glob("*/trials.csv"))), None)
    trials = pd.read_csv(trials_file) if trials_file else None
    if trials_file:
        figures.setdefault("sensitivity.png", str(trials_file.parent / "sensitivity.png"))
    frame = pd.concat(frames, ignore_index=True)
    return with_training_measures(M.run_summaries(frame), frame), trials, figures


def main(argv: Sequence[str] | None = None) -> int:
    from reports.reference import cached_expert_returns

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--records", type=Path, default=Path("docs/results"))
    ap.add_argument("--out", type=Path, default=Path("docs/results/claims.md"))
    ap.add_argument("--reps", type=int, default=2000)
    ap.add_argument("--teacher-episodes", type=int, default=10)
    args = ap.parse_args(argv)
    summaries, trials, figures = load(args.records)
    teacher = {}
    if (summaries["teacher"] == "partial").any():
        teacher["LunarLanderContinuous-v3"] = np.asarray(cached_expert_returns(
            None, "LunarLanderContinuous-v3", "partial", args.teacher_episodes, None), dtype=np.float64)
    train, train_comps = check_claims(summaries, trials, teacher, args.reps, TRAIN)
    greedy, greedy_comps = check_claims(summaries, trials, teacher, args.reps, EVAL)
    rel = {k: str(Path(v).relative_to(args.out.parent)) if Path(v).is_relative_to(args.out.parent) else v
           for k, v in figures.items()}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(markdown(train, greedy, rel))
    args.out.with_name(args.out.stem + "-greedy.md").write_text(markdown_one(greedy, EVAL))
    pd.DataFrame([{**asdict(c), "measure": m.name, "outcome": c.outcome}
                  for m, comps in ((TRAIN, train_comps), (EVAL, greedy_comps)) for c in comps]).to_csv(
        args.out.with_suffix(".csv"), index=False)
    print(args.out.read_text())
    print(f"wrote {args.out} and {args.out.with_suffix('.csv')}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
