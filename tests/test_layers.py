"""The layout's import rules (ARCHITECTURE.md, "Map of the modules"), read from the code with ast.

Floors, bottom up: agents/ < harness/ < reports/ < studies/ < ppmp/ (the CLI and the public API). A module
imports its own floor and the floors below, never one above, and no set of modules imports itself round in
a circle, imports inside functions included (they hide circles from a plain import at startup); an import
under ``if TYPE_CHECKING:`` never runs, so it counts for the floors but not for circles. As import-linter
counts them, ``from pkg import mod`` is an arrow to ``pkg.mod``, and a module's own packages
are not arrows (importing ``agents.base`` runs ``agents/__init__.py`` first, whoever asks).

harness/ has floors of its own (``HARNESS_FLOORS``), by the same rule: the core's base, the synthetic
teachers, the run core, then the grid engine and human teaching side by side, the study, the tools.

An import inside a function says why in a comment (startup time, measured, an optional dependency, a
test that patches the name): on its line, on the first line of its block of consecutive import lines, or
on the line just above that block. Otherwise it belongs with the module's imports at the top.
"""

from __future__ import annotations

import ast
from collections.abc import Iterable
from pathlib import Path

from tests.conftest import ROOT

FLOORS = ("agents", "harness", "reports", "studies", "ppmp")

#: The floors inside harness/, bottom up (ARCHITECTURE.md, "Map of the modules"); a module of harness/ is on the
#: floor of the longest name here that it is or lies under, and a new one must be placed.
HARNESS_FLOORS: tuple[tuple[str, ...], ...] = (
    # the core's base: settings' words, store names, envs, checkpoints, the store itself
    ("harness.fields", "harness.names", "harness.envs", "harness.authors_lander", "harness.checkpoint",
     "harness.presets", "harness.yaml12", "harness.setpath", "harness.threads", "harness.provenance",
     "harness.rates", "harness.tracking"),
    ("harness.teachers",),  # the synthetic teachers
    ("harness.config", "harness.schema", "harness.loop"),  # the run core: resolve a run, read files, run it
    ("harness.grid", "harness.human"),  # the grid engine and human teaching, side by side
    ("harness.study",),  # the Optuna study, on the grid's engine
    ("harness.tools",),  # the CLI's tools: ui, dashboard, play, video, bench, conformance
)


def modules() -> dict[str, Path]:
    """Dotted module name -> its file, for every first-party module."""
    found = {}
    for floor in FLOORS:
        for path in sorted((ROOT / floor).rglob("*.py")):
            parts = list(path.relative_to(ROOT).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts.pop()
            found[".".join(parts)] = path
    return found


def _target(name: str, known: dict[str, Path]) -> str | None:
    """The first-party module an imported dotted name lives in (its longest known prefix)."""
    parts = name.split(".")
    for i in range(len(parts), 0, -1):
        if ".".join(parts[:i]) in known:
            return ".".join(parts[:i])
    return None


def _type_only(tree: ast.Module) -> set[int]:
    """The ids of the nodes inside ``if TYPE_CHECKING:`` blocks."""
    return {id(inner) for node in ast.walk(tree) if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(
        node.test) for stmt in node.body for inner in ast.walk(stmt)}


def arrows(known: dict[str, Path], type_only: bool = True) -> dict[str, set[str]]:
    """Module -> the first-party modules it imports anywhere in its file (functions too; the imports under
    TYPE_CHECKING only with ``type_only``)."""
    graph: dict[str, set[str]] = {}
    for name, path in known.items():
        package = name if path.name == "__init__.py" else name.rpartition(".")[0]
        out: set[str] = set()
        tree = ast.parse(path.read_text(), str(path))
        skip = set() if type_only else _type_only(tree)
        for node in ast.walk(tree):
            if id(node) in skip:
                continue
            if isinstance(node, ast.Import):
                wanted = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    up = package.split(".")[: len(package.split(".")) - node.level + 1]
                    base = ".".join([*up, *([node.module] if node.module else [])])
                # ``from pkg import mod`` names the module; ``from mod import obj`` names mod
                wanted = [f"{base}.{a.name}" if f"{base}.{a.name}" in known else base for a in node.names]
            else:
                continue
            for w in wanted:
                target = _target(w, known)
                if target and target != name and not name.startswith(target + "."):
                    out.add(target)
        graph[name] = out
    return graph


def circles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph.get(v, ())):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return found


def test_no_module_imports_a_floor_above_its_own():
    known = modules()
    graph = arrows(known)
    floor = {f: i for i, f in enumerate(FLOORS)}
    up = sorted(f"{a} -> {b}" for a, targets in graph.items() for b in targets
                if floor[b.split(".")[0]] > floor[a.split(".")[0]])
    assert not up, f"imports that run up a floor: {up}"
    assert len(known) > 100 and sum(map(len, graph.values())) > 300  # the walk saw the code


def harness_floor(name: str, floors: tuple[tuple[str, ...], ...] = HARNESS_FLOORS) -> int | None:
    """The floor of a module of harness/ (None: on none; the package ``harness`` itself is on the lowest)."""
    if name == "harness":
        return 0
    placed = [(len(prefix), i) for i, floor in enumerate(floors) for prefix in floor
              if name == prefix or name.startswith(prefix + ".")]
    return max(placed)[1] if placed else None


