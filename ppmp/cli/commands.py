"""The subcommands' names, modules and one-line help: all ``ppmp --help`` needs, with no heavy import.

``ppmp --help`` lists them from here; only the subcommand that runs imports its module (and with it
torch, MLflow, pandas): startup time (``ppmp --help`` took 1.6-1.8 s when every module loaded first).
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Command:
    """One ``ppmp`` subcommand."""

    module: str
    """The module with its ``register(subparsers)``."""
    help: str
    """Its line in ``ppmp --help``."""


#: In the order ``ppmp --help`` lists them.
COMMANDS: dict[str, Command] = {
    "run": Command("ppmp.cli.run", "train one agent on one env, tracked in MLflow"),
    "agents": Command("ppmp.cli.agents", "list the agents and their default hyperparameters"),
    "check-agent": Command("ppmp.cli.check_agent", "check that an agent does what a fair comparison needs"),
    "grid": Command("ppmp.cli.grid",
                    "run a grid of cells (agents x envs x error rates x seeds), resumable, into MLflow"),
    "ui": Command("ppmp.cli.ui", "browse the runs in the MLflow UI (Ctrl-C stops it)"),
    "play": Command("ppmp.cli.play", "watch a run's trained policy: greedy episodes, returns, a video"),
    "bench": Command("ppmp.cli.bench", "env steps/s of the training loop vs the update limit (and SB3 DDPG)"),
    "teach": Command("ppmp.cli.teach", "give corrective feedback from the keyboard (human teacher)"),
    "serve-teach": Command("ppmp.cli.serve_teach",
                           "serve a teaching study to participants' browsers (a protocol file, a link each)"),
    "study": Command("ppmp.cli.study", "Optuna sensitivity study (N_Q x N_P by default), tracked in MLflow"),
    "report": Command("ppmp.cli.report", "figures and summary tables from an experiment's runs"),
    "record": Command("ppmp.cli.record", "results records: rerun sampled cells at this commit, bit for bit"),
}
