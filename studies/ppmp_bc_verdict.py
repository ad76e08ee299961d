"""The rule of studies/rules-ppmp-bc.md, applied to the ppmp-bc parts beside the parts of the same cells: is
ppmp-bc no worse than PPMP, and is it the best agent on every env?

    python -m studies.ppmp_bc_verdict [--records docs/results] [--out docs/results/ppmp-bc.md]

A pair is judged only once both of its parts are complete (every cell of their grid files in), as claims.md
reads the 200-episode parts; until then the page says how many cells each has.

1. No worse than PPMP: per env and error rate, ppmp minus ppmp-bc on the final return by the two-sided
   equivalence rule (G3): within or beyond-better supports, beyond-worse contradicts, inconclusive cannot tell.
   It holds when every test supports it; otherwise the general aggregation (G1: the rule does not call it
   universal).
2. The best agent on every env: per env at error 0, ppmp-bc against every other agent of the pair on the mean
   training return over the run and the final training return, by superiority (G2). It holds when every
   comparison is better, does not hold when any is worse (universal, naming them), and holds in part otherwise,
   naming the ties.

Each rule is judged on the training return (the paper's measure), with its verdict on the greedy deployed policy
beside it: the rule's "final training return and final greedy deployed return" of rule 1 are its two verdicts.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from reports.verdicts import (
    BETTER,
    BEYOND_BETTER,
    BEYOND_WORSE,
    HOLDS,
    NOT_HOLD,
    NOT_MEASURED,
    PART,
    WITHIN,
    WORSE,
    Comparison,
    Equivalence,
    compare_values,
    difference,
    verdict,
)
from studies import claims as v1
from studies.claims_report import cells_in

BC, PPMP = "ppmp-bc", "ppmp"
#: Each ppmp-bc part -> the part whose cells it joins (the other agents, the same seeds and budgets).
PAIRS = {"results-ppmp-bc-pendulum-200": "results-pendulum-200",
         "results-ppmp-bc-mountaincar-200": "results-mountaincar-200",
         "results-ppmp-bc-lunarlander-authors": "results-lunarlander-authors"}
#: (name, mean over the run, final) columns of the run summaries for each measure the rule reads.
MEASURES = (("training return", "train_auc", "final_train_return"),
            ("greedy deployed policy", "deployed_auc", "final_deployed_return"))


@dataclass(frozen=True)
class Judged:
    """One rule's verdict and the lines of its tests."""

    rule: str
    verdict: str
    lines: tuple[str, ...]


def values(summaries: pd.DataFrame, env: str, agent: str, error_rate: float, column: str) -> np.ndarray:
    """The runs' values of ``column``, shape (n_runs,): an agent without a teacher at every error rate."""
    return v1.runs_of(summaries, env, agent, error_rate)[column].to_numpy(np.float64)


def no_worse(summaries: pd.DataFrame, measure: tuple[str, str, str], reps: int = 2000) -> Judged:
    """Rule 1 on one measure's final return, over every env and error rate that has ppmp-bc."""
    name, _, final = measure
    tests: list[tuple[Equivalence, bool | None]] = []
    bc = summaries[summaries["agent"] == BC]
    for (env, error), _ in bc.groupby(["env", "error_rate"]):
        d = difference(values(summaries, env, PPMP, error, final), values(summaries, env, BC, error, final),
                       env=env, what=f"ppmp minus ppmp-bc, err {error:g}", margin=v1.margin_of(env), reps=reps)
        if d is not None:
            tests.append((d, {WITHIN: True, BEYOND_BETTER: True, BEYOND_WORSE: False}.get(d.outcome)))
    lines = tuple(f"{e.text(v1.SHORT.get(e.env, e.env))} ({e.outcome})" for e, _ in tests)
    return Judged(f"no worse than PPMP (final {name})", verdict([s for _, s in tests]), lines)


def best_on_every_env(summaries: pd.DataFrame, measure: tuple[str, str, str], reps: int = 2000) -> Judged:
    """Rule 2 on one measure: ppmp-bc against every other agent, per env at error 0."""
    name, auc, final = measure
    comps: list[Comparison] = []
    for env in sorted(set(summaries.loc[summaries["agent"] == BC, "env"])):
        others = sorted(set(summaries.loc[summaries["env"] == env, "agent"]) - {BC})
        for other in others:
            for column in (auc, final):
                c = compare_values(values(summaries, env, BC, 0.0, column), values(summaries, env, other, 0.0,
                                   column), env=env, a=BC, b=other, metric=column, reps=reps)
                if c is not None:
                    comps.append(c)
    outcomes = [c.outcome for c in comps]
    if not comps:
        said = NOT_MEASURED
    elif all(o == BETTER for o in outcomes):
        said = HOLDS
    elif WORSE in outcomes:
        said = NOT_HOLD
    else:
        said = PART
    lines = tuple(f"{c.text(v1.SHORT.get(c.env, c.env))}, {c.metric} ({c.outcome})" for c in comps)
    return Judged(f"the best agent on every env ({name})", said, lines)


def pair_state(records: Path) -> tuple[list[Path], list[str]]:
    """(the part folders of complete pairs, a line per pair that is not: how many cells each part has)."""
    from reports.record import read_record  # the record reader (pandas): for the folders that exist only

    ready, waiting = [], []
    for bc, base in PAIRS.items():
        counts = []
        for part in (bc, base):
            path = records / part
            if not (path / v1.TABLE).is_file():
                counts.append((part, 0, v1.grid_cells(part)))
                continue
            done, total = cells_in(read_record(path / v1.TABLE))
            counts.append((part, done, str(total) if total is not None else "-"))
        if all(str(done) == total for _, done, total in counts):
            ready += [records / bc, records / base]
        else:
            waiting.append(", ".join(f"{part} {done} of {total} cells" for part, done, total in counts))
    return ready, waiting


def report(records: Path, reps: int = 2000) -> str:
    """Markdown: each rule's verdict with its tests over the complete pairs, and the pairs still being recorded."""
    ready, waiting = pair_state(records)
    lines = ["# ppmp-bc against the paper's agents (studies/rules-ppmp-bc.md)", ""]
    if ready:
        summaries = v1.load(records, ready).summaries
        seeds = summaries.groupby("env")["seed"].nunique()
        lines += ["Seeds: " + ", ".join(f"{v1.SHORT.get(e, e)} {n}" for e, n in seeds.items()) + ".", ""]
        for judged in (rule(summaries, m, reps) for rule in (no_worse, best_on_every_env) for m in MEASURES):
            lines += [f"## {judged.rule}: **{judged.verdict}**", "", *(f"- {line}" for line in judged.lines), ""]
    if waiting:
        lines += ["Not judged yet, a pair is judged once both of its parts are complete:", "",
                  *(f"- {w}" for w in waiting), ""]
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--records", type=Path, default=Path("docs/results"))
    ap.add_argument("--out", type=Path, default=Path("docs/results/ppmp-bc.md"))
    ap.add_argument("--reps", type=int, default=2000)
    args = ap.parse_args(argv)
    if not args.records.is_dir():
        ap.error(f"--records {args.records}: no such folder; expected the results record (docs/results)")
    text = report(args.records, args.reps)
    args.out.write_text(text)
    print(text)
    print(f"wrote {args.out}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
