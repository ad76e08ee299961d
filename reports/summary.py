"""The headline numbers as a Markdown table (summary.md) and as CSV, beside the figures."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import pandas as pd

from reports.aggregate import describe_condition
from reports.authors import COMPARE_EPISODES, SUBSTITUTE_LABEL
from reports.health import health_markdown
from reports.metrics import AGGREGATE_METRICS, HEALTH_MAJORITY, SCORE_LABELS
from reports.style import agent_label, format_estimate, number, percent, sort_agents
from reports.variants import variants_markdown

#: Metric column -> heading in summary.md, in table order.
HEADLINE: dict[str, str] = {
    "final_eval_return": "final return",
    "final_deployed_return": "final deployed return",
    "eval_auc": "eval AUC",
    "episodes_to_threshold": "episodes to threshold",
    "feedback_to_threshold": "feedback to threshold",
    "total_feedback": "total feedback",
}
#: Metrics that mean nothing for runs without a teacher.
FEEDBACK_METRICS = {"feedback_to_threshold", "total_feedback"}
#: Metrics where a run that never reaches the threshold counts as its whole budget.
CENSORED = {"episodes_to_threshold", "env_steps_to_threshold", "feedback_to_threshold"}


def headline_table(agg: pd.DataFrame, metrics: Sequence[str] = tuple(HEADLINE)) -> pd.DataFrame:
    """One row per (env, teacher, error rate, agent), one formatted 'IQM [low, high]' column per metric."""
    if agg.empty:
        return pd.DataFrame()
    rows = []
    keys = ["env", "teacher", "error_rate", "agent"]
    for key, group in agg.groupby(keys, sort=False):
        row = dict(zip(keys, key, strict=True))
        by_metric = group.set_index("metric")
        row["runs"] = int(group["runs"].iloc[0])
        for metric in metrics:
            if metric == "final_eval_return" and metric not in by_metric.index \
                    and "final_train_return" in by_metric.index:  # runs without greedy evaluations
                r = by_metric.loc["final_train_return"]
                row[HEADLINE[metric]] = format_estimate(r["iqm"], r["ci_low"], r["ci_high"]) + " (training)"
                continue
            if metric not in by_metric.index or (row["teacher"] == "none" and metric in FEEDBACK_METRICS):
                row[HEADLINE.get(metric, metric)] = "-"
                continue
            r = by_metric.loc[metric]
            text = format_estimate(r["iqm"], r["ci_low"], r["ci_high"])
            if metric in CENSORED:
                text += f" ({int(r['reached'])}/{int(r['runs'])} reached)"
            row[HEADLINE.get(metric, metric)] = text
        rows.append(row)
    table = pd.DataFrame(rows)
    deployed = HEADLINE["final_deployed_return"]
    if deployed in table and (table[deployed] == "-").all():  # runs made before the deployed policy was logged
        table = table.drop(columns=deployed)
    order = {a: i for i, a in enumerate(sort_agents(table["agent"].unique()))}
    table["_o"] = table["agent"].map(order)
    return table.sort_values(["env", "teacher", "error_rate", "_o"]).drop(columns="_o").reset_index(drop=True)


def _markdown(table: pd.DataFrame) -> str:
    cols = list(table.columns)
    lines = ["| " + " | ".join(cols) + " |", "|" + "|".join("---" for _ in cols) + "|"]
    for _, row in table.iterrows():
        lines.append("| " + " | ".join(str(row[c]) for c in cols) + " |")
    return "\n".join(lines)


def _pretty(table: pd.DataFrame) -> pd.DataFrame:
    out = table.copy()
    if "agent" in out:
        out["agent"] = out["agent"].map(agent_label)
    if "error_rate" in out:
        rates = out["error_rate"].map(lambda e: "" if pd.isna(e) else percent(float(e)))
        out["error_rate"] = rates.where(out.get("teacher", "") != "none", "–")  # no teacher, no error rate
    return out.rename(columns={"error_rate": "error rate"})


def poi_markdown(poi: pd.DataFrame, reference: str) -> pd.DataFrame:
    if poi.empty:
        return pd.DataFrame()
    out = poi.copy()
    out["baseline"] = out["baseline"].map(agent_label)
    out[f"P({agent_label(reference)} > baseline)"] = [poi_cell(r.poi, r.ci_low, r.ci_high, r.n_reference, r.n_baseline)
                                                      for r in out.itertuples()]
    out["runs"] = [f"{r.n_reference} vs {r.n_baseline}" for r in out.itertuples()]
    out["error_rate"] = out["error_rate"].map(lambda e: "all" if pd.isna(e) else percent(float(e)))
    return out[["env", "teacher", "error_rate", "baseline", f"P({agent_label(reference)} > baseline)", "runs"]
               ].rename(columns={"error_rate": "error rate"})


def write_csv(table: pd.DataFrame, path: Path) -> list[Path]:
    table.to_csv(path, index=False)
    return [path]


def authors_section(table: pd.DataFrame, capped: Sequence[str]) -> list[str]:
    """'Ours vs the authors'': both training curves at fixed episodes (reports.authors.comparison)."""

    parts = ["## Ours vs the authors'", "",
             "Training return (5-episode trailing mean, exploration noise and corrections in it) at fixed "
             "episodes: our IQM over seeds [95% CI] and the same for the authors' logged runs "
             "(janscholten/ppmp, analysis_batch/csv/oracledata.csv; reports/authors/PROVENANCE.json). "
             "Theirs ran on the older gym envs (Pendulum-v0, LunarLanderContinuous-v2); their DDPG is "
             "our ddpg-authors (critic lr 0.001, tau 0.001).", ""]
    if capped:
        parts += [f"Not compared on {', '.join(capped)}: our episodes there were cut below the env's own limit, "
                  "theirs ran to it.", ""]
    if table.empty:
        return parts + [f"(no env, agent and error rate of ours has one of episodes "
                        f"{', '.join(map(str, COMPARE_EPISODES))} in both sets)", ""]
    out = pd.DataFrame({
        "env": table["env"], "agent": table["agent"].map(agent_label), "teacher": table["teacher"],
        "error rate": [("–" if t == "none" else percent(e))
                       for t, e in zip(table["teacher"], table["error_rate"], strict=True)],
        "episode": table["episode"],
        "ours": [format_estimate(r.iqm, r.ci_low, r.ci_high) + f" (n={r.n})" for r in table.itertuples()],
        "authors'": [format_estimate(r.iqm_authors, r.ci_low_authors, r.ci_high_authors) + f" (n={r.n_authors})"
                     + (" ¹" if r.authors == SUBSTITUTE_LABEL else "") for r in table.itertuples()],
    })
    parts += [_markdown(out), ""]
    if (table["authors"] == SUBSTITUTE_LABEL).any():
        parts += ["¹ " + SUBSTITUTE_LABEL + ": our runs have no ddpg-authors, so our DDPG (other critic lr and "
                  "tau) is set beside their DDPG.", ""]
    return parts


