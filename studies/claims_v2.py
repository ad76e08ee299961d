"""The paper's claims under rules v2 (studies/rules-v2.md, registered before record round 3's first cell).

Each function takes the same ClaimInputs as the v1 claims (studies/claims.py) and returns a verdict with the
tests behind it; the rules (superiority with the small-sample rank test, the two-sided equivalence, universal
aggregation) are reports/verdicts.py's.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import numpy as np

from reports.style import agent_label
from reports.verdicts import (
    BETTER,
    BEYOND_BETTER,
    BEYOND_WORSE,
    HOLDS,
    INCONCLUSIVE,
    WITHIN,
    WORSE,
    Comparison,
    Equivalence,
    fmt,
    verdict,
)
from studies.claims import (
    LUNAR,
    PAPER_CLAIMS,
    SHORT,
    Claim,
    ClaimInputs,
    Evidence,
    Test,
    Verdict,
    compare,
    compare_values,
    consistency,
    drop,
    evidence_text,
    rows_of,
    runs_of,
    sensitivity_equivalence,
)

#: Claim 3: "about 200 episodes" is a median first episode at the threshold in [ABOUT_LOW, ABOUT_HIGH].
ABOUT_LOW, ABOUT_HIGH = 100, 200
#: Claim 7: a run has landed when its final level is at least this (LunarLander's solved threshold).
LANDED = 200.0


#: A test as a claim function hands it over: the evidence (a comparison, an equivalence, or a line of text) and
#: whether it supports the claim.
Item = tuple[Evidence | str, bool | None]


def _line(e: Evidence | str) -> str:
    return e if isinstance(e, str) else f"{e.text(SHORT.get(e.env, e.env))} ({e.outcome})"


def brief(e: Evidence | str) -> str:
    """A test in its deciding numbers: the two IQMs and P(A > B), or the change against the margin."""
    if isinstance(e, str):
        return e
    short = SHORT.get(e.env, e.env)
    if isinstance(e, Comparison):
        op = "<" if e.lower_is_better else ">"
        poi = 1 - e.poi if e.lower_is_better else e.poi
        return (f"{short}{e.task} {agent_label(e.a)} {fmt(e.a_iqm)} vs {agent_label(e.b)} {fmt(e.b_iqm)}, "
                f"P({op}) = {poi:.2f}, n = {e.n_a}/{e.n_b} ({e.outcome})")
    if isinstance(e, Equivalence):
        return f"{short} {e.what}: {fmt(e.change)} [{fmt(e.low)}, {fmt(e.high)}] vs +-{fmt(e.margin)} ({e.outcome})"
    return f"{short} seed s.d. PPMP {fmt(e.sd_ppmp)} vs PMP {fmt(e.sd_pmp)} ({e.outcome})"


def _claim(index: int, items: Sequence[Item], figure: str, notes: str = "", universal: bool = False) -> Verdict:
    """A v2 row from its tests; in a ``universal`` claim a comparison that went the other way (worse) makes it
    not hold (G1), and is named."""
    contradicting = [e for e, _ in items if universal and not isinstance(e, str) and e.outcome == WORSE]
    tests = tuple(Test(_line(e), support, e in contradicting, brief(e)) for e, support in items)
    said = verdict([t.support for t in tests], contradicted=bool(contradicting))
    comps = [e for e, _ in items if not isinstance(e, str)]
    extra = [e for e, _ in items if isinstance(e, str)]
    evidence = evidence_text(comps, " ".join(s for s in (*extra, notes) if s))
    return Claim(PAPER_CLAIMS[index], said, evidence, figure, tests), comps


def sample_efficiency_claim(x: ClaimInputs) -> Verdict:
    """1. PPMP and PMP against DDPG and D-COACH on the AUC, every env; universal (G1)."""
    comps = rows_of([compare(x.summaries, e, a, b, x.measure.auc, reps=x.reps) for e in x.envs
                     for a in ("ppmp", "pmp") for b in ("ddpg", "dcoach")])
    return _claim(0, [(c, _superior(c)) for c in comps], "sample_efficiency.png", universal=True)


def predictor_claim(x: ClaimInputs) -> Verdict:
    """2. PPMP vs PMP on efficiency, final return and feedback; consistency as the seed spread."""
    comps = rows_of([compare(x.summaries, e, "ppmp", "pmp", m, reps=x.reps,
                             lower_is_better=(m == "total_feedback"))
                     for e in x.envs for m in (x.measure.auc, x.measure.final, "total_feedback")])
    spreads = rows_of([consistency(x.summaries, e, x.measure.final, reps=x.reps) for e in x.envs])
    return _claim(1, [(c, _superior(c)) for c in [*comps, *spreads]], "sample_efficiency.png")


def first_at_threshold(x: ClaimInputs, agent: str) -> tuple[float, int, int, str] | None:
    """Pendulum: the median DDPG run's first episode at the threshold (inf when the median run never got
    there), the budget, the runs, and the per-run episodes as a note; None without runs."""
    pend = x.summaries[(x.summaries["env"] == "Pendulum-v1") & (x.summaries["agent"] == agent)]
    if pend.empty:
        return None
    reached = pend[x.measure.reached].astype(bool).to_numpy()
    first = np.where(reached, pend[x.measure.episodes].to_numpy(np.float64), math.inf)
    budget = int(pend["budget_episodes"].max())
    shown = ", ".join("never" if not math.isfinite(v) else str(int(v)) for v in sorted(first))
    return float(np.median(first)), budget, len(pend), shown


def about_200(median: float, budget: int) -> bool | None:
    """Rules v2, claim 3: supports in [100, 200], contradicts below 100 or past 200, cannot tell when the median
    run has not got there within a budget shorter than 200."""
    if median < ABOUT_LOW:
        return False
    if median <= ABOUT_HIGH:
        return True
    return False if budget >= ABOUT_HIGH else None


def ddpg_claim(x: ClaimInputs) -> Verdict:
    """3. DDPG: the median run's first episode at -300 on Pendulum about 200; worse elsewhere (universal)."""
    items: list[Item] = []
    for agent in ("ddpg", "ddpg-authors"):
        found = first_at_threshold(x, agent)
        if found is None:
            continue
        median, budget, n, shown = found
        support = about_200(median, budget)
        med = "never" if not math.isfinite(median) else f"{median:g}"
        said = {True: "about 200", False: "not about 200", None: "cannot tell within the budget"}[support]
        items.append((f"Pendulum {agent_label(agent)}: the median run's first episode at the threshold {med} "
                      f"within {budget} episodes ({shown}), n = {n} ({said}: [{ABOUT_LOW}, {ABOUT_HIGH}])", support))
    comps = rows_of([compare(x.summaries, e, "ppmp", b, x.measure.final, reps=x.reps)
                     for e in x.envs if e != "Pendulum-v1" for b in ("ddpg", "ddpg-authors")])
    # "worse elsewhere" is universal; the Pendulum sentence is one test per DDPG variant
    return _claim(2, [*items, *((c, _superior(c)) for c in comps)], "sample_efficiency.png", universal=True)


