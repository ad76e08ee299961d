"""One report: runs -> frame -> summaries -> figures + tables, logged on a report run in MLflow."""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from harness import names as N
from harness.provenance import NOT_A_CHECKOUT
from harness.tracking import MlflowTracker, get_client
from reports import aggregate as AG
from reports import authors as A
from reports import health as H
from reports import metrics as M
from reports import record as R
from reports import teacher_models as TM
from reports import variants as V
from reports.data import DEFAULT_VARIANT, ReportDataError, RunFrame, load_frame, load_human
from reports.figures import AGGREGATE_FIGURES, FIGURES, FigureData, Skipped, ordered_envs, save, theme
from reports.provenance import UNRECORDED, append_code_versions
from reports.summary import (
    aggregate_section,
    authors_section,
    health_section,
    variants_section,
    write_csv,
    write_summary,
)

log = logging.getLogger(__name__)

#: Metrics aggregated into summary.csv.
#: (final_deployed_return last: the bootstrap's stream is shared in order, so the earlier metrics' intervals
#: stay what they were before it existed.)
SUMMARY_METRICS = ("final_eval_return", "final_train_return", "eval_auc", "episodes_to_threshold",
                   "env_steps_to_threshold", "feedback_to_threshold", "total_feedback", "final_deployed_return")


@dataclass(frozen=True)
class ReportConfig:
    """What to report on and where to put it."""

    experiments: tuple[str, ...]
    """MLflow experiments holding the grids' runs (quick, paper, results-pendulum, ...); may be empty
    when ``records`` are given."""
    out: Path
    """Folder for the figures and tables (created if missing)."""
    tracking_uri: str | None
    """The store (already resolved: --tracking-uri, $MLFLOW_TRACKING_URI or the embedded default);
    None for a report on records alone."""

    @property
    def store(self) -> str:
        """``tracking_uri``, for the parts that read experiments (there is one whenever there are experiments)."""
        if self.tracking_uri is None:
            raise ReportDataError("reading experiments needs a tracking store; expected --tracking-uri")
        return self.tracking_uri
    records: tuple[Path, ...] = ()
    """Results records (reports.record) to report on with the experiments, read before them."""
    write_record: bool = False
    """Also write the experiments' runs as a results record (episodes.csv.gz, provenance.json) in ``out``."""
    cache_dir: Path | None = None
    """Where the run frame is cached; None = OUT/.cache."""
    use_cache: bool = True
    """Read and write the cache (off: always read the store)."""
    reference: str = "ppmp"
    """The agent whose probability of improvement over each baseline is reported."""
    thresholds: dict[str, float] = field(default_factory=dict)
    """Per-env return thresholds overriding reports.metrics.DEFAULT_THRESHOLDS."""
    reps: int = 2000
    """Bootstrap replicates for the tables (figure curves use ``curve_reps``)."""
    curve_reps: int = 500
    """Bootstrap replicates per point of a learning curve."""
    seed: int = 0
    """Seed of the bootstrap's random stream (the report is deterministic)."""
    formats: tuple[str, ...] = ("png", "pdf")
    log_to_mlflow: bool = True
    """Log the figures and tables as artifacts of a report run in the experiment."""
    human_experiment: str = "human"
    workers: int = 8
    """Threads fetching metric histories."""
    teacher_episodes: int = 10
    """Rollouts of the partial teacher and the full oracle for their reference lines."""
    authors: bool = True
    """Overlay the authors' logged runs (reports/authors/) and compare with them in summary.md."""
    baseline_variant: str = DEFAULT_VARIANT
    """The variant the ordinary figures use and the others are compared with (runs without a tag are
    ``default``)."""

    @property
    def label(self) -> str:
        """The sources' names, for headers and messages."""
        return " + ".join([str(r) for r in self.records] + list(self.experiments))

    @property
    def cache(self) -> Path | None:
        if not self.use_cache:
            return None
        return self.cache_dir if self.cache_dir is not None else self.out / ".cache"