def variants_section(table: pd.DataFrame, baseline: str = "default") -> list[str]:

    return ["## Effect of each detail", "",
            "Ablation variants (tag `variant`): IQM [95% CI] of the final return and the eval AUC over the "
            f"variant's runs (stratified by teacher and error rate), and P(variant > {baseline}) on the final "
            f"return over the tasks both have (ties count half; {baseline} against itself is 0.5). "
            "Figure: variants.png; table: variants.csv.", "", _markdown(variants_markdown(table, baseline)), ""]


def health_section(table: pd.DataFrame) -> list[str]:

    return ["## The actor's health", "",
            "Per agent, env, teacher, variant and error rate, over the runs (seeds): runs whose actor was saturated "
            f"at the end (at least {HEALTH_MAJORITY:.0%} of a fixed probe of replay states with some head's |pre-tanh| "
            "> 3, `actor/saturated`), the mean share of saturated episodes and of episodes with G collapsed "
            "(`selector/collapsed`), and IQM [95% CI] of the final greedy return (the actor alone), the deployed "
            "return (the policy the agent would deploy: PPMP's noise-free Q-filter between actor and predictor, "
            "no teacher; the actor for the other agents) and the training return. Figure: health.png; table: "
            "health.csv.", "", _markdown(health_markdown(table)), ""]


#: What a P(A > B) cell says when a side has one run: a bootstrap over one run resamples that run alone, so its
#: interval is a point, which reads as certainty.
ONE_RUN = "one run a side decides nothing"


def poi_cell(poi: float, low: float, high: float, n_a: int, n_b: int, form=None) -> str:
    """P(A > B) with its CI, or ONE_RUN when either side has a single run."""
    if min(n_a, n_b) < 2:
        return ONE_RUN
    return form(poi, low, high) if form else f"{poi:.2f} [{low:.2f}, {high:.2f}]"


def _interval(value: float, low: float, high: float) -> str:
    return f"{value:.2f} [{low:.2f}, {high:.2f}]".replace("-", "−")


