"""The authors' human runs -> feedback statistics, teacher-model fits, and the human-like preset's values.

    python -m studies.derive.human_calibration derive DIR --commit SHA   # DIR: janscholten/ppmp's human_analysis/csv
    python -m studies.derive.human_calibration figure                 # docs/teachers/calibration.png (seconds)
    python -m studies.derive.human_calibration simulate --store sqlite:////tmp/calib.db [-j 2]   # learning agents
    python -m studies.derive.human_calibration figure --store sqlite:////tmp/calib.db           # ... drawn instead

``derive`` writes reports/authors/human_logs.csv.gz, a compact copy of the 48
per-session logs (one row per episode: env, agent, participant, run, episode,
return, gain, feedback share), and reports/authors/human_calibration.json:
where the files came from (repository, commit, each file's SHA-256), the
statistics per run and per (env, agent), and the fits that
harness/presets.py's ``human-like`` preset copies (tests/test_human_calibration.py
checks that they agree). What the source files are, read from them:

- one file per session, named ``{env}_{agent}_{participant}{5 digits}.csv``
  (``pd`` Pendulum-v0, ``mc`` MountainCarContinuous-v0; ``ppmp`` or ``dcoach``;
  three participants per env, two letters each, four sessions per agent); whitespace-separated columns
  Environment, Seed (the file's tag), Algorithm, Error, Episode (from 0),
  Reward, Gain (PPMP only), Feedback;
- Feedback is the share of the episode's steps with feedback (their loop
  counts a step when the person gave h != 0); there are no per-step events;
- Pendulum episodes are 200 steps; Mountain Car episodes end at the goal, and
  their lengths are not logged, so fatigue there is fitted in episodes of full
  feedback, not in events, and the preset has no fatigue for it.

``figure`` draws docs/teachers/calibration.png (and its numbers,
docs/teachers/calibration.json): the participants' feedback share per episode
and when it stopped, against our human-like teacher and our default oracle
driven through the same sessions' returns (``teacher_on_returns``: the real
model wrappers, no training), all measured by the same functions
(harness/human/feedback_stats.py and calibration.py). ``simulate`` runs
the learning-agent counterpart (PPMP and D-COACH on Pendulum-v1 with the
plain oracle and with ``--preset human-like``, a grid with two variants) into
a store, and ``figure --store`` draws those runs instead.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import math
import re
import subprocess
import sys
import tempfile
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pandas as pd

from harness.human.calibration import fit_fatigue, fit_quit
from harness.human.feedback_stats import EpisodeLog, quit_episode
from harness.teachers.base import FeedbackContext
from harness.teachers.models import apply_models, parse_models
from harness.teachers.oracle import OracleTeacher
from harness.teachers.schedule import RateSchedule
from reports.data import load_frame

ROOT = Path(__file__).resolve().parents[2]
TABLE = ROOT / "reports" / "authors" / "human_logs.csv.gz"
FITS = ROOT / "reports" / "authors" / "human_calibration.json"
FIGURE = ROOT / "docs" / "teachers" / "calibration.png"
SOURCE_REPO = "https://github.com/janscholten/ppmp"
SOURCE_DIR = "human_analysis/csv"
#: Their gym ids -> ours (same dynamics and limits).
ENVS = {"pd": ("Pendulum-v0", "Pendulum-v1"), "mc": ("MountainCarContinuous-v0", "MountainCarContinuous-v0")}
#: Steps per episode where every episode has the same length (Pendulum's time limit).
FIXED_LENGTH = {"Pendulum-v1": 200}
AGENTS = {"ppmp": "ppmp", "dcoach": "dcoach"}
NAME = re.compile(r"^(pd|mc)_(ppmp|dcoach)_([a-z]{2})(\d{5})\.csv$")
#: The quit windows tried; the fit keeps the one that explains the most runs (ties: the smaller).
QUIT_WINDOWS = (1, 3, 5)
COLUMNS = ["env", "source_env", "agent", "participant", "run", "episode", "return", "gain", "feedback"]


# -- derive ----------------------------------------------------------------------------------------

def read_logs(folder: Path) -> tuple[pd.DataFrame, list[dict]]:
    """Every session file of ``folder`` -> the compact table, and each file's name, rows and SHA-256."""
    frames, files = [], []
    for path in sorted(folder.iterdir()):
        m = NAME.match(path.name)
        if m is None:
            continue
        env_tag, agent, participant, digits = m.groups()
        raw = pd.read_csv(path, sep=r"\s+")
        source_env, env = ENVS[env_tag]
        if set(raw["Environment"]) != {source_env} or not (raw["Episode"].to_numpy() == np.arange(len(raw))).all():
            raise ValueError(f"{path.name}: expected one {source_env} run with episodes 0, 1, 2, ...")
        frames.append(pd.DataFrame({
            "env": env, "source_env": source_env, "agent": AGENTS[agent], "participant": participant,
            "run": f"{participant}{digits}", "episode": raw["Episode"].to_numpy() + 1,
            "return": raw["Reward"].astype(float), "gain": raw["Gain"].astype(float) if "Gain" in raw else math.nan,
            "feedback": raw["Feedback"].astype(float)}))
        files.append({"file": f"{SOURCE_DIR}/{path.name}", "episodes": len(raw),
                      "sha256": hashlib.sha256(path.read_bytes()).hexdigest()})
    if not frames:
        raise ValueError(f"no session files (pd_ppmp_js12345.csv, ...) in {folder}")
    return pd.concat(frames, ignore_index=True)[COLUMNS], files


