"""One YAML reader for grid files and ``--set`` values: PyYAML with YAML 1.2 floats and booleans.

PyYAML follows YAML 1.1, where ``1e-4`` (no dot) is a string; YAML 1.2 and
every user reads it as a number. YAML 1.1 also reads on/off/yes/no as
booleans, which would turn the lapses model's keys ``on`` and ``off`` into
True and False; in YAML 1.2 only true and false are booleans.
"""

from __future__ import annotations

import re
from typing import Any

import yaml


class Loader(yaml.SafeLoader):
    """A SafeLoader whose floats and booleans follow YAML 1.2."""


Loader.yaml_implicit_resolvers = {
    first: [(tag, rx) for tag, rx in resolvers if tag != "tag:yaml.org,2002:bool"]
    for first, resolvers in yaml.SafeLoader.yaml_implicit_resolvers.items()}
Loader.add_implicit_resolver("tag:yaml.org,2002:bool", re.compile(r"^(?:true|True|TRUE|false|False|FALSE)$"),
                             list("tTfF"))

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
    return yaml.load(text, Loader=Loader)
