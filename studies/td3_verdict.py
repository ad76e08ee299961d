"""The rule of studies/extensions-td3.yaml, applied to its record: does corrective feedback help TD3 as it
helps DDPG?

    python -m studies.td3_verdict [--record docs/extensions/td3] [--ddpg-parts docs/results/results-pendulum-s10 ...]

Per env at error 0, on the final training return and on the training-return AUC (studies/claims.py's TRAIN
measure): P(ppmp-td3 > td3) with its 95% CI; "feedback helps TD3" where the CI lies above 0.5. Beside it the
same for PPMP against DDPG from the 10-seed parts (every seed there), and ppmp-td3 against ppmp (reported, not
judged). Prints a Markdown table.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from pathlib import Path

import pandas as pd

from reports import metrics as M
from reports.record import read_record
from reports.verdicts import BETTER
from studies.claims import SHORT, TRAIN, compare, with_training_measures

ENVS = ("Pendulum-v1", "MountainCarContinuous-v0")
PAIRS = (("ppmp-td3", "td3", "record"), ("ppmp", "ddpg", "parts"), ("ppmp-td3", "ppmp", "record"))


def summaries_of(paths: Sequence[Path]) -> pd.DataFrame:
    frame = pd.concat([read_record(p).frame for p in paths], ignore_index=True)
    return with_training_measures(M.run_summaries(frame), frame)


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--record", type=Path, default=Path("docs/extensions/td3"))
    ap.add_argument("--ddpg-parts", type=Path, nargs="+", default=[Path("docs/results/results-pendulum-s10"),
                                                                   Path("docs/results/results-mountaincar-s10")])
    ap.add_argument("--reps", type=int, default=2000)
    args = ap.parse_args(argv)
    sources = {"record": summaries_of([args.record]), "parts": summaries_of(args.ddpg_parts)}
    lines = ["| env | A vs B | measure | A | B | P(A > B) [95% CI] | n | outcome |",
             "|---|---|---|---|---|---|---|---|"]
    for env in ENVS:
        for a, b, source in PAIRS:
            for metric, name in ((TRAIN.final, "final training return"), (TRAIN.auc, "training-return AUC")):
                c = compare(sources[source], env, a, b, metric, reps=args.reps)
                if c is None:
                    continue
                judged = "judged" if (a, b) == ("ppmp-td3", "td3") else "reported"
                said = ("feedback helps" if c.outcome == BETTER else "not shown to help") if judged == "judged" \
                    else c.outcome
                lines.append(f"| {SHORT[env]} | {a} vs {b} | {name} | {c.a_iqm:.1f} [{c.a_low:.1f}, {c.a_high:.1f}] | "
                             f"{c.b_iqm:.1f} [{c.b_low:.1f}, {c.b_high:.1f}] | {c.poi:.2f} [{c.poi_low:.2f}, "
                             f"{c.poi_high:.2f}] | {c.n_a}/{c.n_b} | {said} |")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
