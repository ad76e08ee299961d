"""What agents and teachers from outside the package share: entry points of installed distributions, found once,
each failure one line, ``module:attr`` names, and the one lookup order over them (``lookup``; agents/registry.py,
harness/teachers/registry.py)."""

from __future__ import annotations

import difflib
import importlib
import logging
from collections.abc import Callable, Iterable, Mapping
from importlib import metadata
from types import ModuleType
from typing import Any, TypeVar

log = logging.getLogger(__name__)


class EntryPoints:
    """One entry-point group of installed distributions, loaded once, the first time it is asked for.

    ``register(name, loaded object, "dist==version")`` is called for each entry point; one that fails to load or
    register is one line in ``failures`` (and the log), naming its distribution, and the rest still load.
    """

    def __init__(self, group: str, kind: str, register: Callable[[str, Any, str], object]) -> None:
        self.group, self.kind, self.register = group, kind, register
        self.loaded = False
        self.failures: dict[str, str] = {}
        """Entry-point name -> why that plugin did not load."""

    def load(self) -> None:
        if self.loaded:
            return
        self.loaded = True
        for ep in metadata.entry_points(group=self.group):
            dist = f"{ep.dist.name}=={ep.dist.version}" if ep.dist is not None else "an unknown distribution"
            try:
                self.register(ep.name, ep.load(), dist)
            except Exception as exc:  # someone else's code: any failure is one line, and the others still load
                first = str(exc).splitlines()[0] if str(exc) else ""
                self.failures[ep.name] = (f"plugin {self.kind} {ep.name!r} from {dist} did not load "
                                          f"({type(exc).__name__}: {first}); fix or uninstall {dist.split('==')[0]}")
                log.warning(self.failures[ep.name])


def import_named(name: str, kind: str, expected: str, error: type[ValueError]) -> tuple[ModuleType, str]:
    """The module of a ``module:attr`` name, imported, and the attribute's name; ``error`` (one line) if the
    module does not import, whatever it raised."""
    module_name, _, attr = name.partition(":")
    try:
        return importlib.import_module(module_name), attr
    except Exception as exc:  # a user's module: one line whatever it raised
        raise error(f"{kind} {name!r}: cannot import {module_name!r} ({type(exc).__name__}: {exc}); "
                    f"expected {expected} with the module on the Python path") from None


Entry = TypeVar("Entry")


def lookup(name: str, registered: Mapping[str, Entry], from_module: Callable[[str], Entry], plugins: EntryPoints,
           unknown: Callable[[], str], error: type[ValueError]) -> Entry:
    """The registered ``name``, in the one order agents and teachers share: the names registered so far, then a
    ``module:attr`` name (``from_module`` imports and registers it), then the installed plugins' entry points.
    None of them: ``error`` with why that plugin did not load, or else ``unknown()`` (built after the plugins
    loaded, so it lists them)."""
    if name in registered:
        return registered[name]
    if isinstance(name, str) and ":" in name:
        return from_module(name)
    plugins.load()
    if name in registered:
        return registered[name]
    raise error(plugins.failures.get(name) or unknown())


def did_you_mean(word: str, choices: Iterable[str]) -> str:
    """``" (did you mean X?)"`` for the closest of ``choices`` to a mistyped ``word`` (difflib), else ``""``: the
    words of ``harness.fields.did_you_mean``, which agents/ sits below and cannot import."""
    close = difflib.get_close_matches(str(word), list(choices), n=1)
    return f" (did you mean {close[0]}?)" if close else ""