def _two_sided(e: Equivalence) -> bool | None:
    """Claim 4: within supports, beyond either way contradicts (affected), inconclusive cannot tell."""
    return {WITHIN: True, BEYOND_WORSE: False, BEYOND_BETTER: False}.get(e.outcome)


def robustness_claim(x: ClaimInputs) -> Verdict:
    """4. PPMP/PMP: the change in final return from perfect to 30% erroneous feedback, two-sided (G3)."""
    drops = rows_of([drop(x.summaries, e, a, x.measure.final, 0.3, reps=x.reps)
                     for e in x.envs for a in ("ppmp", "pmp")])
    return _claim(3, [(d, _two_sided(d)) for d in drops], "robustness_final.png",
                  "(the drop is err 0 minus err 0.3; beyond the margin either way is affected)")


def dcoach_test(e: Equivalence, rate: float) -> bool | None:
    """Claim 5: at 10% D-COACH must not fail (within, or better); at 20 and 30% it must fail (beyond, worse)."""
    if rate <= 0.1:
        return {WITHIN: True, BEYOND_BETTER: True, BEYOND_WORSE: False}.get(e.outcome)
    return {BEYOND_WORSE: True, WITHIN: False, BEYOND_BETTER: False}.get(e.outcome)


def dcoach_errors_claim(x: ClaimInputs) -> Verdict:
    """5. D-COACH: not failing at 10%, failing at 20 and 30% (the drop beyond the margin), per env."""
    tests = [(d, rate) for e in x.envs for rate in (0.1, 0.2, 0.3)
             if (d := drop(x.summaries, e, "dcoach", x.measure.final, rate, reps=x.reps)) is not None]
    return _claim(4, [(d, dcoach_test(d, rate)) for d, rate in tests], "robustness_final.png",
                  "(at 0.1 the drop must be within the margin, at 0.2 and 0.3 beyond it)")


