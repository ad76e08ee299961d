"""The rule of studies/actor-bc.yaml, applied to its record: does actor_bc earn a registered agent (ppmp-bc)?

    python -m studies.actor_bc_verdict [--record docs/actor-bc]

(a) It helps: PPMP's final greedy return (the actor alone) on MountainCar at error 0, variant above `none`,
    P(variant > none) with its 95% CI above 0.5.
(b) It does not hurt robustness: at error 0.3, on both envs and for ppmp and pmp, neither the deployed nor the
    training final return of the variant is below `none`'s by more than the equivalence margin with the whole
    95% CI of the difference (reports/verdicts.py's equivalence rule; the margin: 10% of R_oracle - R_random).
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from reports import metrics as M
from reports.record import read_record
from reports.verdicts import BEYOND_BETTER, BEYOND_WORSE, WITHIN, difference
from studies.claims import margin_of

CAR, PEND = "MountainCarContinuous-v0", "Pendulum-v1"


def final(summaries, env: str, agent: str, variant: str, error: float, column: str) -> np.ndarray:
    rows = summaries[(summaries["env"] == env) & (summaries["agent"] == agent) & (summaries["variant"] == variant)
                     & np.isclose(summaries["error_rate"], error)]
    values = rows[column].to_numpy(np.float64)
    return values[np.isfinite(values)]


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--record", type=Path, default=Path("docs/actor-bc"))
    ap.add_argument("--reps", type=int, default=2000)
    args = ap.parse_args(argv)
    summaries = M.run_summaries(read_record(args.record).frame)
    lines = []
    for variant in ("bc", "bc-qfilter"):
        x = final(summaries, CAR, "ppmp", variant, 0.0, "final_eval_return")
        y = final(summaries, CAR, "ppmp", "none", 0.0, "final_eval_return")
        p = M.poi_interval(x, y, reps=args.reps, rng=np.random.default_rng(0))
        helps = p.low > 0.5
        lines.append(f"{variant} (a) MountainCar PPMP greedy, error 0: IQM {M.iqm(x):.1f} vs none {M.iqm(y):.1f}, "
                     f"P(variant > none) = {p.value:.2f} [{p.low:.2f}, {p.high:.2f}], n = {x.size}/{y.size}: "
                     f"{'helps' if helps else 'not shown to help'}")
        harms = []
        for env in (CAR, PEND):
            for agent in ("ppmp", "pmp"):
                for column in ("final_deployed_return", "final_train_return"):
                    a = final(summaries, env, agent, "none", 0.3, column)
                    b = final(summaries, env, agent, variant, 0.3, column)
                    margin = margin_of(env)
                    d = difference(a, b, env=env, what=column, margin=margin, reps=args.reps)
                    if d is None:
                        continue
                    beyond = d.outcome == BEYOND_WORSE
                    harms.append(beyond)
                    said = {BEYOND_WORSE: "harm beyond the margin", WITHIN: "within",
                            BEYOND_BETTER: "better beyond the margin"}.get(d.outcome, "inconclusive (no harm shown)")
                    lines.append(f"{variant} (b) {env} {agent} {column} at error 0.3: none - variant = {d.change:.1f} "
                                 f"[{d.low:.1f}, {d.high:.1f}] against a margin of {margin:.1f}, n = {a.size}/"
                                 f"{b.size}: {said}")
        lines.append(f"{variant}: {'register it' if helps and not any(harms) else 'do not register it'}")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