def harness_arrows_up(graph: dict[str, set[str]], floors: tuple[tuple[str, ...], ...] = HARNESS_FLOORS) -> list[str]:
    """``a -> b`` for each import inside harness/ that runs up a floor of ``floors``, and each module on none."""
    inside = {a: {b for b in targets if b.split(".")[0] == "harness"} for a, targets in graph.items()
              if a.split(".")[0] == "harness"}
    floor = {a: harness_floor(a, floors) for a in {*inside, *(b for targets in inside.values() for b in targets)}}
    unplaced = sorted(f"{a}: on no floor of HARNESS_FLOORS" for a in inside if floor[a] is None)
    up = sorted(f"{a} -> {b}" for a, targets in inside.items() for b in targets
                if (fa := floor[a]) is not None and (fb := floor[b]) is not None and fb > fa)
    return unplaced + up


def test_no_module_of_harness_imports_a_floor_above_its_own():
    graph = arrows(modules())
    assert not harness_arrows_up(graph), f"inside harness/: {harness_arrows_up(graph)}"
    inside = {a for a in graph if a.startswith("harness.")}
    assert {harness_floor(a) for a in inside} == set(range(len(HARNESS_FLOORS)))  # every floor holds modules


def test_the_harness_floors_catch_an_arrow_up_and_a_module_on_none():
    """The checker on a made-up graph: a teacher importing human teaching runs up; the run core importing a
    teacher runs down; a module under no listed name is reported."""
    graph = {"harness.teachers.x": {"harness.human.session", "harness.envs", "agents.base"},
             "harness.loop": {"harness.teachers.x"}, "harness.human.session": {"harness.config"},
             "harness.elsewhere": set(), "harness": set()}
    assert harness_arrows_up(graph) == ["harness.elsewhere: on no floor of HARNESS_FLOORS",
                                        "harness.teachers.x -> harness.human.session"]
    assert harness_floor("harness.grid.spec") == harness_floor("harness.human.teach") == 3
    assert harness_floor("harness.tracking") == 0 and harness_floor("harness.tools") == 5


def test_no_circles_among_the_modules():
    assert circles(arrows(modules(), type_only=False)) == []


def test_the_rules_catch_an_arrow_up_and_a_circle(tmp_path):
    """The checker itself: a made-up graph with one arrow up and one circle hidden in a function."""
    assert circles({"a.x": {"a.y"}, "a.y": {"a.z"}, "a.z": {"a.x"}, "b": {"a.x"}}) == [["a.x", "a.y", "a.z"]]
    pkg = tmp_path / "agents"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "low.py").write_text("def f():\n    from agents import high\n")
    (pkg / "high.py").write_text("from typing import TYPE_CHECKING\nfrom agents.low import f\nimport harness.loop\n"
                                 "if TYPE_CHECKING:\n    import agents.typed\n")
    (pkg / "typed.py").write_text("import agents.high\n")
    known = {"agents": pkg / "__init__.py", "agents.low": pkg / "low.py", "agents.high": pkg / "high.py",
             "agents.typed": pkg / "typed.py", "harness.loop": ROOT / "harness" / "loop.py"}
    graph = arrows(known)
    assert graph["agents.low"] == {"agents.high"}
    assert graph["agents.high"] == {"agents.low", "agents.typed", "harness.loop"}
    assert circles(graph) == [["agents.high", "agents.low", "agents.typed"]]
    assert circles(arrows(known, type_only=False)) == [["agents.high", "agents.low"]]  # the typed one never runs


def imports_without_a_reason(files: Iterable[Path], root: Path) -> list[str]:
    """``path:line`` of each import inside a function that no comment explains (the module docstring's rule)."""
    found = []
    for path in files:
        text = path.read_text()
        lines = text.splitlines()
        inner = {node.lineno for func in ast.walk(ast.parse(text, str(path)))
                 if isinstance(func, ast.FunctionDef | ast.AsyncFunctionDef)
                 for node in ast.walk(func) if isinstance(node, ast.Import | ast.ImportFrom)}
        for line in sorted(inner):
            first = line - 1  # the block's first line, 0-based
            while first > 0 and lines[first - 1].strip().startswith(("import ", "from ")):
                first -= 1
            above = lines[first - 1].strip() if first > 0 else ""
            if "#" not in lines[line - 1] and "#" not in lines[first] and not above.startswith("#"):
                found.append(f"{path.relative_to(root)}:{line}")
    return found


def test_every_import_inside_a_function_says_why():
    bare = imports_without_a_reason(modules().values(), ROOT)
    assert not bare, (f"{len(bare)} imports inside functions without a comment saying why (or move them to the "
                      f"top): {', '.join(bare[:10])}")


def test_the_rule_finds_a_bare_inner_import_and_not_a_commented_one(tmp_path):
    code = tmp_path / "mod.py"
    code.write_text("import os\n\n\ndef bare():\n    import json\n\n\n"
                    "def on_its_line():\n    import torch  # startup time\n\n\n"
                    "def on_the_block():\n    # optional: the ray extra\n    import ray\n    from ray import util\n\n\n"
                    "def nested():\n    def inner():\n        from harness import grid\n")
    assert imports_without_a_reason([code], tmp_path) == ["mod.py:5", "mod.py:20"]
