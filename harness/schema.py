"""File models and their errors: one YAML reader, one ``--set``, one one-line message for every file.

Grid files (harness/grid/spec.py) and study files (harness/study/config.py) are
pydantic models built on ``Strict``. ``load_file`` reads a file as YAML 1.2
(harness/yaml12.py), applies ``--set KEY.PATH=VALUE`` items at the file's key
paths (harness/setpath.py), validates the result against a model and raises a
ConfigError in one line: ``FILE: key.path: what was wrong, what was expected``.
``describe`` turns any pydantic ValidationError into the ``key.path: ...`` part.
"""

from __future__ import annotations

import copy
import dataclasses
import difflib
import types
import typing
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any, ClassVar, Generic, Literal, TypeVar

import yaml
from pydantic import AfterValidator, BaseModel, ConfigDict, Field, ValidationError, create_model

from harness import yaml12
from harness.config import ConfigError, RunConfig, file_settings
from harness.fields import Range, field_docs, field_range, range_of
from harness.setpath import Assignment, SetError, apply_sets, parse_set
from harness.teachers.config import TeacherConfig
from harness.teachers.errors import ERROR_MODELS
from harness.teachers.kinds import HUMAN_KIND, TEACHER_KINDS


class Strict(BaseModel):
    """The base of every file model: unknown keys are errors, values keep the type YAML gave them."""

    # strict: YAML gives native types, so "3" for an integer or true for a number is a mistake.
    model_config = ConfigDict(extra="forbid", strict=True, frozen=True)

    #: What ``describe`` says a missing required field expects (default: "the key NAME of MODEL").
    missing_hint: ClassVar[dict[str, str]] = {}


M = TypeVar("M", bound=BaseModel)


# -- shared field types ----------------------------------------------------------------------------


def _number(value: Any) -> Any:
    # An int stays an int: whether the field is an integer is the caller's check (coerce_field).
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ValueError("a number")
    return value


def ranged(bounds: Range, as_given: bool = False) -> Any:
    """The annotation of a number in ``bounds``, refused in the dataclass's words (``expected an integer
    >= 0, got 1.5``): a float field reads an int as a float unless ``as_given`` (the number keeps the type
    the YAML gave it)."""
    def check(value: Any) -> Any:
        if not bounds.holds(value):
            raise ValueError(bounds.expected)
        return value if bounds.integer or as_given else float(value)
    return Annotated[Any, AfterValidator(check)]


#: An error rate: TeacherConfig.error_rate's range, [0, 1].
Probability = ranged(field_range(TeacherConfig, "error_rate"))
#: A master seed: RunConfig.seed's range, an integer >= 0.
Seed = ranged(field_range(RunConfig, "seed"))
#: An int or a float, kept as given.
Number = Annotated[Any, AfterValidator(_number)]


# -- models made from config dataclasses ----------------------------------------------------------


def model_of(cls: type, name: str, doc: str, *, base: type[M], names: Iterable[str] | None = None,
             defaults: Mapping[str, Any] | None = None, types: Mapping[str, Any] | None = None,
             optional: bool = False, numbers_as_given: bool = False) -> type[M]:
    """A file model whose keys are fields of the dataclass ``cls``: one setting, written once.

    Each key has the field's type (``types`` replaces one, e.g. with a Literal of the values a file
    may give), its ``metadata["range"]`` (the same words as the dataclass's own check), its default
    (``defaults`` replaces one: a study trains without evaluations) and its docstring as description.
    ``names``: those fields only, in ``cls``'s order. ``optional``: every key defaults to None, and
    what a file leaves unset is read from ``model_fields_set`` (a per-env block over the grid's top).
    ``numbers_as_given``: a ranged float field keeps an int as an int (``end: 97`` hashes as 97, as the
    cell keys of grids stored before this model existed do).
    """
    keep = None if names is None else set(names)
    hints = typing.get_type_hints(cls)
    docs = field_docs(cls)
    spec: dict[str, Any] = {}
    for f in dataclasses.fields(cls):
        if keep is not None and f.name not in keep:
            continue
        ann = (types or {}).get(f.name, hints[f.name])
        bounds = range_of(f)
        if bounds is not None:
            checked = ranged(bounds, numbers_as_given)
            ann = checked | None if type(None) in typing.get_args(ann) else checked
        info: dict[str, Any] = {"description": docs.get(f.name)}
        if optional:
            ann, info["default"] = ann | None, None
        elif f.name in (defaults or {}):
            info["default"] = (defaults or {})[f.name]
        elif f.default_factory is not dataclasses.MISSING:
            info["default_factory"] = f.default_factory
        elif f.default is not dataclasses.MISSING:
            info["default"] = f.default
        spec[f.name] = (ann, Field(**info))
    return create_model(name, __base__=base, __doc__=doc, __module__=base.__module__, **spec)


def settings_model(name: str, doc: str, *, base: type[M], defaults: Mapping[str, Any] | None = None,
                   optional: bool = False) -> type[M]:
    """``model_of`` RunConfig's file settings (harness/config.py ``file_settings``) over ``base``'s keys."""
    return model_of(RunConfig, name, doc, base=base, names=[f.name for f in file_settings()],
                    defaults=defaults, optional=optional)