def episode_logs(table: pd.DataFrame) -> dict[tuple[str, str, str], EpisodeLog]:
    """(env, agent, run) -> the run's EpisodeLog (lengths where the env fixes them)."""
    out = {}
    for (env, agent, run), rows in table.sort_values("episode").groupby(["env", "agent", "run"], sort=True):
        n = len(rows)
        lengths = np.full(n, FIXED_LENGTH[env]) if env in FIXED_LENGTH else None
        out[(env, agent, run)] = EpisodeLog(rows["return"].to_numpy(np.float64),
                                            rows["feedback"].to_numpy(np.float64), lengths)
    return out


def run_statistics(log: EpisodeLog) -> dict:
    """What one run's feedback did: its start, its total, when it stopped and where the return was then."""
    q = quit_episode(log.shares)
    fit = fit_fatigue(log)
    last = len(log.shares) if q is None else q - 1
    return {
        "initial_share": float(np.mean(log.shares[:5])),
        "total_feedback": float(np.sum(log.shares * (log.lengths if log.lengths is not None else 1.0))),
        "quit_at": q, "return_before_quit": float(log.returns[last - 1]),
        "fatigue_initial": fit.initial, "fatigue_half_life": fit.half_life, "fatigue_rmse": fit.rmse,
    }


def _quartiles(values: Sequence[float]) -> list[float]:
    return [float(v) for v in np.percentile(np.asarray(values, np.float64), [25, 50, 75])]


def per_participant(stats: dict[str, dict], episodes: dict[str, int]) -> dict:
    """Per participant (the run tag's two letters): medians over their sessions."""
    out = {}
    for who in sorted({r[:2] for r in stats}):
        mine = {r: s for r, s in stats.items() if r[:2] == who}
        out[who] = {"sessions": len(mine),
                    "initial_share": float(np.median([s["initial_share"] for s in mine.values()])),
                    "quit_at": float(np.median([s["quit_at"] or episodes[r] + 1 for r, s in mine.items()])),
                    "total_feedback": float(np.median([s["total_feedback"] for s in mine.values()])),
                    "fatigue_half_life": float(np.median([s["fatigue_half_life"] for s in mine.values()]))}
    return out


