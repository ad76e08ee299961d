"""Which code made a report's runs: a summary.md section when they come from more than one commit."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from harness import names as N
from harness.provenance import GIT_COMMIT, GIT_DIRTY
from reports.data import RunRecord

UNRECORDED = "not recorded"


def cell_label(tags: dict[str, str]) -> str:
    return f"{tags.get(N.AGENT, '?')} {tags.get(N.ENV, '?')} err={tags.get(N.ERROR_RATE, '?')} " \
           f"seed={tags.get(N.SEED, '?')}"


def cells_by_commit(runs: Sequence[RunRecord]) -> dict[str, list[RunRecord]]:
    """Commit (``ppmp.git_commit``, or "not recorded") -> its runs, the commonest commit first."""
    groups: dict[str, list[RunRecord]] = {}
    for run in runs:
        groups.setdefault(run.tags.get(GIT_COMMIT) or UNRECORDED, []).append(run)
    return dict(sorted(groups.items(), key=lambda kv: (-len(kv[1]), kv[0])))


def code_versions_section(runs: Sequence[RunRecord]) -> list[str]:
    """Markdown lines for summary.md: empty when every run comes from one commit with a clean tree.

    With several commits, every commit gets a row with its run count; each but the commonest
    also lists its cells (the commonest one has all the others), so a reader sees which
    results to distrust or rerun (``ppmp grid --rerun-other-code``).
    """
    groups = cells_by_commit(runs)
    dirty = sum(run.tags.get(GIT_DIRTY) == "true" for run in runs)
    if len(groups) <= 1 and not dirty:
        return []
    lines = ["## Code versions", ""]
    if len(groups) > 1:
        lines += [f"The runs come from {len(groups)} code versions (tag `{GIT_COMMIT}`); "
                  "`ppmp grid --rerun-other-code` reruns the cells not made by the current commit.", "",
                  "| commit | runs | from a dirty tree | cells |", "|---|---|---|---|"]
        for i, (commit, members) in enumerate(groups.items()):
            n_dirty = sum(r.tags.get(GIT_DIRTY) == "true" for r in members)
            cells = "all the others" if i == 0 else ", ".join(sorted(cell_label(r.tags) for r in members))
            name = commit if commit == UNRECORDED else f"`{commit[:12]}`"
            lines.append(f"| {name} | {len(members)} | {n_dirty} | {cells} |")
        lines.append("")
    if dirty:
        lines += [f"{dirty} of {len(runs)} runs were made from a tree with uncommitted changes "
                  f"(tag `{GIT_DIRTY}`): the commit alone does not say which code ran.", ""]
    return lines


def append_code_versions(summary_md: Path, runs: Sequence[RunRecord]) -> None:
    """Append the section to a written summary.md (nothing when there is nothing to say)."""
    lines = code_versions_section(runs)
    if lines:
        with summary_md.open("a") as f:
            f.write("\n" + "\n".join(lines))
