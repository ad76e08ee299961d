"""The ``ppmp`` command line. Each subcommand is a module with ``register(subparsers)``.

Errors that a user can fix are one line on stderr and exit status 2, never a
traceback: every subcommand raises ``CliError`` (or a ValueError subclass
from the library) and ``main`` turns it into that line.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import sys
from collections.abc import Sequence

from harness.cli.common import CliError, OneLineParser

#: Subcommand modules, in the order ``ppmp --help`` lists them.
COMMANDS = [
    "harness.cli.run",
    "harness.cli.agents",
    "harness.cli.grid",
    "harness.cli.ui",
    "harness.cli.play",
    "harness.cli.bench",
    "harness.cli.teach",
    "harness.cli.study",
    "harness.cli.report",
]


def build_parser() -> argparse.ArgumentParser:
    parser = OneLineParser(prog="ppmp", description="Benchmark harness for deep RL with corrective "
                           "feedback (PPMP, PMP, DDPG, D-COACH).")
    parser.add_argument("-v", "--verbose", action="store_true", help="debug logging")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=OneLineParser)
    sub.required = True
    for name in COMMANDS:
        importlib.import_module(name).register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.DEBUG if args.verbose else logging.WARNING,
                        format="%(levelname)s %(name)s: %(message)s")
    try:
        return int(args.handler(args) or 0)
    except CliError as exc:
        print(f"ppmp {args.command}: error: {exc}", file=sys.stderr)
        return exc.status
    except (ValueError, RuntimeError, FileNotFoundError, PermissionError) as exc:
        if args.verbose:
            raise
        first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        print(f"ppmp {args.command}: error: {first}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"ppmp {args.command}: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:  # a bug, not bad input: still one line, details with -v
        if args.verbose:
            raise
        first = str(exc).splitlines()[0] if str(exc) else ""
        print(f"ppmp {args.command}: internal error: {type(exc).__name__}: {first} (rerun with -v for the traceback)",
              file=sys.stderr)
        return 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
