"""The claims table's rules v1 (studies/claims.py, as registered) on run summaries whose answer is known by
construction; rules v2 are tests/test_claims_v2.py's."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from reports.verdicts import BETTER, BEYOND, HOLDS, INCONCLUSIVE, NOT_HOLD, NOT_MEASURED, PART, TIE, WITHIN, WORSE
from studies.claims import (
    check_claims,
    compare,
    consistency,
    drop,
    margin_of,
    v1_outcome,
    verdict,
)
from tests.conftest import ROOT

PEND, CAR = "Pendulum-v1", "MountainCarContinuous-v0"


def runs(agent: str, env: str, values: list[float], error_rate: float = 0.0, teacher: str = "oracle",
         feedback: float = 100.0, reached: bool = True) -> list[dict]:
    teacher = "none" if agent.startswith("ddpg") else teacher
    return [{"agent": agent, "env": env, "teacher": teacher, "error_rate": error_rate if teacher != "none" else 0.0,
             "seed": i, "eval_auc": v, "final_eval_return": v, "total_feedback": feedback + i,
             "reached": reached, "threshold": -300.0, "budget_episodes": 60,
             "episodes_to_threshold": 20.0 if reached else 60.0} for i, v in enumerate(values)]


def frame(*parts: list[dict]) -> pd.DataFrame:
    return pd.DataFrame([row for part in parts for row in part])


def test_a_consistent_difference_separates_and_overlap_does_not():
    s = frame(runs("ppmp", PEND, [-150, -160, -155]), runs("ddpg", PEND, [-400, -420, -390]),
              runs("dcoach", PEND, [-170, -140, -600]))
    assert v1_outcome(compare(s, PEND, "ppmp", "ddpg", "eval_auc", reps=500)) == BETTER
    assert v1_outcome(compare(s, PEND, "ddpg", "ppmp", "eval_auc", reps=500)) == WORSE
    assert v1_outcome(compare(s, PEND, "ppmp", "dcoach", "eval_auc", reps=500)) == TIE
    # Fewer corrections is better for feedback.
    assert v1_outcome(compare(s, PEND, "ppmp", "dcoach", "total_feedback", lower_is_better=True, reps=500)) == TIE
    assert compare(s, PEND, "ppmp", "nobody", "eval_auc") is None


def test_a_no_teacher_baseline_stands_in_at_every_error_rate():
    s = frame(runs("ppmp", PEND, [-150, -160, -155], error_rate=0.3), runs("ddpg", PEND, [-400, -420, -390]))
    c = compare(s, PEND, "ppmp", "ddpg", "final_eval_return", error_a=0.3)
    assert v1_outcome(c) == BETTER and c.n_b == 3


def test_verdict_counts_the_supporting_comparisons():
    assert verdict([True, True]) == HOLDS and verdict([True, False]) == PART
    assert verdict([False]) == NOT_HOLD and verdict([]) == NOT_MEASURED
    # an inconclusive comparison (None) never counts as support
    assert verdict([True, None]) == INCONCLUSIVE and verdict([None]) == INCONCLUSIVE
    assert verdict([False, None]) == NOT_HOLD and verdict([True, False, None]) == PART


def test_no_effect_needs_the_whole_ci_of_the_drop_inside_the_margin():
    margin = margin_of(PEND)
    assert margin == pytest.approx(0.10 * (-144.8 + 1195.8), abs=0.5)  # reports/normalization.json
    s = frame(runs("ppmp", PEND, [-150.0, -160, -155, -152, -158]),
              runs("ppmp", PEND, [-165.0, -170, -160, -168, -162], error_rate=0.3),
              runs("pmp", PEND, [-150.0, -160, -155]), runs("pmp", PEND, [-600.0, -650, -620], error_rate=0.3),
              # "not separated" yet far apart: a wide spread on both sides (LunarLander's 107 -> -34 with 3 seeds)
              runs("dcoach", PEND, [-100.0, -400, -150]), runs("dcoach", PEND, [-450.0, -120, -300], error_rate=0.3))
    assert v1_outcome(drop(s, PEND, "ppmp", "final_eval_return", 0.3)) == WITHIN
    assert v1_outcome(drop(s, PEND, "pmp", "final_eval_return", 0.3)) == BEYOND
    wide = drop(s, PEND, "dcoach", "final_eval_return", 0.3)
    assert v1_outcome(wide) == INCONCLUSIVE and wide.n == "3/3"
    assert v1_outcome(compare(s, PEND, "dcoach", "dcoach", "final_eval_return", error_a=0.0, error_b=0.3)) == TIE
    assert drop(s, PEND, "nobody", "final_eval_return", 0.3) is None


def test_consistency_is_the_seed_spread_with_a_ci():
    tight, wide = [-150.0, -151, -149, -150, -152, -148], [-100.0, -300, -150, -250, -120, -280]
    s = frame(runs("ppmp", PEND, tight), runs("pmp", PEND, wide), runs("ppmp", CAR, wide), runs("pmp", CAR, wide))
    assert consistency(s, PEND, "final_eval_return").outcome == BETTER
    assert consistency(s, CAR, "final_eval_return").outcome == TIE
    assert consistency(frame(runs("ppmp", PEND, tight), runs("pmp", PEND, tight[:1])), PEND,
                       "final_eval_return") is None


def test_claims_follow_the_runs_one_env_supports_and_the_other_does_not():
    good, bad = [-150.0, -160, -155], [-400.0, -420, -390]
    s = frame(runs("ppmp", PEND, good), runs("pmp", PEND, good), runs("ddpg", PEND, bad, reached=False),
              runs("dcoach", PEND, bad, feedback=900),
              # MountainCar: DDPG is as good as the feedback agents, D-COACH as bad as on Pendulum.
              runs("ppmp", CAR, [90.0, 91, 92]), runs("pmp", CAR, [90.0, 91, 92]), runs("ddpg", CAR, [90.0, 91, 92]),
              runs("dcoach", CAR, [-50.0, -40, -45], feedback=900),
              runs("ppmp", PEND, good, error_rate=0.3), runs("pmp", PEND, bad, error_rate=0.3),
              runs("dcoach", PEND, [-900.0, -950, -990], error_rate=0.2),
              runs("dcoach", PEND, [-900.0, -950, -990], error_rate=0.3))
    claims, comps = check_claims(s, None, {}, reps=400)
    efficiency, predictor, ddpg, robust, dcoach, sens, partial, feedback = claims
    assert efficiency.verdict == PART  # beats both on Pendulum, not DDPG on MountainCar
    assert "MountainCar" in efficiency.evidence and "(not separated)" in efficiency.evidence
    assert predictor.verdict == NOT_HOLD  # PPMP = PMP everywhere
    assert ddpg.verdict == PART  # not at threshold on Pendulum, but not worse on MountainCar
    assert robust.verdict == PART  # PPMP unaffected by 30 %, PMP drops on Pendulum
    assert dcoach.verdict == HOLDS
    assert sens.verdict == NOT_MEASURED and partial.verdict == NOT_MEASURED
    assert feedback.verdict == HOLDS
    assert len(claims) == 8 and all(np.isfinite(c.poi) for c in comps if hasattr(c, "poi"))
    assert "PPMP drop from err 0 to 0.3" in robust.evidence and "(within the margin)" in robust.evidence
    assert "seed s.d. of the final return" in predictor.evidence


def test_sensitivity_rule_compares_the_spread_of_trials_with_seed_noise():
    flat = pd.DataFrame({"number": range(4), "state": "COMPLETE", "value": [-200, -210, -205, -190],
                         "n_q": [500, 500, 1000, 1000], "n_p": [100, 300, 100, 300],
                         "seed_0": [-195, -205, -200, -185], "seed_1": [-205, -215, -210, -195]})
    noisy = flat.assign(seed_0=[-150, -160, -180, -140], seed_1=[-250, -260, -230, -240])
    steep = flat.assign(seed_0=[-150, -160, -700, -140], seed_1=[-160, -170, -720, -150])
    steep["value"] = steep[["seed_0", "seed_1"]].mean(axis=1)
    s = frame(runs("ppmp", PEND, [-150.0, -160, -155]))
    assert check_claims(s, flat, {})[0][5].verdict == HOLDS
    assert check_claims(s, steep, {})[0][5].verdict == NOT_HOLD
    # 2 seeds 100 apart: the spread's CI reaches past the margin, so it cannot tell
    assert check_claims(s, noisy, {})[0][5].verdict == INCONCLUSIVE


def test_training_measures_read_the_trailing_mean_of_the_training_return():
    from studies.claims import with_training_measures

    episodes = np.arange(1, 11)
    train = np.where(episodes <= 6, -1000.0, -100.0)  # the 5-episode mean passes -300 at episode 10
    frame = pd.DataFrame({"run_id": "r", "env": PEND, "episode": episodes, "train_return": train})
    out = with_training_measures(pd.DataFrame({"run_id": ["r"]}), frame).iloc[0]
    assert out["train_auc"] == pytest.approx(train.mean())
    assert out["train_reached"] and out["train_episodes_to_threshold"] == 10


def test_verdicts_that_changed_are_listed_and_the_greedy_measures_count_as_one():
    from studies.claims import changed_section

    before = pd.DataFrame({"claim": ["a", "a", "b", "b"], "verdict": [HOLDS, PART, HOLDS, HOLDS],
                           "measure": ["training return", "greedy eval: the actor alone"] * 2})
    after = before.assign(measure=["training return", "greedy eval: the deployed policy"] * 2,
                          verdict=[HOLDS, NOT_HOLD, HOLDS, HOLDS])
    text = changed_section(before, after, "docs/results/earlier")
    assert "| a | greedy | holds in part | **does not hold** |" in text
    assert "| b |" not in text and "| a | training return |" not in text
    assert "None: every claim has the verdict it had." in changed_section(before, before, "x")


def test_claims_of_chosen_parts_name_their_records_and_compare_with_an_earlier_table(tmp_path, capsys):
    """A committed record part (real episodes.csv.gz and provenance), judged alone, then against its own
    verdicts with one of them changed by hand."""
    from studies.claims import VERDICTS
    from studies.claims_report import main

    part = ROOT / "docs" / "results" / "earlier" / "results-mountaincar"
    out = tmp_path / "claims.md"
    args = ["--records", str(tmp_path), "--parts", str(part), "--out", str(out), "--reps", "200"]
    assert main(args) == 0
    text = out.read_text()
    assert ("| results-mountaincar | MountainCarContinuous-v0 | none, oracle (analytic) | 24 | 24 | 3 | 30 | "
            "`e807c4a4a206` (24) |") in text
    assert "come from" not in text  # one commit: no warning
    verdicts = pd.read_csv(tmp_path / VERDICTS)
    assert len(verdicts) == 32 and set(verdicts["measure"]) == {"training return", "greedy eval: the actor alone"}
    assert set(verdicts["rules"]) == {"v1", "v2"}  # both rule versions, one set of records (analytic teachers)
    sens = (verdicts["claim"] == "N_Q and N_P need no careful tuning")
    assert (verdicts.loc[sens, "verdict"] == NOT_MEASURED).all()  # the part holds no sensitivity trials
    earlier = tmp_path / "earlier" / VERDICTS
    earlier.parent.mkdir()
    verdicts.assign(verdict=np.where(sens, HOLDS, verdicts["verdict"])).to_csv(earlier, index=False)
    older = tmp_path / "earlier" / "v1-only.csv"  # a file from before v2: no rules column, read as v1's
    verdicts[verdicts["rules"] == "v1"].drop(columns=["rules", "records"]).to_csv(older, index=False)
    assert main([*args, "--compare", str(earlier), str(older)]) == 0
    text = out.read_text()
    row = f"| N_Q and N_P need no careful tuning | training return | {HOLDS} | **{NOT_MEASURED}** |"
    for version in ("v2", "v1"):  # the file with a rules column: a section per rule version
        section = text.split(f"### Which rules {version} verdicts changed (against {earlier})")[1].split("###")[0]
        assert row in section and section.count("\n| N_Q") == 2  # both measures, nothing else
    unchanged = text.split(f"### Which rules v1 verdicts changed (against {older})")[1]
    assert "None: every claim has the verdict it had." in unchanged
    capsys.readouterr()
    with pytest.raises(SystemExit) as exit_:
        main([*args, "--compare", str(tmp_path / "nowhere.csv")])
    assert exit_.value.code == 2 and "--compare" in capsys.readouterr().err