def group_fits(logs: dict[tuple[str, str, str], EpisodeLog]) -> dict:
    """Per (env, agent): the fits pooled over its runs (medians of the per-run fatigue fits; one quit fit)."""
    out: dict = {}
    for env, agent in sorted({(e, a) for e, a, _ in logs}):
        mine = {r: log for (e, a, r), log in logs.items() if (e, a) == (env, agent)}
        stats = {r: run_statistics(log) for r, log in mine.items()}
        quits = [fit_quit(list(mine.values()), w) for w in QUIT_WINDOWS]
        best = max(quits, key=lambda f: (f.consistent, -f.window))
        out.setdefault(env, {})[agent] = {
            "runs": len(mine), "participants": sorted({r[:2] for r in mine}),
            "half_life_unit": "feedback events" if env in FIXED_LENGTH else "episodes of full feedback",
            "initial_share_quartiles": _quartiles([s["initial_share"] for s in stats.values()]),
            "fatigue_initial_quartiles": _quartiles([s["fatigue_initial"] for s in stats.values()]),
            "fatigue_half_life_quartiles": _quartiles([s["fatigue_half_life"] for s in stats.values()]),
            "quit_at_quartiles": _quartiles([s["quit_at"] or len(mine[r].shares) + 1 for r, s in stats.items()]),
            "quit": {"threshold": best.threshold, "window": best.window, "consistent": best.consistent,
                     "runs": best.runs},
            "quit_by_window": {str(f.window): {"threshold": f.threshold, "consistent": f.consistent} for f in quits},
            "per_participant": per_participant(stats, {r: len(log.shares) for r, log in mine.items()}),
            "per_run": stats,
        }
    return out


def preset_models(fits: dict) -> dict:
    """The human-like preset's teacher fields per (our env, agent), from the fits (rounded as the preset has them).

    ``amount``: the median fitted initial share, on a flat schedule (people did not
    anneal theirs); ``fatigue``: the median half-life; ``quit``: the threshold that
    explains the most runs, only where it explains at least a third of them. Only
    envs whose episode lengths are known (Pendulum) get an entry: elsewhere the
    half-life has no unit of events, and the preset refuses the env.
    """
    out: dict = {}
    for env, per_agent in fits.items():
        for agent, f in per_agent.items():
            if f["half_life_unit"] != "feedback events":
                continue
            model: dict = {"fatigue": {"half_life": float(round(f["fatigue_half_life_quartiles"][1], -1))}}
            if f["quit"]["consistent"] * 3 >= f["quit"]["runs"]:
                model["quit"] = {"threshold": float(round(f["quit"]["threshold"])), "window": f["quit"]["window"]}
            out.setdefault(env, {})[agent] = {"amount": round(f["fatigue_initial_quartiles"][1], 2),
                                              "end": FLAT_END, "span": 1.0, "model": model}
    return out


#: A schedule end no run reaches: the rate stays at ``amount`` (people have no schedule).
FLAT_END = 1e9


def derive(folder: Path, commit: str) -> dict:
    table, files = read_logs(folder)
    TABLE.parent.mkdir(parents=True, exist_ok=True)
    table.to_csv(TABLE, index=False, float_format="%.6g", compression={"method": "gzip", "mtime": 0})
    fits = group_fits(episode_logs(table))
    doc = {
        "source": {"repository": SOURCE_REPO, "commit": commit, "folder": SOURCE_DIR, "files": files,
                   "read_by": "studies/derive/human_calibration.py derive"},
        "table": str(TABLE.relative_to(ROOT)),
        "recorded_ppmp_teach_sessions": 0,
        "per_step_note": ("The authors' logs hold no per-step events, so delay and lapses are not fitted to them; "
                          "no recorded ppmp teach session of a person exists in this project yet, so those fits "
                          "rest on 0 sessions and the human-like preset has neither model."),
        "preset_rules": " ".join((preset_models.__doc__ or "").split("\n\n", 1)[1].split()),
        "fits": fits,
        "preset": preset_models(fits),
    }
    FITS.write_text(json.dumps(doc, indent=1) + "\n")
    return doc


# -- simulate and draw -----------------------------------------------------------------------------

