"""A small real grid in an MLflow store, for the report tests (and a bigger one to look at figures).

``build_grid`` writes the cells as grid files (one per env, beside the store)
and runs each with the grid orchestrator, as ``ppmp grid FILE`` does: one
parent run per grid file and one child run per cell, written by
``harness.grid.orchestrator.run_grid`` through real worker processes.

    python -m tests.tiny_grid --uri sqlite:///bench/store/mlflow.db --experiment demo \\
        --agents ddpg ddpg-authors --seeds 0 1 2 --episodes 30 -j 2
"""

from __future__ import annotations

import argparse
import logging
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

log = logging.getLogger(__name__)

#: The agents the fixture wants; the ones not registered yet (before they land on main) are dropped.
WANTED_AGENTS = ("ppmp", "pmp", "dcoach", "ddpg", "ddpg-authors")


@dataclass(frozen=True)
class Cell:
    """One grid cell: what ``RunConfig`` needs beyond the shared budget."""

    env_id: str
    agent: str
    seed: int
    error_rate: float = 0.0
    teacher: str = "oracle"
    """oracle, partial (LunarLander) or none."""


@dataclass(frozen=True)
class Budget:
    """What every cell of the grid shares."""

    episodes: int = 4
    max_episode_steps: int | None = 30
    eval_every: int = 2
    eval_episodes: int = 1
    agent_overrides: dict[str, Any] = field(default_factory=dict)
    checkpoint: bool = False


def available_agents(wanted: Sequence[str] = WANTED_AGENTS) -> list[str]:
    from agents.registry import agent_names

    known = set(agent_names())
    return [a for a in wanted if a in known]


def takes_feedback(agent: str) -> bool:
    from agents.registry import get_entry

    return bool(get_entry(agent).cls.takes_feedback)


def tiny_cells(agents: Sequence[str] | None = None, seeds: Sequence[int] = (0, 1),
               error_rates: Sequence[float] = (0.0, 0.2), env_id: str = "Pendulum-v1",
               partial_agents: Sequence[str] | None = None, partial_seeds: Sequence[int] = (0, 1)) -> list[Cell]:
    """The cells of a small grid on ``env_id`` plus the partial-teacher LunarLander cells.

    Agents that learn from feedback: seeds x error rates with the oracle.
    Agents that do not (DDPG): seeds only, no teacher (an error rate means nothing to them).
    LunarLander: the partial agents with the partial oracle and, beside them, with the full
    oracle at error rate 0 (a grid's partial env is one of its envs, so it has ordinary cells too).
    """
    agents = list(agents or available_agents())
    cells = []
    for a in agents:
        if takes_feedback(a):
            cells += [Cell(env_id, a, s, e) for e in error_rates for s in seeds]
        else:
            cells += [Cell(env_id, a, s, 0.0, "none") for s in seeds]
    if partial_seeds:
        lunar = "LunarLanderContinuous-v3"
        partial = list(partial_agents or [next(a for a in ("ppmp", "pmp", "dcoach") if a in agents)])
        cells += [Cell(lunar, a, s, 0.0, "oracle") for a in partial for s in partial_seeds]
        cells += [Cell(lunar, a, s, 0.0, "partial") for a in partial for s in partial_seeds]
    return cells


@dataclass(frozen=True)
class GridRun:
    """What ``build_grid`` ran: one parent run per grid file, the child runs in the order of the cells asked for."""

    parents: list[str]
    children: list[str]

    def __iter__(self):  # unpacks as (parents, children)
        return iter((self.parents, self.children))


def _identity(agent: str, env_id: str, seed: int, teacher: str, error_rate: float) -> tuple:
    return agent, env_id, int(seed), teacher, float(error_rate)


