"""The claims table from the committed records: claims.md (one row per claim), a page per claim with every test,
the README's table between its markers, and the csv files beside them.

    python -m studies.claims_report [--records docs/results] [--out docs/results/claims.md] [--into README.md ...]

Each claim is judged by rules v1 (studies/claims.py, as registered) and rules v2 (studies/claims_v2.py,
studies/rules-v2.md), on the training return (the paper's measure) and on the greedy deployed policy, and on
two sets of records (rules v2, "Which records"): the analytic teachers in today's envs, and the paper's
conditions on LunarLander (the authors' network in the authors' LunarLander; Pendulum and MountainCar as in the
first). The records of the authors' networks on Pendulum and MountainCar are judged apart, by the equivalence
rule. Firmness (G4): each v2 verdict recomputed on every leave-one-seed-out record.
"""

from __future__ import annotations

import argparse
import dataclasses
import gzip
import json
import os
import sys
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from harness.envs import AUTHORS_LANDER
from reports import metrics
from reports.record import CONFIGS, Record
from reports.teacher_returns import cached_expert_returns, policy_returns
from reports.verdicts import HOLDS, INCONCLUSIVE, NOT_HOLD, NOT_MEASURED, difference, tally
from studies import claims as v1
from studies import claims_v2 as v2

ANALYTIC, AUTHORS = "analytic", "authors"
#: The one-row table's markers, in claims.md and in the README (a test holds the two equal).
START, END = "<!-- claims:start -->", "<!-- claims:end -->"
#: Where each claim's page goes, beside claims.md.
PAGES = "claims"
#: How many rollouts of the authors' LunarLander network stand for its own return (claim 7, authors' conditions).
AUTHORS_TEACHER_EPISODES = 30
#: Rules v2, "Which records": a round-3 part at the paper's 200 episodes -> the part it takes the place of once
#: every cell of its grid is in. Until then the verdicts read the earlier part, and the new one is named as pending.
SUPERSEDES = {"results-pendulum-200": "results-pendulum-s10", "results-mountaincar-200": "results-mountaincar-s10"}
#: Each rule version: its file and the commit that registered it, before the first cell of the records it was
#: written for (v1 before the paper-scale record, v2 before round 3). A test checks each against git.
RULES = {"v1": ("studies/claims.py", "516f1cf"), "v2": ("studies/rules-v2.md", "7742de9")}
#: The sensitivity study at the paper's size -> the smaller one it replaces once every trial is complete. Rules v2
#: name only the 200-episode parts; the study is read by the same rule, so claim 6 never pools two studies.
STUDY_SUPERSEDES = {"sensitivity-paper": "sensitivity-paper-s5"}
ROUND3, PAPER_SCALE = "record round 3's first cell", "the paper-scale record's first cell"


def rules_name(version: str, before: str) -> str:
    """``rules v2 (studies/rules-v2.md, registered at `7742de9` before ...)``."""
    path, commit = RULES[version]
    return f"rules {version} ({path}, registered at `{commit}` before {before})"


@dataclass(frozen=True)
class Condition:
    """One set of records the claims are judged on."""

    name: str
    title: str
    parts: tuple[Record, ...]
    summaries: pd.DataFrame
    partial_kind: str
    """Claim 7's teacher kind: partial (the analytic partial oracle) or oracle (the authors' network)."""
    teacher: dict[str, np.ndarray]
    """The partial teacher's own returns per env (claim 7)."""
    progress: str = ""
    """Where a part of it is still being recorded: how many of its grid's cells are in ("10 of 25 cells")."""


def experts_of(rec: Record) -> set[str]:
    """The oracle experts a record's runs were taught by (analytic where the config names none)."""
    path = rec.path / CONFIGS
    if not path.is_file():
        return {ANALYTIC}
    configs = json.loads(gzip.decompress(path.read_bytes()))
    return {(c.get("teacher") or {}).get("expert") or ANALYTIC for c in configs.values()}


def cells_in(rec: Record) -> tuple[int, int | None]:
    """(runs in the record, cells of its grid file studies/<part>.yaml, None without one)."""
    total = v1.grid_cells(rec.name)
    return rec.frame["run_id"].nunique(), int(total) if total.isdigit() else None


