"""One seed of one trial as a grid cell: what a study hands to a grid executor.

Kept apart from the engine so that a worker, which unpickles these cells, loads no Optuna or MLflow.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

from harness import names
from harness.grid.spec import Cell


@dataclass(frozen=True)
class SeedCell(Cell):
    """A trial's seed: a cell whose key names the trial too, since two trials may draw the same point
    (tpe, a categorical, a failed grid point run again) and run the same cell at once. The run's
    ``cell_key`` tag is the cell's own (``run.key``)."""

    trial: int = 0
    """The Optuna trial's number."""
    study_tags: Mapping[str, str] = field(default_factory=dict)
    """The study's and the trial's tags (``optuna.study``, ``optuna.trial``) the seed's run carries."""

    @property
    def key(self) -> str:
        return f"{self.run.key}@trial{self.trial}"

    def tags(self) -> dict[str, str]:
        return {**super().tags(), **self.study_tags, names.KIND: names.KIND_SEED}
