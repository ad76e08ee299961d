"""File models and their errors: one YAML reader, one ``--set``, one one-line message for every file.

Grid files (harness/grid.py) and study files (studies/sensitivity.py) are
pydantic models built on ``Strict``. ``load_file`` reads a file as YAML 1.2
(harness/yaml12.py), applies ``--set KEY.PATH=VALUE`` items at the file's key
paths (harness/setpath.py), validates the result against a model and raises a
ConfigError in one line: ``FILE: key.path: what was wrong, what was expected``.
``describe`` turns any pydantic ValidationError into the ``key.path: ...`` part.
"""

from __future__ import annotations

import types
import typing
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any, ClassVar, Generic, Literal, TypeVar

import yaml
from pydantic import AfterValidator, BaseModel, ConfigDict, ValidationError

from harness import yaml12
from harness.config import ConfigError
from harness.setpath import Assignment, SetError, apply_sets, parse_set
from harness.teachers.factory import TeacherConfig


class Strict(BaseModel):
    """The base of every file model: unknown keys are errors, values keep the type YAML gave them."""

    # strict: YAML gives native types, so "3" for an integer or true for a number is a mistake.
    model_config = ConfigDict(extra="forbid", strict=True, frozen=True)

    #: What ``describe`` says a missing required field expects (default: "the key NAME of MODEL").
    missing_hint: ClassVar[dict[str, str]] = {}


M = TypeVar("M", bound=BaseModel)


# -- shared field types ----------------------------------------------------------------------------


def _probability(value: float) -> float:
    if not 0.0 <= value <= 1.0:
        raise ValueError("a number in [0, 1]")
    return float(value)


def _number(value: Any) -> Any:
    # An int stays an int: whether the field is an integer is the caller's check (coerce_field).
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ValueError("a number")
    return value


def _at_least(bound: float, strict: bool = False) -> Callable[[float], float]:
    def check(value: float) -> float:
        if value < bound or (strict and value == bound):
            raise ValueError(f"a number {'>' if strict else '>='} {bound:g}")
        return value
    return check


#: A float in [0, 1] (an int is read as a float).
Probability = Annotated[float, AfterValidator(_probability)]
#: An int or a float, kept as given.
Number = Annotated[Any, AfterValidator(_number)]
NonNegative = Annotated[float, AfterValidator(_at_least(0.0))]
Positive = Annotated[float, AfterValidator(_at_least(0.0, strict=True))]


class TeacherSpec(Strict):
    """A synthetic teacher as a file gives it (TeacherConfig's fields; unset ones keep its defaults)."""

    kind: Literal["oracle", "partial", "none"] = "oracle"
    """oracle (the env's expert), partial (LunarLander: can fly, cannot land) or none."""
    error_rate: Probability = 0.0
    """Probability that a feedback signal is erroneous, in [0, 1]."""
    error_model: Literal["vector", "per_dim"] = "vector"
    """vector (negate the whole h) or per_dim (flip each component)."""
    resolution: NonNegative | None = None
    """d as a fraction of the action range; default 0.125, or 0 for agents that assume no d (D-COACH)."""
    amount: Probability | None = None
    """Flat feedback probability of the schedule; default: the env's."""
    end: NonNegative | None = None
    """Episode at which feedback stops; default: the env's."""
    span: Positive | None = None
    """Episodes over which the rate anneals to 0; default: the env's."""
    zero_feedback: bool | None = None
    """Give h = 0 when every channel is within d, as the authors' oracle did (default: no feedback then)."""
    model: dict[str, Any] | None = None
    """Teacher models by name (harness/teachers/models.py), e.g. {delay: 8}; checked with the env."""

    def to_config(self) -> TeacherConfig:
        """The TeacherConfig: the fields the file set, the dataclass defaults for the rest."""
        return TeacherConfig(**self.model_dump(exclude_unset=True))


# -- reading a file --------------------------------------------------------------------------------


@dataclass(frozen=True)
class Loaded(Generic[M]):
    """A validated file."""

    path: Path
    """Where it was read from (messages start with it)."""
    text: str
    """The file's text; with ``--set`` items, the edited data as YAML under a comment naming them
    (what ran, rerunnable as it is)."""
    data: dict[str, Any]
    """The parsed (and edited) data that was validated."""
    spec: M
    """The validated model."""


def read_text(path: str | Path, what: str = "file", error: type[ConfigError] = ConfigError) -> str:
    """The text of ``path``; a one-line ``error`` if it cannot be read."""
    try:
        return Path(path).read_text()
    except FileNotFoundError:
        raise error(f"{path}: no such {what}") from None
    except OSError as exc:
        raise error(f"{path}: cannot read ({exc.strerror})") from None


def load_file(path: str | Path, model: type[M], sets: Sequence[str | Assignment] = (), *, what: str = "file",
              error: type[ConfigError] = ConfigError,
              as_mapping: Mapping[str, Callable[[Any, Mapping[str, Any]], dict]] | None = None) -> Loaded[M]:
    """Read, edit with ``--set`` items, and validate ``path`` against ``model``; one-line ``error``s."""
    path = Path(path)
    return parse_file(read_text(path, what, error), path, model, sets, error=error, as_mapping=as_mapping)


