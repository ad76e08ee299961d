"""``--set key.path=value``: edit loaded YAML data at a dotted key path, the value read as YAML 1.2.

The key paths are those of the file (``seeds``, ``episodes.Pendulum-v1``,
``overrides.ppmp.n_q``). A key that itself holds dots (``my.module:MyEnv-v0``)
is matched as a whole when the data already has it, or can be quoted:
``overrides."my.module:MyEnv-v0".n_p=100``. Missing mappings on the way are
created; the edited data is validated afterwards as if it had been the file.
"""

from __future__ import annotations

import copy
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import yaml

from harness import yaml12


class SetError(ValueError):
    """A ``--set`` item that cannot be applied: one line naming the item and what was expected."""


@dataclass(frozen=True)
class Assignment:
    """One parsed ``--set`` item."""

    item: str
    """The item as given, for messages."""
    key: str
    """The key path, unsplit (it is split against the data, see ``apply_sets``)."""
    value: Any
    """The value, parsed as YAML 1.2."""


def parse_set(item: str, option: str = "--set", form: str = "KEY.PATH=VALUE (e.g. seeds=[0,1,2])") -> Assignment:
    """``"a.b=[1, 2]"`` -> Assignment(key="a.b", value=[1, 2]); a SetError for anything else.

    The one reader of ``KEY=VALUE`` items: grid and study ``--set`` and ``ppmp run``'s pairs flags
    (``--set``, ``--teacher-model``); ``option`` and ``form`` name the flag in the message.
    """
    key, sep, text = item.partition("=")
    key = key.strip()
    if not sep or not key:
        raise SetError(f"{option} expects {form}, got {item!r}")
    try:
        value = yaml12.load(text)
    except yaml.YAMLError:
        raise SetError(f"{option} {key}: {text!r} is not a YAML value") from None
    return Assignment(item, key, value)


def _next_segment(node: Mapping[str, Any], rest: str, item: str) -> tuple[str, str]:
    """The first key of ``rest`` and what follows it: quoted, the longest key of ``node`` it starts
    with, or up to the next dot."""
    if rest.startswith('"'):
        end = rest.find('"', 1)
        if end < 0:
            raise SetError(f"--set {item}: unclosed quote in the key path")
        segment, after = rest[1:end], rest[end + 1:]
        if after and not after.startswith("."):
            raise SetError(f"--set {item}: expected a dot after the quoted key {segment!r}")
        return segment, after[1:]
    known = [k for k in node if isinstance(k, str) and (rest == k or rest.startswith(k + "."))]
    segment = max(known, key=len) if known else rest.split(".", 1)[0]
    return segment, rest[len(segment) + 1:]


def apply_sets(data: Mapping[str, Any], sets: Sequence[Assignment],
               as_mapping: Mapping[str, Callable[[Any, Mapping[str, Any]], dict]] | None = None) -> dict[str, Any]:
    """A copy of ``data`` with every assignment applied in order (later ones win).

    ``as_mapping[key](value, data)`` turns a top-level scalar into the mapping it
    stands for, so a path can go below it (a grid's ``episodes: 30`` is 30 for every env).
    """
    out = copy.deepcopy(dict(data))
    expand = as_mapping or {}
    for a in sets:
        node: dict[str, Any] = out
        rest, done = a.key, []
        while True:
            segment, rest = _next_segment(node, rest, a.item)
            if not segment:
                raise SetError(f"--set {a.item}: empty key in the path {a.key!r}")
            done.append(segment)
            if not rest:
                node[segment] = a.value
                break
            child = node.get(segment)
            if child is None:
                child = node[segment] = {}
            elif not isinstance(child, dict) and len(done) == 1 and segment in expand:
                child = node[segment] = expand[segment](child, out)
            if not isinstance(child, dict):
                where = ".".join(done)
                raise SetError(f"--set {a.item}: {where} is {child!r}, not a mapping; expected a path into "
                               f"mappings (or set {where}=... as a whole)")
            node = child
    return out
