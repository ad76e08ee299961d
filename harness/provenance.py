"""Provenance: which code, libraries and machine made a run, as MLflow tags.

Every run the harness creates carries these tags (``MlflowTracker.start_run``
adds them): ``ppmp run`` runs, grid parents and their cell runs, study and
trial runs, human sessions and report runs. Grid cell runs are created by the
grid process, not by the worker that trained them; the workers import the same
checkout (local processes, or Ray nodes that run this package), so the grid's
tags describe them too.
"""

from __future__ import annotations

import functools
import platform
import socket
import subprocess
from importlib import metadata
from pathlib import Path

PREFIX = "ppmp."
GIT_COMMIT = PREFIX + "git_commit"
"""The commit of the checkout the package was imported from, or NOT_A_CHECKOUT."""
GIT_DIRTY = PREFIX + "git_dirty"
"""``true`` when tracked files differ from the commit or untracked, unignored files exist; ``false``; or n/a."""
PYTHON = PREFIX + "python"
CPU = PREFIX + "cpu"
HOST = PREFIX + "host"
VERSION = PREFIX + "version."
"""Prefix of the library versions: ``ppmp.version.torch``, ..., ``ppmp.version.ppmp-harness``."""

NOT_A_CHECKOUT = "not a git checkout"
DISTRIBUTION = "ppmp-harness"
LIBRARIES = ("torch", "gymnasium", "mlflow", "numpy", DISTRIBUTION)

SOURCE_ROOT = Path(__file__).resolve().parents[1]
"""The folder holding agents/, harness/, ...: a git checkout when run from one."""


def git_state(root: Path = SOURCE_ROOT, timeout: float = 5.0) -> tuple[str, str]:
    """(commit, dirty) of the checkout at ``root``; (NOT_A_CHECKOUT, "n/a") when it is none.

    ``root`` must be the top of the checkout: an installed package inside some
    other repository (a virtualenv in a project folder) is not that repository's code.
    """
    def git(*args: str) -> str:
        return subprocess.run(["git", "-C", str(root), *args], capture_output=True, text=True,
                              timeout=timeout, check=True).stdout.strip()

    try:
        top = Path(git("rev-parse", "--show-toplevel")).resolve()
        if top != root.resolve():
            return NOT_A_CHECKOUT, "n/a"
        commit = git("rev-parse", "HEAD")
        dirty = bool(git("status", "--porcelain"))
    except (OSError, subprocess.SubprocessError):
        return NOT_A_CHECKOUT, "n/a"
    return commit, "true" if dirty else "false"


def library_version(name: str) -> str:
    try:
        return metadata.version(name)
    except metadata.PackageNotFoundError:
        return "not installed"


def cpu_model() -> str:
    """The CPU's model name from /proc/cpuinfo (Linux), else what ``platform`` knows."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine() or "unknown"


def provenance_tags(root: Path = SOURCE_ROOT) -> dict[str, str]:
    """The provenance tags of a run made by this process."""
    commit, dirty = git_state(root)
    tags = {GIT_COMMIT: commit, GIT_DIRTY: dirty, PYTHON: platform.python_version(),
            CPU: cpu_model(), HOST: socket.gethostname()}
    tags.update({VERSION + lib: library_version(lib) for lib in LIBRARIES})
    return tags


@functools.cache
def _process_tags() -> tuple[tuple[str, str], ...]:
    return tuple(provenance_tags().items())


def current_tags() -> dict[str, str]:
    """``provenance_tags()``, computed once per process: git is asked once, not per run, and every run
    of a process (a grid's hundreds of cells) says the same, the code the process started with."""
    return dict(_process_tags())


def current_commit() -> str:
    return current_tags()[GIT_COMMIT]