def parse_file(text: str, path: Path, model: type[M], sets: Sequence[str | Assignment] = (), *,
               error: type[ConfigError] = ConfigError,
               as_mapping: Mapping[str, Callable[[Any, Mapping[str, Any]], dict]] | None = None) -> Loaded[M]:
    """``load_file`` on text already read. ``as_mapping`` is setpath.apply_sets' (a scalar standing for a map)."""
    try:
        data = yaml12.load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" (line {mark.line + 1}, column {mark.column + 1})" if mark else ""
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        raise error(f"{path}: not valid YAML{where}: {problem}") from None
    if not isinstance(data, dict):
        got = "an empty file" if data is None else f"a {type(data).__name__}"
        expected = ", ".join(required(model)) or ", ".join(model.model_fields)
        raise error(f"{path}: expected a mapping with the keys {expected}, got {got}")
    if sets:
        try:
            assignments = [s if isinstance(s, Assignment) else parse_set(s) for s in sets]
            data = apply_sets(data, assignments, as_mapping)
        except SetError as exc:
            raise error(f"{path}: {exc}") from None
        text = f"# {path} with " + " ".join(f"--set {a.item}" for a in assignments) + "\n" \
            + yaml.safe_dump(data, sort_keys=False)
    try:
        spec = model.model_validate(data)
    except ValidationError as exc:
        raise error(f"{path}: {describe(exc, model)}") from None
    return Loaded(path, text, data, spec)


# -- messages --------------------------------------------------------------------------------------


def required(model: type[BaseModel]) -> list[str]:
    """The fields a file must give."""
    return [n for n, f in model.model_fields.items() if f.is_required()]


_EXPECTED = {
    "int_type": "an integer", "float_type": "a number", "bool_type": "true or false",
    "string_type": "a string", "list_type": "a list", "dict_type": "a mapping",
    "model_type": "a mapping", "too_short": "a non-empty list",
}


def format_path(loc: tuple[Any, ...]) -> str:
    """('overrides', 'ppmp', 'hidden', 0) -> overrides.ppmp.hidden[0]."""
    out = ""
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        else:
            out += f".{part}" if out else str(part)
    return out or "(top level)"


def _unwrap(ann: Any) -> list[Any]:
    """The types an annotation may hold: Optional, unions and Annotated taken apart."""
    origin = typing.get_origin(ann)
    if origin is Annotated:
        return _unwrap(typing.get_args(ann)[0])
    if origin in (typing.Union, types.UnionType):
        return [t for a in typing.get_args(ann) for t in _unwrap(a)]
    return [ann]


def _step(ann: Any, part: Any) -> Any:
    """The annotation one location part below ``ann`` (a model's field, a mapping's value, a list's item)."""
    for t in _unwrap(ann):
        if isinstance(t, type) and issubclass(t, BaseModel):
            if isinstance(part, str) and part in t.model_fields:
                return t.model_fields[part].annotation
            continue
        origin, args = typing.get_origin(t), typing.get_args(t)
        if origin in (dict, Mapping) and len(args) == 2 and isinstance(part, str):
            return args[1]
        if origin in (list, tuple, Sequence) and args and isinstance(part, int):
            return args[0]
    return None


def model_at(loc: tuple[Any, ...], root: type[BaseModel]) -> type[BaseModel] | None:
    """The model whose fields are the keys at ``loc`` below ``root`` (None: not a model there)."""
    ann: Any = root
    for part in loc:
        ann = _step(ann, part)
        if ann is None:
            return None
    return next((t for t in _unwrap(ann) if isinstance(t, type) and issubclass(t, BaseModel)), None)


def describe(exc: ValidationError, root: type[BaseModel]) -> str:
    """The first pydantic error as ``key.path: what was wrong; what was expected`` (``root``: the file's model)."""
    errors = exc.errors()
    err = errors[0]
    loc = tuple(err["loc"])
    path = format_path(loc)
    kind, value = err["type"], err.get("input")
    more = f" (and {len(errors) - 1} more problem{'s' if len(errors) > 2 else ''})" if len(errors) > 1 else ""
    if kind == "extra_forbidden":
        model = model_at(loc[:-1], root)
        allowed = ", ".join(model.model_fields) if model else "see the docs"
        return f"{path}: unknown key; expected one of: {allowed}{more}"
    if kind == "missing":
        model = model_at(loc[:-1], root) or root
        return f"{path}: missing; expected {field_doc(model, str(loc[-1]))}{more}"
    if kind == "value_error":
        expected = str(err["ctx"]["error"])
    elif kind == "literal_error":
        expected = err["msg"].removeprefix("Input should be ")
    elif kind in ("greater_than", "greater_than_equal"):
        bound = err["ctx"].get("gt", err["ctx"].get("ge"))
        op = ">" if kind == "greater_than" else ">="
        expected = "a positive integer" if (op, bound) == (">", 0) else f"an integer {op} {bound}"
    else:
        expected = _EXPECTED.get(kind, err["msg"])
    return f"{path}: expected {expected}, got {value!r}{more}"


def field_doc(model: type[BaseModel], name: str) -> str:
    """What a missing field expects: the model's ``missing_hint``, or its name."""
    hints = getattr(model, "missing_hint", {})
    return hints.get(name, f"the key {name!r} of {model.__name__}")
