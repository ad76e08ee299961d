"""The study's named choices, apart from its engine (harness/study/config.py): ``ppmp study --help``
lists them without loading Optuna and torch, which take seconds to import (docs/guide/cli.md, "Start-up
time")."""

from __future__ import annotations

from pathlib import Path
from typing import Literal, get_args

#: The Optuna samplers a study file (or --sampler) may name.
Sampler = Literal["grid", "tpe", "random"]
SAMPLERS: tuple[str, ...] = get_args(Sampler)
#: The pruners a study file may name.
Pruner = Literal["median", "none"]
#: The study ``ppmp study`` runs without a file: the paper's N_P x N_Q grid.
DEFAULT_CONFIG = Path(__file__).resolve().parents[2] / "studies" / "sensitivity.yaml"
