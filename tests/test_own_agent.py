"""docs/own-agent.md opens with a complete agent: saved as the page says, ``ppmp check-agent`` passes it, as a
user would run it (a module on the Python path, named ``module:Class``)."""

from __future__ import annotations

import os
import re

from tests.conftest import ROOT, run_cli

PAGE = ROOT / "docs" / "own-agent.md"
MARKER = "<!-- own-agent: tests/test_own_agent.py"


def first_agent_block(text: str) -> str:
    """The ```python block right under the page's marker comment."""
    after = text[text.index(MARKER):]
    block = re.search(r"```python\n(.*?)\n```", after, re.S)
    assert block is not None and after.index("```python") < after.index("\n\n"), "no python block under the marker"
    return block.group(1) + "\n"


def test_the_pages_first_agent_passes_every_conformance_check_as_written(tmp_path):
    code = first_agent_block(PAGE.read_text())
    assert 25 <= len([ln for ln in code.splitlines() if ln.strip()]) <= 45  # a page's worth, not a package
    (tmp_path / "my_agent.py").write_text(code)
    command = re.search(r"^PYTHONPATH=\. ppmp (check-agent \S+)", PAGE.read_text(), re.M)
    assert command is not None and command.group(1) == "check-agent my_agent:Nudge"
    proc = run_cli(*command.group(1).split(), cwd=tmp_path, timeout=300,
                   env={"PYTHONPATH": os.pathsep.join([str(tmp_path), os.environ.get("PYTHONPATH", "")])})
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert proc.stdout.count("\nok ") + proc.stdout.startswith("ok ") == 8 and "FAIL" not in proc.stdout
    assert "my_agent:Nudge: 8 of 8 checks pass" in proc.stderr
