"""Teacher kinds beyond the built-in ones (oracle, partial, policy, none; human through ``ppmp teach``), as
agents/registry.py has agents. Three ways in, as gymnasium has for envs:

- ``register_teacher(name, factory, summary=...)`` from your own code (a grid's ``imports:`` module, say);
- an entry point in the group ``ppmp.teachers`` of an installed distribution (``[project.entry-points."ppmp.teachers"]
  my-teacher = "my_pkg.teachers:make_my_teacher"``), found the first time an unknown kind is asked for or the
  teachers are listed; a plugin that fails to load is one line naming its distribution, and every other teacher
  keeps working;
- ``module:factory`` as the kind (``--teacher my_pkg.teachers:make_my_teacher``): the module is imported and the
  factory registered under that name.

A factory is called as ``factory(config, env_id, action_space, rng)`` with the run's resolved ``TeacherConfig``
(error rate, error model, resolution d, schedule: it decides what to make of them) and the teacher's own random
stream, and returns a ``Teacher`` (harness/teachers/base.py); the run's teacher models wrap it as they wrap the
oracle. A plugin's distribution and version (or its ``module:factory``) is part of a run's cell key.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from agents.plugins import EntryPoints, import_named, lookup
from harness.teachers.kinds import HUMAN_KIND, TEACHER_KINDS

if TYPE_CHECKING:
    import gymnasium as gym
    import numpy as np

    from harness.teachers.base import Teacher
    from harness.teachers.config import TeacherConfig

#: The entry-point group of plugin teachers.
ENTRY_POINT_GROUP = "ppmp.teachers"
#: What makes a teacher: (resolved config, env id, action space, the teacher's random stream) -> Teacher.
TeacherFactory = Callable[["TeacherConfig", str, "gym.spaces.Box", "np.random.Generator"], "Teacher"]


@dataclass(frozen=True)
class TeacherEntry:
    """A registered teacher kind: its factory, one line on what it is, and where it comes from."""

    factory: TeacherFactory
    summary: str
    source: str
    """The distribution of its entry point (``name==version``) or the ``module:factory`` it was named by, or the
    module:qualname of a factory registered from code: part of a run's resolved settings (and cell key)."""


#: Registered teacher kinds (the built-in ones are made by harness/teachers/factory.py and are not here).
TEACHERS: dict[str, TeacherEntry] = {}


class UnknownTeacherError(ValueError):
    pass


def register_teacher(name: str, factory: TeacherFactory, summary: str = "", source: str = "") -> TeacherEntry:
    """Make ``factory`` the teacher kind ``name``.

    Registering the same factory under a name again is a no-op (a module imported twice); a built-in kind, another
    factory under a taken name, a name with spaces and a factory that is not callable are ValueErrors (one line).
    """
    if not isinstance(name, str) or not name or any(c.isspace() for c in name):
        raise ValueError(f"teacher name must be a non-empty string without spaces, got {name!r}")
    if name in (*TEACHER_KINDS, HUMAN_KIND):
        raise ValueError(f"teacher {name!r} is built in; choose another name")
    if not callable(factory):
        raise ValueError(f"teacher {name!r}: expected a factory (config, env_id, action_space, rng) -> Teacher, "
                         f"got {factory!r}")
    doc = (getattr(factory, "__doc__", None) or "").strip()
    entry = TeacherEntry(factory, summary or (doc.splitlines()[0] if doc else ""),
                         source or f"{getattr(factory, '__module__', '?')}:{getattr(factory, '__qualname__', name)}")
    old = TEACHERS.get(name)
    if old is not None and old.factory is not factory:
        raise ValueError(f"teacher {name!r} is already registered ({old.source}); choose another name")
    TEACHERS.setdefault(name, entry)
    return TEACHERS[name]


#: The teachers of every installed distribution's ``ppmp.teachers`` entry points, registered on first need.
PLUGINS = EntryPoints(ENTRY_POINT_GROUP, "teacher",
                      lambda name, factory, dist: register_teacher(name, factory, source=dist))
load_plugins = PLUGINS.load


def _from_module(name: str) -> TeacherEntry:
    """``module:factory``: the module imported, the factory registered under that name."""
    module, attr = import_named(name, "teacher", "module:factory", UnknownTeacherError)
    if name in TEACHERS:  # the module registered it under this very name
        return TEACHERS[name]
    factory: Any = getattr(module, attr, None)
    if not callable(factory):
        raise UnknownTeacherError(f"teacher {name!r}: {module.__name__} has no factory {attr!r}")
    return register_teacher(name, factory, source=name)


def teacher_names() -> list[str]:
    """Every teacher kind a run may name: the built-in ones, then the registered and plugin ones."""
    load_plugins()
    return [*TEACHER_KINDS, *TEACHERS]


def get_teacher(name: str) -> TeacherEntry:
    """The registered (or plugin, or ``module:factory``) teacher ``name``; UnknownTeacherError (one line) if none."""
    return lookup(name, TEACHERS, _from_module, PLUGINS, lambda: (
        f"unknown teacher {name!r}; expected one of: {', '.join([*TEACHER_KINDS, *TEACHERS, HUMAN_KIND])} "
        "(or module:factory, or a plugin's entry point)"), UnknownTeacherError)


def teacher_source(kind: str) -> str | None:
    """Where a non-built-in teacher kind comes from (for the cell key), or None for the built-in ones."""
    if kind in (*TEACHER_KINDS, HUMAN_KIND):
        return None
    return get_teacher(kind).source