def sensitivity_claim(x: ClaimInputs) -> Verdict:
    """6. N_Q and N_P: the spread of the sensitivity trials' means, within the margin (G3)."""
    found = sensitivity_equivalence(x.trials, x.reps)
    if found is None:
        return _claim(5, [], "sensitivity.png", "no sensitivity study in the records")
    eq, note = found
    return _claim(5, [(eq, {WITHIN: True, BEYOND_WORSE: False}.get(eq.outcome))], "sensitivity.png", note)


def partial_oracle_claim(x: ClaimInputs) -> Verdict:
    """7. The partial oracle on LunarLander: PPMP beats the teacher's own returns, and at least half of its runs
    end landed (final level >= 200)."""
    part = runs_of(x.summaries, LUNAR, "ppmp", 0.0, x.partial_kind)
    if part.empty or LUNAR not in x.teacher_returns:
        return _claim(6, [], "partial_oracle.png", "no partial-oracle runs in the records")
    final = part[x.measure.final].to_numpy(np.float64)
    c = compare_values(final, x.teacher_returns[LUNAR], env=LUNAR, a="ppmp", b="teacher", metric=x.measure.final,
                       task=f" {x.partial_kind}", reps=x.reps)
    landed = int((final >= LANDED).sum())
    levels = ", ".join(f"{v:.0f}" for v in final)
    items: list[Item] = [] if c is None else [(c, _superior(c))]
    enough = landed * 2 >= len(part)
    items.append((f"LunarLander {x.partial_kind}: {landed}/{len(part)} PPMP runs end landed (final level >= "
                  f"{LANDED:g}: {levels}) ({'at least half' if enough else 'fewer than half'})", enough))
    return _claim(6, items, "partial_oracle.png")


def feedback_claim(x: ClaimInputs) -> Verdict:
    """8. Feedback: PPMP needs fewer corrections than D-COACH, every env (universal)."""
    comps = rows_of([compare(x.summaries, e, "ppmp", "dcoach", "total_feedback", lower_is_better=True, reps=x.reps)
                     for e in x.envs])
    return _claim(7, [(c, _superior(c)) for c in comps], "feedback_efficiency.png", universal=True)


def _superior(c) -> bool:
    """A superiority test supports the claim when A is better (v2's outcome: with few runs the rank test
    agrees); not separated and worse do not (as in v1)."""
    return c.outcome == BETTER


#: The paper's claims in the table's order, under rules v2.
CLAIMS: tuple[Callable[[ClaimInputs], Verdict], ...] = (
    sample_efficiency_claim, predictor_claim, ddpg_claim, robustness_claim, dcoach_errors_claim,
    sensitivity_claim, partial_oracle_claim, feedback_claim)

__all__ = ["CLAIMS", "HOLDS", "INCONCLUSIVE"]