def teacher_on_returns(log: EpisodeLog, fields: dict, seed: int, steps: int = 200) -> EpisodeLog:
    """Our teacher (schedule ``fields`` and teacher models) driven through a logged run's own returns.

    The inner oracle always finds fault (its expert is out of the action range),
    so its share is the schedule's rate: an upper bound on what a real oracle
    says, which is silent where the agent is within d. The models are the real
    wrappers (harness.teachers.models.apply_models), fed the run's returns as
    their past returns, so quitting reacts to what the participants' agents did.
    """
    rng = np.random.default_rng(np.random.SeedSequence(seed))
    schedule = RateSchedule(fields["amount"], fields["end"], fields["span"])
    oracle = OracleTeacher(lambda obs: np.array([10.0]), np.array([0.5]), schedule, 0.0, "vector", rng, act_dim=1)
    teacher = apply_models(oracle, parse_models(fields.get("model")), rng, np.array([4.0]))
    shares = []
    for e in range(1, len(log.returns) + 1):
        past = tuple(float(r) for r in log.returns[: e - 1])
        given = sum(teacher.feedback(np.zeros(3), np.zeros(1), FeedbackContext(e, k, 0.0, past)) is not None
                    for k in range(steps))
        shares.append(given / steps)
    return EpisodeLog(log.returns, np.asarray(shares), np.full(len(shares), steps))


#: The default oracle's schedule on Pendulum (harness/teachers/schedule.py), for comparison.
DEFAULT_FIELDS = {"amount": 0.3, "end": 50.0, "span": 40.0}


def counterfactuals(human: dict, preset: dict) -> dict[str, dict[tuple[str, str, str], EpisodeLog]]:
    """Per teacher (human-like, oracle): every Pendulum human run's returns, taught by that teacher instead."""
    out: dict = {"human-like": {}, "oracle": {}}
    for i, ((env, agent, run), log) in enumerate(sorted(human.items())):
        if env not in preset:
            continue
        out["human-like"][(env, agent, run)] = teacher_on_returns(log, preset[env][agent], seed=i)
        out["oracle"][(env, agent, run)] = teacher_on_returns(log, DEFAULT_FIELDS, seed=i)
    return out


def summarize(logs: dict) -> dict:
    """Per agent: the quartiles over runs of the statistics the figure shows."""
    out: dict = {}
    for agent in sorted({a for _, a, _ in logs}):
        stats = [run_statistics(log) for (_, a, _), log in logs.items() if a == agent]
        n = len(next(iter(logs.values())).shares)
        out[agent] = {
            "runs": len(stats),
            "initial_share_quartiles": _quartiles([s["initial_share"] for s in stats]),
            "quit_at_quartiles": _quartiles([s["quit_at"] or n + 1 for s in stats]),
            "total_feedback_quartiles": _quartiles([s["total_feedback"] for s in stats]),
        }
    return out


def draw(human: dict, simulated: dict[str, dict], out: Path) -> Path:
    # matplotlib only for the figure subcommand: derive and simulate draw nothing
    from matplotlib.figure import Figure

    from reports.figures import theme  # matplotlib (above)
    from reports.style import agent_color, agent_label

    env = "Pendulum-v1"
    agents = ["ppmp", "dcoach"]
    teachers = [("authors' participants", human, "-"), ("our human-like preset", simulated["human-like"], "--"),
                ("our default oracle schedule", simulated["oracle"], ":")]
    with theme():
        fig = Figure(figsize=(11, 6.8), layout="constrained")
        axes = fig.subplots(2, 2, squeeze=False)
        for j, agent in enumerate(agents):
            color = agent_color(agent)
            for k, (label, logs, ls) in enumerate(teachers):
                mine = [log for (e, a, _), log in logs.items() if e == env and a == agent]
                shares = np.vstack([log.shares for log in mine])
                x = np.arange(1, shares.shape[1] + 1)
                c = color if k < 2 else "0.35"
                if k == 0:
                    for row in shares:
                        axes[0, j].plot(x, row, color=color, lw=0.5, alpha=0.25)
                axes[0, j].plot(x, np.median(shares, 0), color=c, ls=ls, lw=1.8,
                                label=f"{label} (median of {len(mine)})")
                quits = np.sort([quit_episode(log.shares) or len(log.shares) + 1 for log in mine])
                axes[1, j].step(np.r_[0, quits], np.r_[0, np.arange(1, len(quits) + 1) / len(quits)], where="post",
                                color=c, ls=ls, lw=1.8, label=label)
            axes[0, j].set_title(f"{env} · {agent_label(agent)} · feedback per episode")
            axes[0, j].set_xlabel("episode")
            axes[0, j].set_ylabel("share of steps with feedback")
            axes[0, j].set_xlim(0, 100)
            axes[0, j].legend(fontsize="small")
            axes[1, j].set_title(f"{env} · {agent_label(agent)} · when feedback stopped for good")
            axes[1, j].set_xlabel("first episode of the final silence (201: never)")
            axes[1, j].set_ylabel("share of sessions (ECDF)")
            axes[1, j].set_xlim(0, 205)
        fig.suptitle("Real feedback (the authors' participants, janscholten/ppmp human_analysis/csv; thin lines: "
                     "each session)\nagainst our teachers driven through the same sessions' returns")
        out.parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(out, dpi=110)
    return out