def aggregate_section(agg) -> list[str]:
    """'Aggregate over envs': rliable's aggregates of the normalised scores (reports.aggregate.Aggregate)."""

    score = SCORE_LABELS.get(agg.metric, agg.metric)
    parts = ["## Aggregate over envs", "",
             f"Normalised score of a run: (R − R_random) / (R_oracle − R_random), R its {score}; 0 is random "
             "actions, 1 the env's oracle expert (references below and in normalization.json, per-run scores in "
             "normalized_scores.csv). Over all env × seed runs, as rliable defines them: *IQM* of the pooled runs, "
             "*mean* and *median* of the per-env mean scores, *optimality gap* = mean of max(0, 1 − score) "
             "(lower is better); [95% CI] from a stratified bootstrap (runs resampled within each env). "
             "One table per teacher and error rate; an agent without a teacher stands in under each. "
             "Figures: aggregate_intervals.png, performance_profile.png (fraction of runs with score > τ), "
             "aggregate_poi.png; tables: aggregate.csv, aggregate_poi.csv.", ""]
    parts += [f"- {n}" for n in agg.notes] + ([""] if agg.notes else [])
    if not agg.table.empty:
        for (teacher, err), rows in agg.table.groupby(["teacher", "error_rate"], sort=False, dropna=False):
            figures = teacher == agg.base[0] and (err == agg.base[1] or pd.isna(err))
            parts += [f"**{describe_condition((teacher, err))}**" + (" (the figures)" if figures else ""), ""]
            out = []
            for agent in sort_agents(rows["agent"].unique()):
                mine = rows[rows["agent"] == agent].set_index("metric")
                out.append({"agent": agent_label(agent), "runs": int(mine["runs"].iloc[0]),
                            **{m: _interval(mine.loc[m, "value"], mine.loc[m, "ci_low"], mine.loc[m, "ci_high"])
                               for m in AGGREGATE_METRICS}})
            parts += [_markdown(pd.DataFrame(out)), ""]
    if not agg.poi.empty:
        ref = agent_label(agg.reference)
        poi = pd.DataFrame({"baseline": agg.poi["baseline"].map(agent_label),
                            f"P({ref} > baseline)": [poi_cell(r.poi, r.ci_low, r.ci_high, r.n_reference,
                                                               r.n_baseline, _interval)
                                                      for r in agg.poi.itertuples()],
                            "runs": [f"{r.n_reference} vs {r.n_baseline}" for r in agg.poi.itertuples()]})
        parts += [f"P({ref} > baseline) over the {len(agg.envs)} envs at {describe_condition(agg.base)}: per env the "
                  "share of run pairs where it scores higher (ties half), averaged over envs.", "", _markdown(poi), ""]
    order = {e: i for i, e in enumerate(agg.envs)}
    keyed = sorted(agg.references.items(), key=lambda kv: (order.get(kv[0][0], len(order)), kv[0][0], kv[0][1] or 0))
    refs = pd.DataFrame([{"env": r.env, "episode cap": r.max_episode_steps or "env's own",
                          "R_random": number(r.random), "R_oracle": number(r.oracle), "episodes": r.episodes,
                          "from": "committed table" if r.source == "table" else "measured at the runs' cap"}
                         for _, r in keyed])
    if len(refs):
        parts += ["References: mean return of random actions and of the oracle expert over the episodes "
                  "(reset seeds 0 .. episodes − 1) at the runs' episode cap.", "", _markdown(refs), ""]
    return parts


def write_summary(out: Path, agg: pd.DataFrame, poi: pd.DataFrame, runs: pd.DataFrame, reference: str,
                  header: Sequence[str], notes: Sequence[str], sections: Sequence[str] = (),
                  poi_missing: str = "") -> list[Path]:
    """summary.md, summary.csv (the aggregates, long), probability_of_improvement.csv, runs.csv.

    ``sections``: further Markdown lines, placed before the notes.
    """
    paths = {"md": out / "summary.md", "csv": out / "summary.csv",
             "poi": out / "probability_of_improvement.csv", "runs": out / "runs.csv"}
    agg.to_csv(paths["csv"], index=False)
    poi.to_csv(paths["poi"], index=False)
    runs.to_csv(paths["runs"], index=False)
    parts = ["# Report", "", *header, ""]
    table = headline_table(agg)
    parts += ["## Headline numbers", "",
              "IQM over runs (seeds) with a bootstrap 95% CI over those runs in brackets. "
              "*final return*: greedy eval return (the actor alone, no noise, no teacher) over the last 10% of "
              "the episodes" + ("; *final deployed return*: the same for the policy the agent would deploy "
                                "(PPMP: its noise-free Q-filter between actor and predictor; the actor for the "
                                "others)" if HEADLINE["final_deployed_return"] in table else "") + "; "
              "*eval AUC*: area under the greedy-eval curve divided by its span (the curve's mean height); "
              "*to threshold*: the first evaluation at or above the env's threshold (a run that never gets "
              "there counts as its whole budget, so those entries are lower bounds); "
              "*feedback*: steps with a nonzero correction.", ""]
    parts += [_markdown(_pretty(table)) if len(table) else "(no runs)", ""]
    parts += ["## Probability of improvement", ""]
    pm = poi_markdown(poi, reference)
    if len(pm):
        on = "final return" if poi["metric"].iloc[0] == "final_eval_return" else \
            "final training return (the runs have no greedy evaluations)"
        parts += [f"P({agent_label(reference)} > baseline) on the {on}: the share of run pairs where "
                  f"{agent_label(reference)} scores higher (ties count half), averaged over tasks; "
                  "a baseline without a teacher stands in at every error rate.", "", _markdown(pm), ""]
    else:
        parts += [f"Not computed: {poi_missing or f'no runs of the reference agent {reference!r}'}.", ""]
    parts += [*sections, "## Notes", "", *[f"- {n}" for n in notes], ""]
    paths["md"].write_text("\n".join(parts))
    return list(paths.values())