def grid_specs(cells: Sequence[Cell], budget: Budget = Budget()) -> list[dict[str, Any]]:
    """The grid files (as data) whose cells are exactly ``cells``: one per env, in the order the envs appear.

    A grid is a cross product, so each env's ordinary cells must be agents x error rates x
    seeds (DDPG: seeds only) and its partial-teacher cells need ordinary cells beside them;
    ``build_grid`` checks the expansion against ``cells`` and says which differ.
    """
    import dataclasses

    from agents.registry import resolve_config

    specs = []
    for env_id in dict.fromkeys(c.env_id for c in cells):
        main = [c for c in cells if c.env_id == env_id and c.teacher != "partial"]
        part = [c for c in cells if c.env_id == env_id and c.teacher == "partial"]
        if not main:
            raise ValueError(f"{env_id}: partial-teacher cells alone are not a grid; a grid's partial env is "
                             "also one of its envs, so add ordinary cells on it")
        agents = list(dict.fromkeys(c.agent for c in main))
        used = agents + [c.agent for c in part]
        overrides = {}
        for agent in dict.fromkeys(used):
            fields = {f.name for f in dataclasses.fields(resolve_config(agent))}
            chosen = {k: v for k, v in budget.agent_overrides.items() if k in fields}  # D-COACH: no learning_starts
            if chosen:
                overrides[agent] = chosen
        spec: dict[str, Any] = {
            "agents": agents, "envs": [env_id],
            "error_rates": list(dict.fromkeys(c.error_rate for c in main if c.teacher == "oracle")) or [0.0],
            "seeds": list(dict.fromkeys(c.seed for c in main)),
            "episodes": budget.episodes, "eval_every": budget.eval_every, "eval_episodes": budget.eval_episodes,
            "checkpoint": budget.checkpoint,
        }
        if budget.max_episode_steps is not None:
            spec["max_episode_steps"] = budget.max_episode_steps
        if overrides:
            spec["overrides"] = overrides
        if part:
            spec["partial"] = {"envs": [env_id], "agents": list(dict.fromkeys(c.agent for c in part)),
                               "error_rates": list(dict.fromkeys(c.error_rate for c in part)),
                               "seeds": list(dict.fromkeys(c.seed for c in part))}
        specs.append(spec)
    return specs


def _grid_file(uri: str, experiment: str, env_id: str) -> Path:
    """A fresh file name beside a SQLite store (a temporary folder otherwise); earlier grid files stay."""
    import tempfile

    from harness.tracking import sqlite_path

    folder = sqlite_path(uri).parent if uri.startswith("sqlite:///") else Path(tempfile.mkdtemp(prefix="grid-"))
    stem = f"{experiment}-{env_id}"
    path, n = folder / f"{stem}.yaml", 1
    while path.exists():
        n += 1
        path = folder / f"{stem}-{n}.yaml"
    return path


def build_grid(uri: str, experiment: str, cells: Sequence[Cell], budget: Budget = Budget(),
               jobs: int = 1) -> GridRun:
    """Run ``cells`` with the grid orchestrator (one grid file per env) into ``experiment``.

    Every cell must run here: a cell the experiment already holds FINISHED is skipped by the
    orchestrator (that is how grids resume), which this refuses rather than return another grid's run.
    """
    import yaml
    from mlflow.tracking import MlflowClient

    from harness.grid.executors import make_executor
    from harness.grid.orchestrator import run_grid
    from harness.grid.spec import load_grid

    wanted = [_identity(c.agent, c.env_id, c.seed, c.teacher, c.error_rate) for c in cells]
    if len(set(wanted)) != len(wanted):
        raise ValueError("a grid runs each cell once; the cells list one twice")
    key_of: dict[tuple, str] = {}
    parents: list[str] = []
    run_of: dict[str, str] = {}
    client = MlflowClient(uri)
    for spec in grid_specs(cells, budget):
        path = _grid_file(uri, experiment, spec["envs"][0])
        path.write_text(yaml.safe_dump(spec, sort_keys=False))
        grid = load_grid(path)
        for cell in grid.cells:
            t = cell.config.filled_teacher()
            key_of[_identity(cell.config.agent, cell.config.env_id, cell.config.seed, t.kind, t.error_rate)] = cell.key
        mine = {w for w in wanted if w[1] == spec["envs"][0]}
        made = {k for k in key_of if k[1] == spec["envs"][0]}
        if made != mine:
            raise ValueError(f"{path}: the cells are not a grid; it would add {sorted(made - mine)} and "
                             f"miss {sorted(mine - made)}")
        outcome = run_grid(grid, make_executor("local", jobs, None), uri, experiment,
                           command=f"ppmp grid {path} --experiment {experiment} -j {jobs}")
        if outcome.failed or outcome.skipped:
            raise RuntimeError(f"{path}: {len(outcome.failed)} cells failed, {outcome.skipped} were already "
                               f"finished in {experiment!r}; expected every cell to run here")
        parents.append(outcome.parent_run_id)
        for run in client.search_runs([outcome.experiment_id],
                                      f"tags.mlflow.parentRunId = '{outcome.parent_run_id}'", max_results=1000):
            run_of[run.data.tags["cell_key"]] = run.info.run_id
    return GridRun(parents, [run_of[key_of[w]] for w in wanted])