SIM_YAML = """\
# Our teachers on learning agents (studies/derive/human_calibration.py simulate), beside the participants.
agents: [ppmp, dcoach]
envs: [Pendulum-v1]
error_rates: [0.0]
seeds: [{seeds}]
episodes: {episodes}
eval_every: 0
checkpoint: false
variants:
  oracle: {{}}
  human-like: {{preset: human-like}}
"""


def simulate(store: str, seeds: int, episodes: int, jobs: int) -> int:
    """The learning-agent counterpart (minutes of CPU per run): a grid into ``store``, read by ``figure --store``."""
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "calibration.yaml"
        path.write_text(SIM_YAML.format(seeds=", ".join(str(s) for s in range(seeds)), episodes=episodes))
        return subprocess.call([sys.executable, "-m", "ppmp.cli", "grid", str(path), "--experiment",
                                "calibration", "--tracking-uri", store, "-j", str(jobs)])


def simulated_logs(store: str) -> dict[str, dict[tuple[str, str, str], EpisodeLog]]:
    """variant -> (env, agent, run id) -> EpisodeLog of each simulated run, from its logged feedback/rate."""
    frame = load_frame(store, "calibration").frame
    out: dict = {}
    for (variant, env, agent, run), rows in frame.sort_values("episode").groupby(
            ["variant", "env", "agent", "run_id"]):
        out.setdefault(variant, {})[(env, agent, run)] = EpisodeLog(
            rows["train_return"].to_numpy(np.float64), rows["feedback_rate"].to_numpy(np.float64),
            rows["episode_length"].to_numpy(np.int64))
    return out


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m studies.derive.human_calibration", description=__doc__.split("\n")[0])
    sub = p.add_subparsers(dest="command", required=True)
    d = sub.add_parser("derive")
    d.add_argument("folder", type=Path)
    d.add_argument("--commit", required=True, help="the janscholten/ppmp commit the files are from")
    s = sub.add_parser("simulate")
    s.add_argument("--store", required=True)
    s.add_argument("--seeds", type=int, default=3)
    s.add_argument("--episodes", type=int, default=100)
    s.add_argument("-j", type=int, default=2)
    f = sub.add_parser("figure")
    f.add_argument("--store", default=None, help="a store written by simulate: its runs replace the "
                                                 "counterfactual teachers in the figure")
    f.add_argument("--out", type=Path, default=FIGURE)
    args = p.parse_args(argv)
    if args.command == "derive":
        doc = derive(args.folder, args.commit)
        print(json.dumps(doc["preset"], indent=1))
        return 0
    if args.command == "simulate":
        return simulate(args.store, args.seeds, args.episodes, args.j)
    human = episode_logs(pd.read_csv(TABLE))
    preset = json.loads(FITS.read_text())["preset"]
    sim = simulated_logs(args.store) if args.store else counterfactuals(human, preset)
    path = draw(human, sim, args.out)
    pendulum = {k: v for k, v in human.items() if k[0] == "Pendulum-v1"}
    summary = {"source": "learning agents, " + args.store if args.store else
               "our teachers on the participants' own returns (teacher_on_returns)",
               "participants": summarize(pendulum), **{name: summarize(logs) for name, logs in sim.items()}}
    (args.out.parent / "calibration.json").write_text(json.dumps(summary, indent=1) + "\n")
    print(path)
    print(json.dumps(summary, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
