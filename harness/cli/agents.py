"""``ppmp agents``: the registered agents and their defaults."""

from __future__ import annotations

import argparse
import dataclasses


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("agents", help="list the agents and their default hyperparameters")
    p.set_defaults(handler=handle)


def handle(args: argparse.Namespace) -> int:
    from rich.console import Console
    from rich.table import Table

    from agents.registry import REGISTRY, resolve_config

    console = Console()
    for name, entry in REGISTRY.items():
        cls = entry.cls
        teacher = ("synthetic oracle, d = 12.5% of the action range" if cls.assumes_resolution else
                   "synthetic oracle, d = 0") if cls.takes_feedback else "none (learns from reward only)"
        table = Table(title=f"{name}: {entry.summary}\ndefault teacher: {teacher}", title_justify="left",
                      show_header=True)
        table.add_column("field")
        table.add_column("default")
        table.add_column("meaning")
        cfg = resolve_config(name)
        docs = _field_docs(type(cfg))
        for f in dataclasses.fields(cfg):
            table.add_row(f.name, repr(getattr(cfg, f.name)), docs.get(f.name, ""))
        console.print(table)
    return 0


def _field_docs(cls: type) -> dict[str, str]:
    """Attribute docstrings (the string right after each field) from the class sources."""
    import ast
    import inspect

    docs: dict[str, str] = {}
    for klass in reversed(cls.__mro__):
        if not dataclasses.is_dataclass(klass):
            continue
        try:
            tree = ast.parse(inspect.getsource(klass))
        except (OSError, TypeError):
            continue
        body = tree.body[0].body  # type: ignore[attr-defined]
        for node, nxt in zip(body, body[1:]):
            if isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name) and \
                    isinstance(nxt, ast.Expr) and isinstance(getattr(nxt, "value", None), ast.Constant):
                docs[node.target.id] = " ".join(str(nxt.value.value).split())
    return docs