@dataclass
class ReportResult:
    files: list[Path]
    skipped: dict[str, str]
    """Figure -> why it was not drawn."""
    loaded: RunFrame
    report_run_id: str | None
    seconds: dict[str, float]


Progress = Callable[[str, int, int], None]


def _describe_skips(skipped: dict[str, int]) -> str:
    return ", ".join(f"{n} {why}" for why, n in sorted(skipped.items()))


def build_report(cfg: ReportConfig, progress: Progress | None = None) -> ReportResult:
    """Write every figure that has data, summary.md and the CSVs; raise ReportDataError on no data."""
    if cfg.out.exists() and not cfg.out.is_dir():
        raise ReportDataError(f"--out {cfg.out} is a file; expected a folder (it is created if missing)")
    seconds: dict[str, float] = {}
    t0 = time.perf_counter()
    loaded, sources = _load(cfg, progress)
    seconds["read"] = time.perf_counter() - t0
    sel = loaded.selection
    cfg.out.mkdir(parents=True, exist_ok=True)
    thresholds = {**M.DEFAULT_THRESHOLDS, **cfg.thresholds}

    t0 = time.perf_counter()
    all_summaries = M.run_summaries(loaded.frame, thresholds)
    # Several ablation variants: the ordinary figures and tables show one (default), the variants table all;
    # several teacher models: they show the runs without a model, the teacher-model table all.
    all_summaries = TM.with_models(all_summaries, loaded.frame)
    base = cfg.baseline_variant
    frame, summaries = TM.primary(V.primary(loaded.frame, base)), TM.primary(V.primary(all_summaries, base))
    agg = M.aggregate(summaries, SUMMARY_METRICS, reps=cfg.reps, seed=cfg.seed)
    poi = M.improvement_table(summaries, cfg.reference, metric=M.final_metric(summaries), reps=cfg.reps,
                              seed=cfg.seed)
    authors = A.load_table() if cfg.authors else None
    vs_authors = A.comparison(frame, authors, cfg.reps, cfg.seed) if authors is not None else None
    variants = V.variant_table(all_summaries, cfg.reps, cfg.seed, base) if V.has_variants(all_summaries) else None
    by_model = V.primary(all_summaries, base)
    models = TM.model_table(by_model, cfg.reps, cfg.seed) if TM.has_models(by_model) else None
    over_envs = AG.build(summaries, frame, ordered_envs(frame), cfg.reference, cfg.reps, cfg.seed, cfg.cache)
    # every variant: the actor's health is what the actor_bc variants are compared on
    health = H.health_table(TM.primary(all_summaries), cfg.reps, cfg.seed) if H.has_health(all_summaries) else None
    seconds["statistics"] = time.perf_counter() - t0

    data = FigureData(frame, summaries, thresholds, cfg.curve_reps, cfg.seed, cfg.cache,
                      cfg.teacher_episodes,
                      human=(load_human(cfg.store, cfg.human_experiment, cfg.cache, cfg.workers)
                             if cfg.experiments else None),
                      authors=authors)
    t0 = time.perf_counter()
    files, skipped = _draw_figures(cfg, data, variants, models, over_envs, health, progress)
    seconds["figures"] = time.perf_counter() - t0

    header = [f"{sources}: {len(sel.runs)} finished training runs "
              f"({summaries['agent'].nunique()} agents, {summaries['env'].nunique()} envs, "
              f"{len(loaded.frame)} training episodes over all runs together)."]
    notes = _notes(cfg, loaded, skipped, thresholds)
    if variants is not None:
        kept = sorted(set(frame["variant"]))
        notes.append(f"The runs carry {loaded.frame['variant'].nunique()} variants; every figure and table but "
                     f"*Effect of each detail* and variants.png uses variant {', '.join(kept)} only.")
    if models is not None:
        notes.append(f"The runs carry {by_model['teacher_model'].nunique()} teacher models; every figure and table "
                     "but *Robustness per teacher model* and robustness_models.png uses the runs without one.")
    sections, tables = _sections(cfg, frame, vs_authors, models, over_envs, variants, health)
    files += tables
    files += write_summary(cfg.out, agg, poi, summaries, cfg.reference, header, notes, sections,
                           M.poi_missing(summaries, cfg.reference))
    append_code_versions(cfg.out / "summary.md", sel.runs)
    if cfg.write_record:
        files += _write_record(cfg, loaded)

    run_id = _log_report_run(cfg, loaded, files) if cfg.log_to_mlflow and cfg.experiments else None
    return ReportResult(files, skipped, loaded, run_id, seconds)