def rerun_cell(uri: str, experiment: str, cell: Cell, budget: Budget = Budget()) -> str:
    """One more FINISHED run of a cell, outside any grid; returns its run id.

    Made by hand on purpose: the orchestrator never runs a FINISHED cell again (that is
    how a grid resumes), so a second finished run of the same cell only comes from outside
    a grid, e.g. ``ppmp run`` into the grid's experiment. It carries the same tags
    (``run_tags``, cell_key included) as the grid's run of that cell.
    """
    import dataclasses

    from agents.registry import resolve_config
    from harness.config import RunConfig
    from harness.loop import run_name, train
    from harness.teachers import TeacherConfig
    from harness.tracking import MlflowTracker

    fields = {f.name for f in dataclasses.fields(resolve_config(cell.agent))}
    config = RunConfig(env_id=cell.env_id, agent=cell.agent, seed=cell.seed, episodes=budget.episodes,
                       teacher=TeacherConfig(kind=cell.teacher, error_rate=cell.error_rate),
                       agent_overrides={k: v for k, v in budget.agent_overrides.items() if k in fields},
                       eval_every=budget.eval_every, eval_episodes=budget.eval_episodes,
                       max_episode_steps=budget.max_episode_steps, checkpoint=budget.checkpoint)
    resolved = config.resolve()
    with MlflowTracker(uri, experiment).run(run_name(resolved)) as run:
        train(resolved, run)
    return run.run_id


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--uri", required=True)
    p.add_argument("--experiment", default="demo")
    p.add_argument("--agents", nargs="+", default=None)
    p.add_argument("--env", default="Pendulum-v1")
    p.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2])
    p.add_argument("--error-rates", nargs="+", type=float, default=[0.0, 0.2])
    p.add_argument("--episodes", type=int, default=30)
    p.add_argument("--max-episode-steps", type=int, default=None)
    p.add_argument("--eval-every", type=int, default=5)
    p.add_argument("--eval-episodes", type=int, default=3)
    p.add_argument("--partial-episodes", type=int, default=None,
                   help="also run the partial-teacher LunarLander cells with this many episodes")
    p.add_argument("--partial-max-steps", type=int, default=300)
    p.add_argument("--tiny", action="store_true", help="the test suite's tiny networks")
    p.add_argument("-j", "--jobs", type=int, default=2)
    a = p.parse_args(argv)
    overrides = {"hidden": [16, 16], "batch_size": 8, "learning_starts": 8} if a.tiny else {}
    budget = Budget(a.episodes, a.max_episode_steps, a.eval_every, a.eval_episodes, overrides)
    cells = tiny_cells(a.agents, a.seeds, a.error_rates, a.env, partial_seeds=())
    build_grid(a.uri, a.experiment, cells, budget, a.jobs)
    if a.partial_episodes:
        partial = [c for c in tiny_cells(a.agents, seeds=(), error_rates=(), partial_seeds=a.seeds)]
        build_grid(a.uri, a.experiment, partial,
                   Budget(a.partial_episodes, a.partial_max_steps, a.eval_every, a.eval_episodes, overrides),
                   a.jobs)
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
