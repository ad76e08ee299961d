"""The rule of studies/fidelity-policy-teacher.yaml, applied to its record: does a trained policy as the oracle's
expert move PPMP's results against the analytic expert?

    python -m studies.policy_teacher_verdict [--record docs/fidelity/policy-teacher]

Per error rate and measure (final training return; final greedy return, the actor alone): the IQM of the
analytic-oracle cells minus that of the policy-oracle cells, with a bootstrap 95% CI (runs resampled), judged by
reports/verdicts.py's one equivalence rule: "does not move it" when the CI lies within +-10% of R_oracle -
R_random, "moves it" when the whole CI lies beyond one bound, else "inconclusive". Prints a Markdown table.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from reports import metrics as M
from reports.record import read_record
from reports.verdicts import BEYOND_BETTER, BEYOND_WORSE, INCONCLUSIVE, WITHIN, difference
from studies.claims import margin_of

ENV = "Pendulum-v1"
MEASURES = {"final_train_return": "final training return", "final_eval_return": "final greedy return"}


#: The equivalence rule's outcomes (reports/verdicts.py), in this study's words.
SAID = {WITHIN: "does not move it", BEYOND_WORSE: "moves it", BEYOND_BETTER: "moves it", INCONCLUSIVE: "inconclusive"}


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--record", type=Path, default=Path("docs/fidelity/policy-teacher"))
    ap.add_argument("--reps", type=int, default=2000)
    args = ap.parse_args(argv)
    s = M.run_summaries(read_record(args.record).frame)
    s = s[(s["env"] == ENV) & (s["agent"] == "ppmp")]
    margin = margin_of(ENV)
    lines = ["| error rate | measure | analytic oracle | policy oracle | analytic - policy [95% CI] | n | verdict |",
             "|---|---|---|---|---|---|---|"]
    for err in sorted(set(s["error_rate"])):
        for column, name in MEASURES.items():
            x, y = (s[(s["variant"] == v) & np.isclose(s["error_rate"], err)][column].to_numpy(np.float64)
                    for v in ("oracle", "policy"))
            d = difference(x, y, env=ENV, what=name, margin=margin, reps=args.reps)
            if d is None:
                continue
            lines.append(f"| {err:g} | {name} | {M.iqm(x[np.isfinite(x)]):.0f} | {M.iqm(y[np.isfinite(y)]):.0f} | "
                         f"{d.change:.0f} [{d.low:.0f}, {d.high:.0f}] | {d.n} | {SAID[d.outcome]} (margin "
                         f"+-{margin:.0f}) |")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