def in_force(parts: Sequence[Record]) -> tuple[list[Record], list[str]]:
    """(the parts the verdicts read, the superseding parts still being recorded as "NAME (N of M cells)").

    A part of SUPERSEDES replaces its predecessor once complete; incomplete, it is left out, so that no
    comparison pools 60- and 200-episode runs of one cell.
    """
    complete, pending = set(), []
    for rec in parts:
        if rec.name in SUPERSEDES:
            done, total = cells_in(rec)
            if total is not None and done >= total:
                complete.add(rec.name)
            else:
                pending.append(f"{rec.name} ({done} of {total if total is not None else '-'} cells)")
    replaced = {SUPERSEDES[name] for name in complete}
    return [r for r in parts if r.name not in replaced and (r.name not in SUPERSEDES or r.name in complete)], pending


def study_trials(name: str, studies: Path = Path(__file__).parent) -> int | None:
    """How many trials the study file studies/<name>.yaml runs, None without one."""
    from harness.study.config import StudyConfigError, load_config  # the study's agent (torch): for this count only

    path = studies / f"{name}.yaml"
    try:
        return load_config(path).trial_cap if path.is_file() else None
    except StudyConfigError:
        return None


def study_in_force(read: v1.Records, records: Path) -> tuple[v1.Records, list[str]]:
    """``read`` with claim 6's sensitivity study chosen by STUDY_SUPERSEDES (the paper-size study once all of its
    trials are complete, else the one it replaces), and the study still being recorded as "NAME (N of M trials)"."""
    pending = []
    for new, old in STUDY_SUPERSEDES.items():
        table = records / new / "trials.csv"
        if not table.is_file():
            continue
        trials = pd.read_csv(table)
        done, total = int((trials["state"] == "COMPLETE").sum()), study_trials(new)
        if total is None or done < total:
            pending.append(f"{new} ({done} of {total if total is not None else '-'} trials)")
            table = records / old / "trials.csv"
            if not table.is_file():
                continue
            trials = pd.read_csv(table)
        figures = {**read.figures, "sensitivity.png": str(table.parent / "sensitivity.png")}
        read = dataclasses.replace(read, trials=trials, trials_file=table, figures=figures)
    return read, pending


def split(parts: Sequence[Record]) -> tuple[list[Record], list[Record], list[Record]]:
    """(analytic parts, the authors' LunarLander parts, the authors' networks on other envs)."""
    analytic, lander, others = [], [], []
    for rec in parts:
        if AUTHORS_LANDER in set(rec.frame["env"]):
            lander.append(rec)
        elif AUTHORS in experts_of(rec):
            others.append(rec)
        else:
            analytic.append(rec)
    return analytic, lander, others


def summaries_of(parts: Sequence[Record]) -> pd.DataFrame:
    """The run summaries of ``parts`` with the training measures; the authors' LunarLander reads as LunarLander
    (its claims are LunarLander's, its margin v3's: rules v2)."""
    frame = pd.concat([p.frame for p in parts], ignore_index=True)
    frame["env"] = frame["env"].replace(AUTHORS_LANDER, v1.LUNAR)
    return v1.with_training_measures(metrics.run_summaries(frame), frame)


def authors_teacher_returns(cache_dir: Path) -> np.ndarray:
    """The authors' LunarLander network flown alone in their env (reset seeds 0..29), cached beside the records."""
    from harness.teachers.authors import authors_expert  # numpy weights: only when the part is in the records

    path = cache_dir / f"expert-{AUTHORS_LANDER}-authors-{AUTHORS_TEACHER_EPISODES}-full.json"
    if path.is_file():
        return np.asarray(json.loads(path.read_text()), np.float64)
    values = policy_returns(AUTHORS_LANDER, lambda _: authors_expert(AUTHORS_LANDER), AUTHORS_TEACHER_EPISODES)
    path.write_text(json.dumps(values.tolist()))
    return values


