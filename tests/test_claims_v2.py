"""Rules v2 (studies/rules-v2.md, reports/verdicts.py, studies/claims_v2.py) on run summaries whose answer is known
by construction, and the generated claims table that the README carries."""

from __future__ import annotations

import math
import re

import numpy as np
import pandas as pd
import pytest

from reports.verdicts import (
    BETTER,
    BEYOND_BETTER,
    BEYOND_WORSE,
    HOLDS,
    INCONCLUSIVE,
    NOT_HOLD,
    PART,
    TIE,
    WITHIN,
    Equivalence,
    compare_values,
    tally,
    verdict,
)
from studies import claims_v2 as v2
from studies.claims import TRAIN, ClaimInputs, compare, drop, margin_of, v1_outcome
from studies.claims_report import END, START
from tests.conftest import ROOT

PEND, CAR, LUNAR = "Pendulum-v1", "MountainCarContinuous-v0", "LunarLanderContinuous-v3"


def runs(agent: str, env: str, values: list[float], error_rate: float = 0.0, teacher: str = "oracle",
         first: list[float] | None = None, budget: int = 200) -> list[dict]:
    """Runs whose every return measure is ``values``; ``first``: each run's first episode at the threshold
    (inf: never)."""
    teacher = "none" if agent.startswith("ddpg") else teacher
    first = first or [20.0] * len(values)
    return [{"agent": agent, "env": env, "teacher": teacher, "error_rate": error_rate if teacher != "none" else 0.0,
             "seed": i, "train_auc": v, "final_train_return": v, "total_feedback": 100.0 + i,
             "train_reached": math.isfinite(f), "train_episodes_to_threshold": f if math.isfinite(f) else budget,
             "threshold": -300.0, "budget_episodes": budget}
            for i, (v, f) in enumerate(zip(values, first, strict=True))]


def inputs(*parts: list[dict], teacher: dict | None = None, kind: str = "partial") -> ClaimInputs:
    return ClaimInputs(pd.DataFrame([r for p in parts for r in p]), None, teacher or {}, 400, TRAIN, kind)


def test_few_runs_a_side_need_the_exact_rank_test_where_the_bootstrap_collapses():
    """Complete separation: every bootstrap resample gives P = 1 whatever n is; the exact rank test's smallest p
    is 1/C(n_a + n_b, n_a), 0.05 at 3 vs 3 (not below the level), 0.004 at 5 vs 5."""
    three = compare_values(np.array([10.0, 11, 12]), np.array([1.0, 2, 3]), env=PEND, a="x", b="y", metric="m")
    five = compare_values(np.arange(10.0, 15), np.arange(1.0, 6), env=PEND, a="x", b="y", metric="m")
    assert three.poi_low == 1.0 and three.bootstrap_outcome == BETTER and three.rank_p == pytest.approx(0.05)
    assert three.outcome == TIE and v1_outcome(three) == BETTER  # v1 kept its registered reading
    assert five.outcome == BETTER and five.rank_p == pytest.approx(1 / 252)
    worse = compare_values(np.arange(1.0, 6), np.arange(10.0, 15), env=PEND, a="x", b="y", metric="m")
    assert worse.outcome == "worse" and worse.rank_p > 0.99 and worse.rank_p_worse == pytest.approx(1 / 252)
    assert "rank test p = 0.05," in three.text("Pendulum")
    many = compare_values(np.arange(10.0, 16), np.arange(1.0, 7), env=PEND, a="x", b="y", metric="m")
    assert many.outcome == BETTER and "rank test" not in many.text("Pendulum")  # n > 5: the bootstrap decides


@pytest.mark.parametrize(("low", "high", "outcome"), [
    (-5.0, 5.0, WITHIN), (12.0, 30.0, BEYOND_WORSE), (-30.0, -12.0, BEYOND_BETTER), (-12.0, 5.0, INCONCLUSIVE),
    (5.0, 12.0, INCONCLUSIVE)])
def test_equivalence_is_two_sided(low, high, outcome):
    assert Equivalence(PEND, "drop", "5/5", (low + high) / 2, low, high, 10.0).outcome == outcome


def test_a_universal_claim_with_a_worse_test_does_not_hold_and_names_it():
    assert verdict([True, False], contradicted=True) == NOT_HOLD and verdict([True, False]) == PART
    good, bad = [-150.0, -160, -155, -158, -152, -151], [-400.0, -420, -390, -410, -405, -415]
    x = inputs(runs("ppmp", PEND, good), runs("pmp", PEND, good), runs("ddpg", PEND, bad), runs("dcoach", PEND, bad),
               # MountainCar: D-COACH beats both feedback agents
               runs("ppmp", CAR, [10.0, 11, 12, 13, 14, 15]), runs("pmp", CAR, [10.0, 11, 12, 13, 14, 15]),
               runs("ddpg", CAR, [-40.0, -41, -42, -43, -44, -45]), runs("dcoach", CAR, [90.0, 91, 92, 93, 94, 95]))
    row, _ = v2.sample_efficiency_claim(x)
    assert row.verdict == NOT_HOLD and sum(t.contradicts for t in row.tests) == 2
    assert all("MountainCar" in t.line and "D-COACH" in t.line for t in row.tests if t.contradicts)