def settings_of(model: BaseModel, only_set: bool = False) -> dict[str, Any]:
    """The run settings a ``settings_model`` holds, as RunConfig's keyword arguments (copies);
    ``only_set``: those the file gave."""
    return {f.name: copy.deepcopy(getattr(model, f.name)) for f in file_settings()
            if not only_set or f.name in model.model_fields_set}


def settings_problem(settings: Mapping[str, Any], envs: Iterable[str]) -> tuple[str, str] | None:
    """The first run setting that names something unknown, as (key, message): a ``preset`` that does not
    exist, or ``env_kwargs`` one of ``envs`` cannot be made with. The other settings are checked when
    each run resolves; None when nothing is wrong."""
    from harness.envs import check_env_id  # startup time: gymnasium (tests/test_first_hour.py)
    from harness.presets import get_preset

    if settings.get("preset") is not None:
        try:
            get_preset(settings["preset"])
        except ValueError as exc:
            return "preset", str(exc)
    for env_id in envs if settings.get("env_kwargs") else ():
        try:
            check_env_id(env_id, settings["env_kwargs"])
        except ValueError as exc:
            return "env_kwargs", str(exc)
    return None


class _TeacherSpec(Strict):
    """A synthetic teacher as a file gives it (TeacherConfig's fields; unset ones keep its defaults)."""

    def to_config(self) -> TeacherConfig:
        """The TeacherConfig: the fields the file set, the dataclass defaults for the rest."""
        return TeacherConfig(**self.model_dump(exclude_unset=True))


#: The values a file may give the teacher's kind (not human: a person teaches through ppmp teach) and
#: error model.
def _file_teacher_kind(value: Any) -> Any:
    # Any name but human: a registered or plugin teacher, or module:factory, is checked when a cell resolves
    # (after the grid's imports:, which may register it).
    if not isinstance(value, str) or not value or value == HUMAN_KIND:
        raise ValueError(f"{', '.join(map(repr, TEACHER_KINDS))}, a registered teacher or module:factory "
                         "(a person teaches with ppmp teach)")
    return value


TEACHER_KEYS: dict[str, Any] = {"kind": Annotated[Any, AfterValidator(_file_teacher_kind)],
                                "error_model": Literal[tuple(ERROR_MODELS)]}

if TYPE_CHECKING:  # the keys are made at run time; code reads them generically or through to_config
    TeacherSpec = _TeacherSpec
else:
    TeacherSpec = model_of(TeacherConfig, "TeacherSpec", _TeacherSpec.__doc__, base=_TeacherSpec,
                           types=TEACHER_KEYS)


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


def _first_cause(errors: list[Any]) -> list[Any]:
    """The errors with the likely cause first: an unknown key that is a near miss of a missing one at the
    same place (``error_rate:`` for ``error_rates``) explains that key's "missing"."""
    missing = {(tuple(e["loc"][:-1]), str(e["loc"][-1])) for e in errors if e["type"] == "missing"}

    def near_miss(e: Any) -> bool:
        loc = tuple(e["loc"])
        keys = [k for parent, k in missing if parent == loc[:-1]]
        return e["type"] == "extra_forbidden" and bool(difflib.get_close_matches(str(loc[-1]), keys, n=1))

    return sorted(errors, key=lambda e: not near_miss(e))


#: What the first line of a file's errors says of the others; ``ppmp -v`` lists them below it instead.
LISTED_WITH_V = "; ppmp -v lists them"


def describe(exc: ValidationError, root: type[BaseModel]) -> str:
    """The first pydantic error as ``key.path: what was wrong; what was expected`` (``root``: the file's model),
    with how many more there are, then each of the others on a line of its own (``ppmp -v`` prints them; without
    it, the first line alone)."""
    errors = _first_cause(exc.errors())
    lines = [_describe_one(e, root) for e in errors]
    if len(lines) == 1:
        return lines[0]
    more = f" (and {len(lines) - 1} more problem{'s' if len(lines) > 2 else ''}{LISTED_WITH_V})"
    return "\n".join([lines[0] + more, *(f"  - {line}" for line in lines[1:])])


def _describe_one(err: Any, root: type[BaseModel]) -> str:
    loc = tuple(err["loc"])
    path = format_path(loc)
    kind, value = err["type"], err.get("input")
    if kind == "extra_forbidden":
        model = model_at(loc[:-1], root)
        allowed = list(model.model_fields) if model else []
        close = difflib.get_close_matches(str(loc[-1]), allowed, n=1)
        if close:
            return f"{path}: unknown key; did you mean {close[0]}?"
        return f"{path}: unknown key; expected one of: {', '.join(allowed) or 'see the docs'}"
    if kind == "missing":
        model = model_at(loc[:-1], root) or root
        return f"{path}: missing; expected {field_doc(model, str(loc[-1]))}"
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
    return f"{path}: expected {expected}, got {value!r}"


def field_doc(model: type[BaseModel], name: str) -> str:
    """What a missing field expects: the model's ``missing_hint``, or its name."""
    hints = getattr(model, "missing_hint", {})
    return hints.get(name, f"the key {name!r} of {model.__name__}")