def conditions(records: Path, parts: Sequence[Record], teacher_episodes: int) -> list[Condition]:
    """The analytic condition, and the authors' where the records hold the authors' LunarLander."""
    analytic, lander, _ = split(parts)
    out = []
    if analytic:
        summaries = summaries_of(analytic)
        teacher = {}
        if (summaries["teacher"] == "partial").any():
            teacher[v1.LUNAR] = np.asarray(cached_expert_returns(records, v1.LUNAR, "partial", teacher_episodes,
                                                                 None), np.float64)
        out.append(Condition(ANALYTIC, "analytic teachers, LunarLander v3", tuple(analytic), summaries, "partial",
                             teacher))
    if lander:
        mine = [p for p in analytic if v1.LUNAR not in set(p.frame["env"])] + lander
        counts = [cells_in(p) for p in lander]
        done, total = sum(d for d, _ in counts), sum(t for _, t in counts if t is not None)
        out.append(Condition(AUTHORS, "the authors' teacher and LunarLander", tuple(mine), summaries_of(mine),
                             "oracle", {v1.LUNAR: authors_teacher_returns(records)},
                             f"{done} of {total} cells" if done < total else ""))
    return out


Judge = Callable[[v1.ClaimInputs], v1.Verdict]


def judge(cond: Condition, trials: pd.DataFrame | None, reps: int, measure: v1.Measure,
          claims: Sequence[Judge], summaries: pd.DataFrame | None = None) -> tuple[list[v1.Claim], list]:
    """Every claim of ``claims`` on the condition's runs (or ``summaries``, a subset of them)."""
    inputs = v1.ClaimInputs(cond.summaries if summaries is None else summaries, trials, cond.teacher, reps, measure,
                            cond.partial_kind)
    rows, comps = [], []
    for claim in claims:
        row, tests = claim(inputs)
        rows.append(row)
        comps.extend(tests)
    return rows, comps


@dataclass(frozen=True)
class Firmness:
    """How one v2 verdict fares when one seed is left out of every part (G4)."""

    kept: int
    of: int
    flips: tuple[tuple[int, str], ...]
    """(the seed left out, the verdict without it) where it changes."""


def firmness(cond: Condition, trials: pd.DataFrame | None, reps: int, verdicts: Sequence[str]) -> list[Firmness]:
    """Per claim: which leave-one-seed-out records keep its v2 training-return verdict (G4)."""
    seeds = sorted(int(s) for s in set(cond.summaries["seed"]))
    flips: list[list[tuple[int, str]]] = [[] for _ in verdicts]
    for seed in seeds:
        rest = cond.summaries[cond.summaries["seed"] != seed]
        fewer = None if trials is None else trials.drop(columns=[f"seed_{seed}"], errors="ignore")
        rows, _ = judge(cond, fewer, reps, v1.TRAIN, v2.CLAIMS, rest)
        for i, row in enumerate(rows):
            if row.verdict != verdicts[i]:
                flips[i].append((seed, row.verdict))
    return [Firmness(len(seeds) - len(f), len(seeds), tuple(f)) for f in flips]


def firmness_section(rows: Sequence[dict], reps: int) -> str:
    """What leaving one seed out does to each v2 verdict: the seeds that change it, and to what."""
    lines = ["### How firm each verdict is", "",
             "Each v2 verdict (training return, analytic teachers) recomputed with one seed left out of every part "
             f"that has it (the bootstrap at {reps} replicates each):", ""]
    for i, r in enumerate(rows, 1):
        f = r["firm"]
        if not f.flips:
            lines.append(f"- Claim {i}, {r['v2']}: every one of the {f.of} records keeps it.")
        else:
            said = "; ".join(f"without seed {seed}: {verdict}" for seed, verdict in f.flips)
            lines.append(f"- Claim {i}, {r['v2']}: {f.kept} of {f.of} keep it ({said}).")
    return "\n".join(lines) + "\n"


def why(claim: v1.Claim) -> str:
    """One sentence on why a v2 verdict is what it is, from its tests."""
    tests = claim.tests
    n, yes = len(tests), sum(t.support is True for t in tests)
    against = [t for t in tests if t.contradicts]
    if claim.verdict == NOT_MEASURED:
        return "No runs of it in the records."
    if claim.verdict == HOLDS:
        return f"All {n} of its tests support it." if n > 1 else "Its one test supports it."
    if against:
        return f"{len(against)} of its {n} tests went the other way, and the claim says every."
    if claim.verdict == INCONCLUSIVE:
        return f"{yes} of {n} tests support it; the others cannot tell (nothing contradicts it)."
    if claim.verdict == NOT_HOLD:
        return "Its one test does not support it." if n == 1 else f"None of its {n} tests supports it."
    no = sum(t.support is False for t in tests)
    return f"{yes} of {n} tests support it, {no} {'does' if no == 1 else 'do'} not."