@pytest.mark.parametrize(("first", "budget", "support"), [
    ([23.0, 26, 35, 41, 45, 49], 200, False),  # well before 100: not "about 200"
    ([120.0, 150, 160, 170, 180, math.inf], 200, True),
    ([120.0, math.inf, math.inf, math.inf, math.inf, math.inf], 200, False),  # the median never gets there
    ([55.0, math.inf, math.inf, math.inf, math.inf, math.inf], 60, None),  # 60 episodes cannot tell
])
def test_claim_3_reads_the_median_runs_first_episode_at_the_threshold(first, budget, support):
    x = inputs(runs("ddpg", PEND, [-500.0] * 6, first=first, budget=budget))
    median, got_budget, n, _ = v2.first_at_threshold(x, "ddpg")
    assert got_budget == budget and n == 6 and v2.about_200(median, budget) is support


def test_claim_4_is_affected_by_a_rise_beyond_the_margin_as_by_a_drop():
    margin = margin_of(PEND)
    x = inputs(runs("ppmp", PEND, [-150.0, -160, -155, -152, -158, -151]),
               runs("ppmp", PEND, [-152.0, -161, -154, -150, -159, -153], error_rate=0.3),
               runs("pmp", PEND, [-700.0, -690, -710, -705, -695, -702]),
               runs("pmp", PEND, [-150.0, -160, -155, -152, -158, -151], error_rate=0.3))
    row, tests = v2.robustness_claim(x)
    outcomes = [t.outcome for t in tests]
    assert outcomes == [WITHIN, BEYOND_BETTER] and row.verdict == PART and margin > 50
    assert v1_outcome(tests[1]) == WITHIN  # v1 read an improvement of any size as within


def test_claim_5_needs_d_coach_unharmed_at_10_percent_and_failing_at_20_and_30():
    base = [-150.0, -160, -155, -152, -158, -151]
    failing = [-800.0, -810, -790, -805, -795, -802]
    holds = inputs(runs("dcoach", PEND, base), runs("dcoach", PEND, base, error_rate=0.1),
                   runs("dcoach", PEND, failing, error_rate=0.2), runs("dcoach", PEND, failing, error_rate=0.3))
    early = inputs(runs("dcoach", PEND, base), runs("dcoach", PEND, failing, error_rate=0.1),
                   runs("dcoach", PEND, failing, error_rate=0.2), runs("dcoach", PEND, failing, error_rate=0.3))
    assert v2.dcoach_errors_claim(holds)[0].verdict == HOLDS
    row = v2.dcoach_errors_claim(early)[0]
    assert row.verdict == PART and [t.support for t in row.tests] == [False, True, True]
    assert drop(early.summaries, PEND, "dcoach", "final_train_return", 0.1).outcome == BEYOND_WORSE


def test_claim_7_counts_the_runs_that_end_landed_not_those_that_once_got_there():
    teacher = {LUNAR: np.array([5.0, 10, -20, 30, 0, 12, -5, 8, 3, 1])}
    landed = inputs(runs("ppmp", LUNAR, [244.0, 277, 208, 245, 265], teacher="partial"), teacher=teacher)
    short = inputs(runs("ppmp", LUNAR, [244.0, 128, 188, 150, 265], teacher="partial"), teacher=teacher)
    assert v2.partial_oracle_claim(landed)[0].verdict == HOLDS
    row = v2.partial_oracle_claim(short)[0]
    assert row.verdict == PART and "2/5 PPMP runs end landed" in row.evidence
    # the authors' conditions: the oracle cells are the partial-oracle cells
    authors = inputs(runs("ppmp", LUNAR, [244.0, 277, 208, 245, 265]), teacher=teacher, kind="oracle")
    assert v2.partial_oracle_claim(authors)[0].verdict == HOLDS
    assert v2.partial_oracle_claim(inputs(runs("ppmp", LUNAR, [244.0] * 5), teacher=teacher))[0].tests == ()


def test_compare_reads_a_no_teacher_baseline_at_every_error_rate():
    x = inputs(runs("ppmp", PEND, [-150.0] * 3, error_rate=0.3), runs("ddpg", PEND, [-400.0] * 3))
    assert compare(x.summaries, PEND, "ppmp", "ddpg", "final_train_return", error_a=0.3).n_b == 3


def test_the_tally_counts_each_verdict():
    assert tally([HOLDS, HOLDS, PART, NOT_HOLD]) == "2 hold, 1 holds in part, 1 does not hold"


