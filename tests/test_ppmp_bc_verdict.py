"""studies/rules-ppmp-bc.md's two rules on run summaries whose answer is known by construction, and the page's
wait for complete pairs."""

from __future__ import annotations

import pandas as pd
import pytest

from reports.verdicts import HOLDS, NOT_HOLD, PART
from studies.ppmp_bc_verdict import MEASURES, best_on_every_env, no_worse, report

PEND, CAR = "Pendulum-v1", "MountainCarContinuous-v0"
TRAIN, DEPLOYED = MEASURES


def runs(agent: str, env: str, centre: float, error_rate: float = 0.0, deployed: float | None = None) -> list[dict]:
    """Ten runs around ``centre`` (spread 2) on every training column; ``deployed`` (default ``centre``) on the
    greedy ones."""
    teacher = "none" if agent.startswith("ddpg") else "oracle"
    deployed = centre if deployed is None else deployed
    return [{"agent": agent, "env": env, "teacher": teacher, "error_rate": error_rate, "seed": i,
             "train_auc": centre + 0.4 * i, "final_train_return": centre + 0.4 * i,
             "deployed_auc": deployed + 0.4 * i, "final_deployed_return": deployed + 0.4 * i} for i in range(10)]


def frame(*parts: list[dict]) -> pd.DataFrame:
    return pd.DataFrame([r for p in parts for r in p])


def test_no_worse_holds_within_the_margin_and_fails_where_ppmp_bc_drops_beyond_it():
    same = frame(runs("ppmp", PEND, -150), runs("ppmp-bc", PEND, -150), runs("ppmp", PEND, -200, 0.3),
                 runs("ppmp-bc", PEND, -195, 0.3))
    assert no_worse(same, TRAIN, reps=200).verdict == HOLDS
    dropped = frame(runs("ppmp", PEND, -150), runs("ppmp-bc", PEND, -150), runs("ppmp", PEND, -200, 0.3),
                    runs("ppmp-bc", PEND, -700, 0.3, deployed=-200))
    judged = no_worse(dropped, TRAIN, reps=200)
    assert judged.verdict == PART and "err 0.3" in judged.lines[1] and "beyond the margin, worse" in judged.lines[1]
    assert no_worse(dropped, DEPLOYED, reps=200).verdict == HOLDS  # its greedy policy did not drop


def test_best_on_every_env_needs_every_comparison_better_and_fails_on_any_worse():
    others = [runs("ppmp", e, c) for e, c in ((PEND, -300), (CAR, 60))] + [
        runs("dcoach", e, c) for e, c in ((PEND, -400), (CAR, 40))]
    best = frame(runs("ppmp-bc", PEND, -150), runs("ppmp-bc", CAR, 90), *others)
    assert best_on_every_env(best, TRAIN, reps=200).verdict == HOLDS
    tied = frame(runs("ppmp-bc", PEND, -150), runs("ppmp-bc", CAR, 60), *others)
    judged = best_on_every_env(tied, TRAIN, reps=200)
    assert judged.verdict == PART and sum("(not separated)" in line for line in judged.lines) == 2
    beaten = frame(runs("ppmp-bc", PEND, -150), runs("ppmp-bc", CAR, 10), *others)
    judged = best_on_every_env(beaten, TRAIN, reps=200)
    assert judged.verdict == NOT_HOLD
    assert [line.split(":")[0] for line in judged.lines if "(worse)" in line] == ["MountainCar"] * 4


@pytest.mark.parametrize("missing", [True, False])
def test_a_pair_is_not_judged_until_both_of_its_parts_are_complete(tmp_path, missing):
    records = tmp_path / "results"
    records.mkdir()
    if not missing:
        (records / "results-ppmp-bc-pendulum-200").mkdir()
    text = report(records, reps=50)
    assert "## " not in text  # no verdict
    assert "- results-ppmp-bc-pendulum-200 0 of 20 cells, results-pendulum-200 0 of 140 cells" in text
    assert text.count(" 0 of ") == 6  # three pairs, two parts each, none recorded
