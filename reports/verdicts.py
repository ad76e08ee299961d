"""The rules every verdict uses: superiority, equivalence, consistency, and how tests add up to a verdict.

One data model for every verdict script (studies/claims.py, the fidelity and extension verdicts), as rliable's
library.py is for its estimates. Values are per-run arrays, shape (n_runs,); the estimates are reports.metrics'
(IQM with a stratified bootstrap CI, P(A > B) with its CI). The rules are those of studies/rules-v2.md:

- superiority: A is *better* than B when the 95% CI of P(A > B) lies above 0.5 (*worse* below, else *not
  separated*); with n <= 5 on either side it also needs the exact one-sided Mann-Whitney test at p < 0.05 (G2);
- equivalence, two-sided and the only one (G3): a change is *within the margin* when its whole 95% CI lies in
  (-margin, +margin), *beyond* it (worse or better, said) when the whole CI lies outside, else *inconclusive*;
- aggregation (G1): a universal claim does not hold when any test contradicts it.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy import stats

from reports import metrics

HOLDS, PART, NOT_HOLD, NOT_MEASURED = "holds", "holds in part", "does not hold", "not measured"
INCONCLUSIVE = "inconclusive"
VERDICT_WORDS = (HOLDS, PART, INCONCLUSIVE, NOT_HOLD, NOT_MEASURED)
BETTER, WORSE, TIE = "better", "worse", "not separated"
WITHIN, BEYOND = "within the margin", "beyond the margin"
BEYOND_WORSE, BEYOND_BETTER = "beyond the margin, worse", "beyond the margin, better"
#: The equivalence margin, as a share of the env's normalised range R_oracle - R_random.
EQUIVALENCE_MARGIN = 0.10
#: At or below this many runs a side, superiority also needs the exact rank test (rules v2, G2).
SMALL_N = 5
#: The exact rank test's level.
RANK_ALPHA = 0.05


def fmt(x: float) -> str:
    """A number as the verdict tables print it: no decimals from 10 up, two below."""
    return "n/a" if not math.isfinite(x) else f"{x:.0f}" if abs(x) >= 10 else f"{x:.2f}"


def rank_p(x: np.ndarray, y: np.ndarray, lower_is_better: bool = False) -> float:
    """The exact one-sided Mann-Whitney p-value that A's values (``x``, shape (n_a,)) are better than B's
    (``y``, shape (n_b,)): greater, or smaller for a lower-is-better metric. Ties make the exact test
    unavailable; scipy then uses the normal approximation."""
    alternative = "less" if lower_is_better else "greater"
    method = "exact" if np.unique(np.concatenate([x, y])).size == x.size + y.size else "asymptotic"
    return float(stats.mannwhitneyu(x, y, alternative=alternative, method=method).pvalue)


@dataclass(frozen=True)
class Comparison:
    """A vs B on one metric in one env and task: IQMs with 95% CIs, P(A > B) with its 95% CI, and the exact
    one-sided rank test in the direction "A better" (``rank_p``; ``rank_p_worse`` the other way)."""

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
    rank_p: float = math.nan
    rank_p_worse: float = math.nan

    @property
    def small(self) -> bool:
        """Few enough runs a side that the bootstrap CI alone decides nothing (G2)."""
        return min(self.n_a, self.n_b) <= SMALL_N

    @property
    def bootstrap_outcome(self) -> str:
        """Better, worse or not separated by the CI of P(A > B) alone (rules v1)."""
        up, down = self.poi_low > 0.5, self.poi_high < 0.5
        if self.lower_is_better:
            up, down = down, up
        return BETTER if up else WORSE if down else TIE

    @property
    def outcome(self) -> str:
        """Better, worse or not separated (rules v2: with few runs the rank test must agree)."""
        said = self.bootstrap_outcome
        if not self.small or said == TIE:
            return said
        p = self.rank_p if said == BETTER else self.rank_p_worse
        return said if p < RANK_ALPHA else TIE

    def text(self, short: str) -> str:
        """One line of evidence; a lower-is-better metric shows P(A < B), the chance that A needs less."""
        from reports.style import agent_label  # matplotlib: only when a line is written

        op = "<" if self.lower_is_better else ">"
        p = f"P({agent_label(self.a)}{op}{agent_label(self.b)})" if self.a != self.b else f"P(first{op}second)"
        poi, low, high = self.poi, self.poi_low, self.poi_high
        if self.lower_is_better:
            poi, low, high = 1 - poi, 1 - high, 1 - low
        rank = f", rank test p = {self.rank_p:.2g}" if self.small and math.isfinite(self.rank_p) else ""
        return (f"{short}{self.task}: {fmt(self.a_iqm)} [{fmt(self.a_low)}, {fmt(self.a_high)}] vs "
                f"{fmt(self.b_iqm)} [{fmt(self.b_low)}, {fmt(self.b_high)}], {p} = {poi:.2f} [{low:.2f}, "
                f"{high:.2f}]{rank}, n = {self.n_a}/{self.n_b}")


def compare_values(x: np.ndarray, y: np.ndarray, *, env: str, a: str, b: str, metric: str, task: str = "",
                   lower_is_better: bool = False, reps: int = 2000, seed: int = 0) -> Comparison | None:
    """The comparison of two sets of run values, shapes (n_a,) and (n_b,); None when a side has no finite one."""
    x, y = x[np.isfinite(x)], y[np.isfinite(y)]
    if x.size == 0 or y.size == 0:
        return None
    rng = np.random.default_rng(seed)
    ia, ib = metrics.interval(x, reps=reps, rng=rng), metrics.interval(y, reps=reps, rng=rng)
    p = metrics.poi_interval(x, y, reps=reps, rng=rng)
    return Comparison(env, a, b, metric, task, x.size, y.size, ia.value, ia.low, ia.high, ib.value, ib.low,
                      ib.high, p.value, p.low, p.high, lower_is_better, rank_p(x, y, lower_is_better),
                      rank_p(x, y, not lower_is_better))


@dataclass(frozen=True)
class Equivalence:
    """A harmful change (a drop, a spread; positive = harm) against the margin: its estimate and 95% CI."""

    env: str
    what: str
    n: str
    """The seeds behind it, as the evidence says them (``3/3``, ``7 trials x 2 seeds``)."""
    change: float
    low: float
    high: float
    margin: float

    @property
    def outcome(self) -> str:
        """The one equivalence rule, two-sided (G3)."""
        if -self.margin < self.low and self.high < self.margin:
            return WITHIN
        if self.low > self.margin:
            return BEYOND_WORSE
        return BEYOND_BETTER if self.high < -self.margin else INCONCLUSIVE

    def text(self, short: str) -> str:
        return (f"{short} {self.what}: {fmt(self.change)} [{fmt(self.low)}, {fmt(self.high)}] against a margin "
                f"of +-{fmt(self.margin)}, n = {self.n}")


def difference(x: np.ndarray, y: np.ndarray, *, env: str, what: str, margin: float, reps: int = 2000,
               ) -> Equivalence | None:
    """IQM of ``x`` minus IQM of ``y`` (shapes (n_x,), (n_y,)) with its bootstrap CI, against ``margin``."""
    x, y = x[np.isfinite(x)], y[np.isfinite(y)]
    if x.size == 0 or y.size == 0:
        return None
    est = metrics.difference_interval(x, y, reps=reps, rng=np.random.default_rng(0))
    return Equivalence(env, what, f"{x.size}/{y.size}", est.value, est.low, est.high, margin)


def verdict(supports: Sequence[bool | None], contradicted: bool = False) -> str:
    """A claim's verdict from each test's support (True; False: does not support it; None: cannot tell).
    ``contradicted``: a universal claim ("every", "all") one of whose tests went the other way (a *worse*, not
    a *not separated*) does not hold (G1)."""
    if not supports:
        return NOT_MEASURED
    if all(x is True for x in supports):
        return HOLDS
    if contradicted:
        return NOT_HOLD
    if any(x is True for x in supports) and any(x is False for x in supports):
        return PART
    return NOT_HOLD if any(x is False for x in supports) else INCONCLUSIVE


def tally(verdicts: Sequence[str]) -> str:
    """'3 hold, 2 hold in part, ...' for the verdict words that occur, in VERDICT_WORDS' order."""
    counts = {w: sum(v == w for v in verdicts) for w in VERDICT_WORDS}
    plural = {HOLDS: "hold", PART: "hold in part", NOT_HOLD: "do not hold", INCONCLUSIVE: "inconclusive",
              NOT_MEASURED: "not measured"}
    return ", ".join(f"{n} {plural[w] if n != 1 else w}" for w, n in counts.items() if n)