@pytest.mark.parametrize("where", ["README.md", "docs/index.md", "docs/guide/results.md"])
def test_the_generated_claims_table_is_the_same_everywhere_a_reader_meets_it(where):
    """make results-report writes the one-row-per-claim table into claims.md, the README, the docs home page and
    the results guide; they must not drift apart (links differ only by where each file sits)."""
    def table(text: str) -> str:
        assert START in text and END in text
        return re.sub(r"\(([./a-z]*/)?claims/claim-", "(claims/claim-", text.split(START, 1)[1].split(END, 1)[0])

    claims = (ROOT / "docs" / "results" / "claims.md").read_text()
    assert table((ROOT / where).read_text()) == table(claims)
    rows = [line for line in table(claims).splitlines() if line.startswith("| ") and line[2].isdigit()]
    assert len(rows) == 8  # one row per claim


def test_a_part_at_the_papers_budget_replaces_its_predecessor_only_once_complete():
    from types import SimpleNamespace

    from studies.claims import grid_cells
    from studies.claims_report import in_force

    def part(name: str, runs: int) -> SimpleNamespace:
        return SimpleNamespace(name=name, frame=pd.DataFrame({"run_id": [f"r{i}" for i in range(runs)]}))

    total = int(grid_cells("results-pendulum-200"))
    old, car = part("results-pendulum-s10", 140), part("results-mountaincar-s10", 80)
    half = part("results-pendulum-200", total // 2)
    kept, pending = in_force([old, car, half])
    assert kept == [old, car] and pending == [f"results-pendulum-200 ({total // 2} of {total} cells)"]
    full = part("results-pendulum-200", total)
    kept, pending = in_force([old, car, full])
    assert kept == [car, full] and pending == []


#: The parts each rule version was registered for: it must predate every one of their runs.
WRITTEN_FOR = {"v1": ("results-pendulum-s10", "results-mountaincar-s10", "results-lunarlander-500",
                      "results-lunarlander-errors-500"),
               "v2": ("results-lunarlander-authors", "results-authors-teachers", "results-pendulum-200",
                      "results-mountaincar-200", "results-ppmp-bc-pendulum-200")}


@pytest.mark.parametrize("version", ["v1", "v2"])
def test_each_rule_version_was_committed_before_the_first_run_it_judges_first(version):
    """claims.md names each rule version with a commit: that commit changed the rules file, and it is older than
    every run of the parts the version was registered for (their runs' start times, in their provenance)."""
    import json
    import subprocess

    from studies.claims_report import RULES

    def git(*args: str) -> str:
        return subprocess.run(["git", *args], cwd=ROOT, capture_output=True, text=True, check=True).stdout.strip()

    path, commit = RULES[version]
    assert git("show", "--format=", "--name-only", commit).splitlines().count(path) == 1
    registered_ms = int(git("show", "-s", "--format=%ct", commit)) * 1000
    results = ROOT / "docs" / "results"
    starts = {}
    for name in WRITTEN_FOR[version]:
        found = [p for p in (results / name, results / "earlier" / name) if (p / "provenance.json").is_file()]
        if found:
            tags = json.loads((found[0] / "provenance.json").read_text())["run_tags"]
            starts[name] = min(int(t["start_time"]) for t in tags.values())
    assert starts, f"none of {WRITTEN_FOR[version]} is recorded"
    assert all(start > registered_ms for start in starts.values()), (registered_ms, starts)


def test_the_papers_sensitivity_study_replaces_the_smaller_one_only_once_every_trial_is_in(tmp_path):
    from studies.claims import Records
    from studies.claims_report import study_in_force, study_trials

    total = study_trials("sensitivity-paper")
    assert total == 25  # studies/sensitivity-paper.yaml: the 5 x 5 grid
    for name, rows in (("sensitivity-paper-s5", 9), ("sensitivity-paper", total - 1)):
        (tmp_path / name).mkdir()
        pd.DataFrame({"number": range(rows), "state": "COMPLETE", "value": -150.0}).to_csv(
            tmp_path / name / "trials.csv", index=False)
    read = Records(pd.DataFrame(), None, {}, [], None)
    chosen, pending = study_in_force(read, tmp_path)
    assert chosen.trials_file == tmp_path / "sensitivity-paper-s5" / "trials.csv" and len(chosen.trials) == 9
    assert pending == [f"sensitivity-paper ({total - 1} of {total} trials)"]
    pd.DataFrame({"number": range(total), "state": "COMPLETE", "value": -150.0}).to_csv(
        tmp_path / "sensitivity-paper" / "trials.csv", index=False)
    chosen, pending = study_in_force(read, tmp_path)
    assert chosen.trials_file == tmp_path / "sensitivity-paper" / "trials.csv" and pending == []
    assert chosen.figures["sensitivity.png"] == str(tmp_path / "sensitivity-paper" / "sensitivity.png")
