"""PPMP benchmark harness: the public API and the ``ppmp`` command (ppmp/cli/), the top floor of the layout.

Everything here is re-exported from where it lives (ARCHITECTURE.md, "Map of the modules"); nothing below
imports this package. The names load on first use (PEP 562), so ``ppmp --help`` imports no torch.

```python
from ppmp import RunConfig, TeacherConfig, train
run = RunConfig(agent="ppmp", env_id="Pendulum-v1", episodes=2, teacher=TeacherConfig(error_rate=0.2)).resolve()
result = train(run)  # the loop takes a ResolvedRun: settings checked and filled in once
```
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

#: Public name -> the module it lives in.
_EXPORTS = {
    "RunConfig": "harness.config", "ResolvedRun": "harness.config", "ConfigError": "harness.config",
    "TeacherConfig": "harness.teachers.config",
    "train": "harness.loop", "RunResult": "harness.loop",
    "load_grid": "harness.grid.spec", "run_grid": "harness.grid.orchestrator",
    "register_agent": "agents.registry", "make_agent": "agents.registry", "agent_names": "agents.registry",
    "register_teacher": "harness.teachers.registry",
    "run_checks": "harness.tools.conformance",
    "save_checkpoint": "harness.checkpoint", "read_checkpoint": "harness.checkpoint",
    "rebuild_agent": "harness.checkpoint",
    "ReportConfig": "reports.report", "build_report": "reports.report",
    "read_record": "reports.record",
}

__all__ = [
    "ConfigError", "ReportConfig", "ResolvedRun", "RunConfig", "RunResult", "TeacherConfig", "agent_names",
    "build_report", "load_grid", "make_agent", "read_checkpoint", "read_record", "rebuild_agent", "register_agent",
    "register_teacher", "run_checks", "run_grid", "save_checkpoint", "train",
]

if TYPE_CHECKING:
    from agents.registry import agent_names, make_agent, register_agent
    from harness.checkpoint import read_checkpoint, rebuild_agent, save_checkpoint
    from harness.config import ConfigError, ResolvedRun, RunConfig
    from harness.grid.orchestrator import run_grid
    from harness.grid.spec import load_grid
    from harness.loop import RunResult, train
    from harness.teachers.config import TeacherConfig
    from harness.teachers.registry import register_teacher
    from harness.tools.conformance import run_checks
    from reports.record import read_record
    from reports.report import ReportConfig, build_report


def __getattr__(name: str) -> Any:
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'ppmp' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value  # the next access skips this function
    return value


def __dir__() -> list[str]:
    return sorted([*globals(), *_EXPORTS])