def deciding(claim: v1.Claim, most: int = 3) -> str:
    """The one to three tests that decide the verdict: those against it first, then those that cannot tell."""
    order = sorted(claim.tests, key=lambda t: (not t.contradicts, t.support is not False, t.support is not None))
    if claim.verdict == HOLDS:
        order = list(claim.tests)
    return "; ".join(t.brief for t in order[:most]) or "-"


def summary_table(rows: Sequence[dict], link: Callable[[int], str], progress: str = "") -> str:
    """The one-row-per-claim table (claims.md and the README), between START and END; ``progress``: how much of
    the authors' LunarLander part is in, while it is being recorded."""
    authors = any(r["authors"] is not None for r in rows)
    title = "under the authors' teacher and LunarLander" + (f" (so far {progress})" if progress else "")
    head = ["#", "claim", "verdict"] + ([title] if authors else []) + \
        ["rules v1", "why", "the deciding numbers (training return, IQM; P(A > B))", "leave one seed out"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for i, r in enumerate(rows, 1):
        cells = [str(i), f"[{r['claim']}]({link(i)})", f"**{r['v2']}**"]
        if authors:
            cells.append(f"**{r['authors']}**" if r["authors"] else "-")
        cells += [r["v1"], r["why"], r["numbers"], f"{r['firm'].kept}/{r['firm'].of} keep it"]
        lines.append("| " + " | ".join(c.replace("|", "/") for c in cells) + " |")
    return "\n".join(lines) + "\n"


def tallies(rows: Sequence[dict]) -> str:
    text = (f"**Rules v2** (registered at `{RULES['v2'][1]}`), **training return (the paper's measure):** "
            f"{tally([r['v2'] for r in rows])}.")
    if any(r["authors"] for r in rows):
        text += (" Under the authors' teacher and LunarLander: "
                 f"{tally([r['authors'] or NOT_MEASURED for r in rows])}.")
    return text + (f" Rules v1 (registered at `{RULES['v1'][1]}`) on the same records: "
                   f"{tally([r['v1'] for r in rows])}.")


def block(rows: Sequence[dict], link: Callable[[int], str], seeds: str, progress: str = "") -> str:
    return "\n".join([START, "", tallies(rows), f"Seeds: {seeds}.", "", summary_table(rows, link, progress).rstrip(),
                      "", END]) + "\n"


def claim_page(i: int, results: dict[tuple[str, str, str], tuple[list[v1.Claim], list]], figure: str | None) -> str:
    """Every test of claim ``i``, per rule version, records and measure, with the claim's figure."""
    text = v1.PAPER_CLAIMS[i - 1]
    lines = [f"# Claim {i}: {text}", ""]
    verdicts = ["| rules | records | measure | verdict |", "|---|---|---|---|"]
    for (rules, cond, measure), (rows, _) in results.items():
        verdicts.append(f"| {rules} | {cond} | {measure} | **{rows[i - 1].verdict}** |")
    lines += verdicts + [""]
    if figure:
        lines += [f"![{text}]({figure})", ""]
    for (rules, cond, measure), (rows, _) in results.items():
        row = rows[i - 1]
        lines += [f"## Rules {rules}, {cond}, {measure}: {row.verdict}", ""]
        if row.tests:
            lines += [f"- {'supports' if t.support else 'cannot tell' if t.support is None else 'does not support'}"
                      f"{', contradicts' if t.contradicts else ''}: {t.line}" for t in row.tests]
        else:
            lines.append(row.evidence)
        lines.append("")
    return "\n".join(lines)


def authors_teachers_section(records: Path, analytic: Sequence[Record], others: Sequence[Record], reps: int) -> str:
    """Does the authors' teacher move Pendulum and MountainCar? Final training return, analytic minus the
    authors' network, same agents and seeds, by the equivalence rule (G3)."""
    if not others or not analytic:
        return ""
    theirs = summaries_of(others)
    ours = summaries_of(analytic)
    lines = ["### The authors' networks on Pendulum and MountainCar", "",
             "Final training return with the analytic expert minus with the authors' network, the same cells and "
             "seeds (rules v2's equivalence rule):", ""]
    for (env, agent), mine in theirs.groupby(["env", "agent"]):
        seeds = set(mine["seed"])
        base = ours[(ours["env"] == env) & (ours["agent"] == agent) & ours["seed"].isin(seeds)
                    & np.isclose(ours["error_rate"], 0.0) & (ours["teacher"] == "oracle")]
        d = difference(base["final_train_return"].to_numpy(np.float64), mine["final_train_return"].to_numpy(
            np.float64), env=env, what=f"{agent}: analytic minus the authors' network", margin=v1.margin_of(env),
            reps=reps)
        if d is not None:
            lines.append(f"- {d.text(v1.SHORT.get(env, env))} ({d.outcome})")
    return "\n".join([*lines, ""]) + "\n"


def write_between_markers(target: Path, text: str) -> None:
    """Replace what ``target`` holds between START and END with ``text`` (the block, markers included)."""
    old = target.read_text()
    if START not in old or END not in old:
        raise SystemExit(f"claims: {target} has no {START} ... {END} markers; expected the claims table between them")
    head, rest = old.split(START, 1)
    target.write_text(head + text.rstrip("\n") + rest.split(END, 1)[1])


def report(records: Path, out: Path, reps: int, teacher_episodes: int, parts: Sequence[Path] = (),
           compare: Sequence[Path] = (), into: Sequence[Path] = ()) -> str:
    """Judge the records, write claims.md, its pages and csv files, and the table into each of ``into``
    (between its markers, links relative to it); returns claims.md's text."""
    read = v1.load(records, parts)
    kept, pending = in_force(read.parts)
    if not parts:
        read, studying = study_in_force(read, records)
        pending += studying
    loaded = dataclasses.replace(read, parts=kept)
    conds = conditions(records, loaded.parts, teacher_episodes)
    if not conds:
        raise SystemExit(f"claims: no records of the paper's runs in {records}")
    trials = loaded.trials
    results: dict[tuple[str, str, str], tuple[list[v1.Claim], list]] = {}
    for cond in conds:
        greedy = v1.greedy_measure(cond.summaries)
        for rules, fns in (("v2", v2.CLAIMS), ("v1", v1.CLAIMS)):
            for measure in (v1.TRAIN, greedy):
                results[(rules, cond.title, measure.name)] = judge(cond, trials, reps, measure, fns)
    first, authors = conds[0], next((c for c in conds if c.name == AUTHORS), None)
    main_rows = results[("v2", first.title, v1.TRAIN.name)][0]
    v1_rows = results[("v1", first.title, v1.TRAIN.name)][0]
    authors_rows = results[("v2", authors.title, v1.TRAIN.name)][0] if authors else None
    # the same replicates as the verdicts: a flip must come from the seed left out, not from the bootstrap
    firm = firmness(first, trials, reps, [r.verdict for r in main_rows])
    rows = [{"claim": r.claim, "v2": r.verdict, "v1": old.verdict, "why": why(r), "numbers": deciding(r),
             "firm": f, "authors": authors_rows[i].verdict if authors_rows else None}
            for i, (r, old, f) in enumerate(zip(main_rows, v1_rows, firm, strict=True))]
    seeds = seed_note(first.summaries)
    pages = out.parent / PAGES
    pages.mkdir(parents=True, exist_ok=True)
    rel = {k: os.path.relpath(v, pages) for k, v in loaded.figures.items()}
    for i, row in enumerate(main_rows, 1):
        (pages / f"claim-{i}.md").write_text(claim_page(i, results, rel.get(row.figure)))
    _, _, others = split(loaded.parts)
    progress = authors.progress if authors else ""
    text = ["# The paper's claims against the record",
            block(rows, lambda i: f"{PAGES}/claim-{i}.md", seeds, progress),
            what_the_columns_judge(authors is not None, len(set(first.summaries["seed"]))),
            firmness_section(rows, reps), v1.records_section(loaded), pending_section(pending),
            authors_teachers_section(records, first.parts, others, reps)]
    verdicts = pd.DataFrame([{"claim": c.claim, "measure": m, "rules": r, "records": cond, "verdict": c.verdict}
                             for (r, cond, m), (claims_, _) in results.items() for c in claims_])
    text += [changed(pd.read_csv(path), verdicts, first.title, path) for path in compare]
    out.write_text("\n\n".join(t.strip("\n") for t in text if t.strip()) + "\n")
    verdicts.to_csv(out.with_name(v1.VERDICTS), index=False)
    pd.DataFrame([{**asdict(c), "rules": r, "records": cond, "measure": m,
                   "outcome": v1.v1_outcome(c) if r == "v1" else c.outcome}
                  for (r, cond, m), (_, comps) in results.items() for c in comps]).to_csv(out.with_suffix(".csv"),
                                                                                         index=False)
    for target in into:
        write_between_markers(target, block(rows, page_links(os.path.relpath(pages, target.parent)), seeds, progress))
    return out.read_text()


def changed(before: pd.DataFrame, now: pd.DataFrame, records: str, path: Path) -> str:
    """Markdown: the verdicts that differ from an earlier record's (its claims-verdicts.csv), per rule version it
    has (a file made before v2 has no rules column: v1 only), on the records judged first."""
    versions = sorted(set(before["rules"]), reverse=True) if "rules" in before else ["v1"]
    sections = []
    for version in versions:
        old = before[(before["rules"] == version) & (before["records"] == records)] if "rules" in before else before
        new = now[(now["rules"] == version) & (now["records"] == records)]
        sections.append(v1.changed_section(old, new, str(path), f"Which rules {version} verdicts changed"))
    return "\n".join(sections)


def page_links(base: str) -> Callable[[int], str]:
    """Claim i's page, as a link from a file whose path to the pages folder is ``base``."""
    return lambda i: f"{base}/claim-{i}.md"


def seed_note(summaries: pd.DataFrame) -> str:
    """Seeds per env, as the verdicts' n."""
    per = summaries.groupby("env")["seed"].nunique()
    return ", ".join(f"{v1.SHORT.get(e, e)} {n}" for e, n in per.items())


def pending_section(pending: Sequence[str]) -> str:
    """Markdown: the parts and studies at the paper's size that are being recorded and are not judged yet."""
    if not pending:
        return ""
    return ("Being recorded, and judged only once every cell or trial is in (rules v2, \"Which records\"; meanwhile "
            f"the earlier part or study of the same cells is judged): {', '.join(pending)}.\n")


def what_the_columns_judge(authors: bool, seeds: int) -> str:
    """What each verdict column reads."""
    text = (f"**What the columns judge.** *verdict*: {rules_name('v2', ROUND3)} "
            "on the training return, the paper's measure, with the analytic teachers in today's envs. ")
    if authors:
        text += ("*Under the authors' teacher and LunarLander*: the same rules and measure with LunarLander taught "
                 "by the authors' network in the authors' LunarLander (claim 7's partial oracle is that network); "
                 "Pendulum and MountainCar as in the first column. ")
    return text + (f"*rules v1*: {rules_name('v1', PAPER_SCALE)}, the same "
                   "records. *leave one seed "
                   f"out*: how many of the {seeds} records with one seed removed keep the v2 verdict. Each claim's "
                   "page has every test, the greedy deployed policy's verdicts and both rule versions.")


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--records", type=Path, default=Path("docs/results"))
    ap.add_argument("--out", type=Path, default=Path("docs/results/claims.md"))
    ap.add_argument("--reps", type=int, default=2000)
    ap.add_argument("--teacher-episodes", type=int, default=10)
    ap.add_argument("--parts", type=Path, nargs="+", default=(), metavar="DIR",
                    help="judge these part folders (episodes.csv.gz, trials.csv) instead of every one under --records")
    ap.add_argument("--compare", type=Path, nargs="+", default=(), metavar=v1.VERDICTS,
                    help=f"earlier records' {v1.VERDICTS}: claims.md gets a section per file (and rule version) of "
                         "the verdicts that changed")
    ap.add_argument("--into", type=Path, nargs="+", default=(), metavar="FILE",
                    help="also write the one-row-per-claim table between each file's claims markers (README.md)")
    args = ap.parse_args(argv)
    for path in args.compare:
        if not path.is_file():
            ap.error(f"--compare {path}: no such file; expected an earlier record's {v1.VERDICTS}")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    text = report(args.records, args.out, args.reps, args.teacher_episodes, args.parts, args.compare, args.into)
    print(text)
    print(f"wrote {args.out} and {args.out.with_suffix('.csv')}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
