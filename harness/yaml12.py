"""One YAML reader for grid files and ``--set`` values: PyYAML with YAML 1.2 floats.

PyYAML follows YAML 1.1, where ``1e-4`` (no dot) is a string; YAML 1.2 and
every user reads it as a number.
"""

from __future__ import annotations

import re
from typing import Any

import yaml


class Loader(yaml.SafeLoader):
    """A SafeLoader whose floats follow YAML 1.2."""


Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"""^(?:[-+]?(?:[0-9][0-9_]*)\.[0-9_]*(?:[eE][-+]?[0-9]+)?
                  |[-+]?(?:[0-9][0-9_]*)(?:[eE][-+]?[0-9]+)
                  |\.[0-9_]+(?:[eE][-+][0-9]+)?
                  |[-+]?\.(?:inf|Inf|INF)
                  |\.(?:nan|NaN|NAN))$""", re.X),
    list("-+0123456789."))


def load(text: str) -> Any:
    """Parse ``text`` (raises yaml.YAMLError on bad YAML)."""
    return yaml.load(text, Loader=Loader)  # noqa: S506 - a SafeLoader subclass
