"""What a config dataclass field says about itself: its docstring and its range.

``RunConfig`` and ``TeacherConfig`` hold each setting once. The readers made
from them (flags in ppmp/cli/flags.py, file models in harness/schema.py)
take a field's help from its attribute docstring (``field_docs``) and its
bounds from ``metadata["range"]`` (a ``Range``), and the dataclass checks
the same range (``out_of_range``), so a value is refused with the same
words whether it came from a flag, a grid file, a study file or Python.
"""

from __future__ import annotations

import ast
import dataclasses
import difflib
import inspect
import textwrap
from dataclasses import dataclass
from functools import cache
from itertools import pairwise
from typing import Any


def did_you_mean(word: str, choices, cutoff: float = 0.6) -> str:
    """``" (did you mean X?)"`` for the closest of ``choices`` to a mistyped ``word`` (difflib), else ``""``;
    ``cutoff``: how alike they must be (difflib's ratio, 0-1), higher where the choices are many."""
    close = difflib.get_close_matches(word, list(choices), n=1, cutoff=cutoff)
    return f" (did you mean {close[0]}?)" if close else ""


@dataclass(frozen=True)
class Range:
    """The values a numeric field takes (``field(metadata={"range": Range(...)})``); None always passes."""

    low: float
    """The smallest value."""
    high: float | None = None
    """The largest value (None: no upper bound)."""
    low_open: bool = False
    """``low`` itself is outside (``> low``, not ``>= low``)."""
    integer: bool = False
    """Only integers (not bools, not floats)."""

    @property
    def expected(self) -> str:
        """The words of an error message: ``expected <this>, got ...``."""
        if self.integer:
            if self.low_open and self.low == 0 or (not self.low_open and self.low == 1):
                base = "a positive integer"
            else:
                base = f"an integer {'>' if self.low_open else '>='} {self.low:g}"
            return base if self.high is None else f"{base} <= {self.high:g}"
        if self.high is not None:
            return f"a number in {'(' if self.low_open else '['}{self.low:g}, {self.high:g}]"
        return f"a number {'>' if self.low_open else '>='} {self.low:g}"

    def holds(self, value: Any) -> bool:
        """Whether ``value`` is of the range's kind and inside it."""
        if isinstance(value, bool) or not isinstance(value, int if self.integer else (int, float)):
            return False
        above = value > self.low if self.low_open else value >= self.low
        return above and (self.high is None or value <= self.high)


def range_of(f: dataclasses.Field) -> Range | None:
    """The field's declared range, if any."""
    return f.metadata.get("range")


def field_range(cls: type, name: str) -> Range:
    """The declared range of the dataclass field ``cls.name`` (which must declare one)."""
    bounds = range_of(next(f for f in dataclasses.fields(cls) if f.name == name))
    if bounds is None:
        raise TypeError(f"{cls.__name__}.{name} declares no range")
    return bounds


def out_of_range(config: Any) -> tuple[str, str] | None:
    """The first field of a dataclass instance whose value is outside its ``Range``, as (name, message);
    None when every value is inside (or None)."""
    for f in dataclasses.fields(config):
        bounds = range_of(f)
        value = getattr(config, f.name)
        if bounds is not None and value is not None and not bounds.holds(value):
            return f.name, f"expected {bounds.expected}, got {value!r}"
    return None


def field_docs(cls: type) -> dict[str, str]:
    """The attribute docstrings of a dataclass and its dataclass bases (the string literal under each
    field, its first paragraph on one line), by field name; a subclass's docstring wins."""
    docs: dict[str, str] = {}
    for klass in reversed(cls.__mro__):
        if dataclasses.is_dataclass(klass):
            docs.update(_field_docs(klass))
    return docs


@cache
def _field_docs(cls: type) -> tuple[tuple[str, str], ...]:
    try:
        tree = ast.parse(textwrap.dedent(inspect.getsource(cls)))
    except (OSError, TypeError):  # no source (defined in an interactive session)
        return ()
    body = next(node for node in tree.body if isinstance(node, ast.ClassDef)).body
    docs = []
    for node, nxt in pairwise(body):
        if isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name) and \
                isinstance(nxt, ast.Expr) and isinstance(nxt.value, ast.Constant) and isinstance(nxt.value.value, str):
            first = inspect.cleandoc(nxt.value.value).split("\n\n")[0]
            docs.append((node.target.id, " ".join(first.replace("``", "").split())))
    return tuple(docs)
