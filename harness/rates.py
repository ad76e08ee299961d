"""The loop rates measured per agent (measured_rates.json, written by studies/bench/measure_rates.py), and what a cell
is expected to take at them: the dry run's estimate and the grid's longest-first order."""

from __future__ import annotations

import json
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import TypeVar

#: Where ``studies/bench/measure_rates.py`` writes each agent's loop rate (env steps/s of one grid worker, one torch
#: thread, two workers at a time on the 2-core reference machine), with the commit and machine it measured on.
MEASURED_RATES_FILE = Path(__file__).with_name("measured_rates.json")
#: What `ppmp grid --dry-run` estimates a grid's time with (docs/guide/throughput.md, "The dry run's estimate").
MEASURED_STEPS_PER_S: dict[str, float] = json.loads(MEASURED_RATES_FILE.read_text())["steps_per_s"]
#: For an agent the table does not know: the slowest one's rate, so the estimate stays an upper bound.
UNKNOWN_AGENT_STEPS_PER_S = min(MEASURED_STEPS_PER_S.values())

C = TypeVar("C")


def steps_per_s(agent: str) -> float:
    """The measured loop rate of ``agent`` (the slowest agent's for one not measured)."""
    return MEASURED_STEPS_PER_S.get(agent, UNKNOWN_AGENT_STEPS_PER_S)


def estimated_seconds(steps_by_agent: dict[str, int], workers: int) -> float:
    """Wall seconds to train ``steps_by_agent`` env steps with ``workers`` processes at the measured rates.

    Work spreads evenly over the workers (a grid's cells are many and small next to its total), so the
    estimate is the one-worker time divided by ``workers``; greedy evaluations are left out (they act
    without learning, about 20x faster per step).
    """
    one = sum(steps / steps_per_s(agent) for agent, steps in steps_by_agent.items())
    return one / max(1, workers)


def longest_first(cells: Iterable[C], seconds: Sequence[float]) -> list[C]:
    """``cells`` ordered by their estimated ``seconds``, longest first; ties keep the grid's order.

    Workers take cells in order, so a long cell left to the end runs alone while the other workers idle: with
    D-COACH cells of a minute beside PMP cells of half an hour, longest first (LPT scheduling) bounds the
    makespan by 4/3 of the best (Graham 1969), where the grid's order can approach twice it.
    """
    ranked = sorted(enumerate(zip(cells, seconds, strict=True)), key=lambda item: (-item[1][1], item[0]))
    return [cell for _, (cell, _) in ranked]