def _draw_figures(cfg: ReportConfig, data: FigureData, variants: Any, models: Any, over_envs: Any, health: Any,
                  progress: Progress | None) -> tuple[list[Path], dict[str, str]]:
    """Every figure that has data, saved in ``cfg.formats``; the files, and why each skipped one was."""
    files: list[Path] = []
    skipped: dict[str, str] = {}
    for k, (stem, draw) in enumerate(FIGURES.items()):
        if progress:
            progress(f"figure {stem}", k, len(FIGURES))
        with theme():
            try:
                fig = draw(data)
            except Skipped as why:
                skipped[stem] = str(why)
                log.info("figure %s skipped: %s", stem, why)
                continue
            files += save(fig, cfg.out, stem, cfg.formats)
    if variants is not None:
        with theme():
            files += save(V.variants_figure(variants, cfg.baseline_variant), cfg.out, "variants", cfg.formats)
    if models is not None:
        with theme():
            files += save(TM.models_figure(models), cfg.out, "robustness_models", cfg.formats)
    if health is not None and not health.empty:
        with theme():
            files += save(H.health_figure(health), cfg.out, "health", cfg.formats)
    for stem, draw_over in (AGGREGATE_FIGURES.items() if over_envs is not None else ()):
        with theme():
            try:
                files += save(draw_over(over_envs), cfg.out, stem, cfg.formats)
            except Skipped as why:
                skipped[stem] = str(why)
    if progress:
        progress("figures", len(FIGURES), len(FIGURES))
    return files, skipped


def _sections(cfg: ReportConfig, frame: Any, vs_authors: Any, models: Any, over_envs: Any,
              variants: Any, health: Any) -> tuple[list[str], list[Path]]:
    """summary.md's optional sections (the authors', teacher models, over envs, variants, the actor's
    health) and their CSVs."""
    sections: list[str] = []
    files: list[Path] = []
    if vs_authors is not None:
        sections += authors_section(vs_authors, A.capped_envs(frame))
        files += write_csv(vs_authors, cfg.out / "vs_authors.csv")
    if models is not None:
        sections += TM.models_section(models)
        files += write_csv(models, cfg.out / "teacher_models.csv")
    if over_envs is not None:
        sections += aggregate_section(over_envs)
        files += AG.write_files(over_envs, cfg.out)
    if variants is not None:
        sections += variants_section(variants, cfg.baseline_variant)
        files += write_csv(variants, cfg.out / "variants.csv")
    if health is not None and not health.empty:
        sections += health_section(health)
        files += write_csv(health, cfg.out / "health.csv")
    return sections, files


def _load(cfg: ReportConfig, progress: Progress | None) -> tuple[RunFrame, str]:
    """Every record and experiment of ``cfg`` as one frame (reports.record.combine), and a phrase naming them."""
    sources: list[tuple[str, RunFrame]] = []
    said: list[str] = []
    for path in cfg.records:
        try:
            rec = R.read_record(path)
        except ReportDataError as exc:  # the record's own message, with the flag that named it
            raise ReportDataError(f"--from {path}: {exc}") from None
        sources.append((rec.name, rec.run_frame()))
        commits = [c for c in rec.provenance.get("git_commits") or {} if c not in (NOT_A_CHECKOUT, UNRECORDED)]
        made = f", made at commit {commits[0][:12]}" if len(commits) == 1 else ""
        said.append(f"Record `{path}` (experiment `{rec.name}`{made})")
    for name in cfg.experiments:
        loaded = load_frame(cfg.store, name, cfg.cache, cfg.workers,
                            progress=(lambda d, t: progress("reading runs", d, t)) if progress else None)
        sel = loaded.selection
        if not sel.runs:
            extra = f" ({_describe_skips(sel.skipped)})" if sel.skipped else ""
            raise ReportDataError(f"experiment {name!r} has no finished training runs{extra}; "
                                  f"run a grid into it first (ppmp grid FILE --experiment {name})")
        if loaded.frame.empty:
            raise ReportDataError(f"none of the {len(sel.runs)} finished runs of {name!r} has complete "
                                  f"per-episode metrics (first problem: {next(iter(loaded.dropped.values()))})")
        sources.append((name, loaded))
        said.append(f"Experiment `{name}` in `{cfg.tracking_uri}`")
    if not sources:
        raise ReportDataError("nothing to report on; expected --experiment NAME or --from RECORD")
    return R.combine(sources), "; ".join(said)


