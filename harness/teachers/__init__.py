"""Teachers: synthetic oracles (and, in later modules, humans) that give corrective feedback.

The names below load on first use (PEP 562): importing ``harness.teachers.config`` for its TeacherConfig
must not load numpy and gymnasium through this package (``ppmp run --help``'s startup time,
tests/test_first_hour.py).
"""

from __future__ import annotations

import importlib
from typing import Any

_WHERE = {
    "FeedbackContext": "harness.teachers.base", "NoTeacher": "harness.teachers.base",
    "Teacher": "harness.teachers.base",
    "TEACHER_KINDS": "harness.teachers.kinds", "TeacherConfig": "harness.teachers.config",
    "ResolvedTeacher": "harness.teachers.config",
    "make_teacher": "harness.teachers.factory",
    "OracleTeacher": "harness.teachers.oracle", "oracle_feedback": "harness.teachers.oracle",
    "RateSchedule": "harness.teachers.schedule", "default_schedule": "harness.teachers.schedule",
}

__all__ = list(_WHERE)


def __getattr__(name: str) -> Any:
    if name not in _WHERE:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    return getattr(importlib.import_module(_WHERE[name]), name)
