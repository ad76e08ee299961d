"""A small real grid in an MLflow store, for the report tests (and a bigger one to look at figures).

Stand-in for ``ppmp grid`` until the grid orchestrator lands: ``build_grid``
is the one function to swap for it. It writes what the grid writes (DESIGN.md
tracking schema): one parent run per invocation and one child run per cell,
tagged agent, env, error_rate, seed, teacher, cell_key and nested through
``mlflow.parentRunId``, each a real ``harness.loop.train`` run.

    python -m tests.tiny_grid --uri sqlite:///bench/store/mlflow.db --experiment demo \\
        --agents ddpg ddpg-authors --seeds 0 1 2 --episodes 30 -j 2
"""

from __future__ import annotations

import argparse
import logging
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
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
    """
    agents = list(agents or available_agents())
    cells = []
    for a in agents:
        if takes_feedback(a):
            cells += [Cell(env_id, a, s, e) for e in error_rates for s in seeds]
        else:
            cells += [Cell(env_id, a, s, 0.0, "none") for s in seeds]
    partial = list(partial_agents or [next(a for a in ("ppmp", "pmp", "ddpg") if a in agents)])
    cells += [Cell("LunarLanderContinuous-v3", a, s, 0.0, "partial") for a in partial for s in partial_seeds]
    return cells


def _config(cell: Cell, budget: Budget):
    import dataclasses

    from agents.registry import resolve_config
    from harness.config import RunConfig
    from harness.teachers import TeacherConfig

    fields = {f.name for f in dataclasses.fields(resolve_config(cell.agent))}
    overrides = {k: v for k, v in budget.agent_overrides.items() if k in fields}  # D-COACH has no learning_starts
    return RunConfig(env_id=cell.env_id, agent=cell.agent, seed=cell.seed, episodes=budget.episodes,
                     teacher=TeacherConfig(kind=cell.teacher, error_rate=cell.error_rate),
                     agent_overrides=overrides, eval_every=budget.eval_every,
                     eval_episodes=budget.eval_episodes, max_episode_steps=budget.max_episode_steps,
                     checkpoint=budget.checkpoint)


def _run_cell(args: tuple[str, str, str, Cell, Budget]) -> str:
    uri, experiment, parent_id, cell, budget = args
    import torch

    torch.set_num_threads(1)
    from harness.loop import run_name, train
    from harness.tracking import MlflowTracker

    config = _config(cell, budget)
    tracker = MlflowTracker(uri, experiment)
    with tracker.run(run_name(config), parent_run_id=parent_id) as run:
        train(config, run)
    return run.run_id


def build_grid(uri: str, experiment: str, cells: Sequence[Cell], budget: Budget = Budget(),
               jobs: int = 1) -> tuple[str, list[str]]:
    """Run ``cells`` as child runs of one parent run; returns (parent run id, child run ids)."""
    from harness.tracking import MlflowTracker

    tracker = MlflowTracker(uri, experiment)
    with tracker.run(f"grid {experiment} ({len(cells)} cells)", tags={"ppmp.kind": "grid"}) as parent:
        work = [(uri, experiment, parent.run_id, c, budget) for c in cells]
        if jobs <= 1:
            ids = [_run_cell(w) for w in work]
        else:
            with ProcessPoolExecutor(max_workers=jobs) as pool:
                ids = list(pool.map(_run_cell, work))
    return parent.run_id, ids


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
