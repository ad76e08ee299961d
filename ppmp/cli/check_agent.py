"""``ppmp check-agent NAME``: does an agent do what a fair comparison needs (harness/tools/conformance.py)?"""

from __future__ import annotations

import argparse
import sys

from ppmp.cli.commands import COMMANDS
from ppmp.cli.common import CliError, one_torch_thread


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("check-agent", help=COMMANDS["check-agent"].help,
                       description="Run the conformance checks (harness/tools/conformance.py) on an agent: a "
                                   "registered name, a plugin's, or module:Class. One line per check; exit 0 "
                                   "when all pass, 1 when one fails, 2 on bad input.")
    p.add_argument("agent", metavar="NAME", help="the agent: a registered name or module:Class")
    p.add_argument("--only", action="append", default=[], metavar="CHECK",
                   help="run only this check (repeatable)")
    p.set_defaults(handler=handle)


def handle(args: argparse.Namespace) -> int:
    from agents.registry import UnknownAgentError  # startup time: torch (ppmp/cli/commands.py)
    from harness.tools.conformance import CHECKS, run_checks

    names = [c.name for c in CHECKS]
    unknown = [o for o in args.only if o not in names]
    if unknown:
        raise CliError(f"--only {unknown[0]}: no such check; expected one of: {', '.join(names)}")
    one_torch_thread()
    try:
        results = run_checks(args.agent, tuple(args.only))
    except UnknownAgentError as exc:
        raise CliError(str(exc)) from None
    for check, problem in results:
        print(f"ok    {check.name:<12} {check.asks}" if problem is None else f"FAIL  {check.name:<12} {problem}")
    failed = sum(problem is not None for _, problem in results)
    print(f"{args.agent}: {len(results) - failed} of {len(results)} checks pass", file=sys.stderr)
    return 1 if failed else 0