def _write_record(cfg: ReportConfig, loaded: RunFrame) -> list[Path]:
    """The record of the report's runs: only runs read from a store (a record is not re-recorded)."""
    if cfg.records or len(cfg.experiments) != 1:
        raise ReportDataError("--record writes one experiment's runs; expected exactly one --experiment "
                              "and no --from")
    client = get_client(cfg.store)
    exp = client.get_experiment_by_name(cfg.experiments[0])
    parents = {r.tags.get(N.PARENT_RUN_ID, "") for r in loaded.selection.runs}
    return R.write_record(cfg.out, loaded, R.grids_of(client, exp.experiment_id, parents), cfg.store)


def _notes(cfg: ReportConfig, loaded: RunFrame, skipped: dict[str, str],
           thresholds: dict[str, float]) -> list[str]:
    sel = loaded.selection
    notes = []
    if sel.skipped:
        notes.append(f"Runs left out: {_describe_skips(sel.skipped)}.")
    for run_id, why in loaded.dropped.items():
        notes.append(f"Run `{run_id}` dropped: {why}.")
    for stem, why in skipped.items():
        notes.append(f"Figure *{stem}* skipped: {why}.")
    envs = sorted(set(loaded.frame["env"]))
    notes.append("Return thresholds: " + ", ".join(
        f"{e} {thresholds[e]:g}" if e in thresholds else f"{e} none" for e in envs) + " (--threshold ENV=VALUE).")
    capped = loaded.frame.loc[loaded.frame["max_episode_steps"] > 0, "max_episode_steps"]
    if len(capped):
        notes.append(f"Episodes were cut at {int(capped.min())}"
                     + (f"-{int(capped.max())}" if capped.max() != capped.min() else "")
                     + " steps (max_episode_steps): returns, and how they compare with the thresholds, "
                       "are for the shortened episodes.")
    if "partial_oracle" not in skipped:
        notes.append(f"Partial-oracle reference lines: the partial teacher and the full oracle flown on their own "
                     f"for {cfg.teacher_episodes} episodes from reset seeds 0..{cfg.teacher_episodes - 1}, "
                     "with the runs' episode cap.")
    notes.append("Sensitivity to N_Q and N_P (paper Fig. 5, top right): `ppmp study` draws it, sensitivity.png "
                 "in its --out (`ppmp study --report-only` redraws it from the study's storage).")
    notes.append(f"Bootstrap: {cfg.reps} replicates for the tables, {cfg.curve_reps} per curve point, "
                 f"seed {cfg.seed}; percentile intervals.")
    notes.append(f"Run set key `{sel.key()}`" + (" (read from the cache)." if loaded.from_cache else "."))
    return notes


def _log_report_run(cfg: ReportConfig, loaded: RunFrame, files: list[Path]) -> str:
    tracker = MlflowTracker(cfg.tracking_uri, cfg.experiments[0])
    tags = {N.KIND: N.KIND_REPORT, N.REPORT_RUNS: str(len(loaded.selection.runs)),
            N.REPORT_RUNS_KEY: loaded.selection.key()}
    with tracker.run(f"report {cfg.label}", tags=tags) as run:
        for path in files:
            run.log_file(path, "figures" if path.suffix in (".png", ".pdf") else None)
    return run.run_id
