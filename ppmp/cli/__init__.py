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
from importlib import metadata

from ppmp.cli.commands import COMMANDS
from ppmp.cli.common import CliError, OneLineParser


def distribution_version() -> str:
    """The installed distribution's version (importlib.metadata: no heavy import)."""
    try:
        return metadata.version("ppmp-harness")
    except metadata.PackageNotFoundError:
        return "unknown (not installed)"


def chosen_command(argv: Sequence[str]) -> str | None:
    """The subcommand ``argv`` names (its first word that is one), or None."""
    return next((a for a in argv if a in COMMANDS), None)


def build_parser(command: str | None = None, every: bool = False) -> argparse.ArgumentParser:
    """``ppmp``'s parser. Only ``command``'s module is imported and registered (all of them with
    ``every``); the others are listed by name and help line (ppmp/cli/commands.py: startup time)."""
    parser = OneLineParser(prog="ppmp", description="Benchmark harness for deep RL with corrective "
                           "feedback (PPMP, PMP, DDPG, D-COACH).")
    parser.add_argument("-v", "--verbose", action="store_true", help="debug logging")
    parser.add_argument("--version", action="version", version=f"ppmp {distribution_version()}",
                        help="the installed ppmp-harness version, as provenance.json records it")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=OneLineParser)
    sub.required = True
    for name, cmd in COMMANDS.items():
        if every or name == command:
            importlib.import_module(cmd.module).register(sub)
        else:
            sub.add_parser(name, help=cmd.help)
    return parser


def _unrecognized(args: argparse.Namespace, extras: list[str], argv: Sequence[str]) -> int:
    """Arguments no parser took, reported by the subcommand they were given to (not by ``ppmp``)."""
    words = list(argv)
    hint = ""
    for i, word in enumerate(words[:-1]):  # "--set KEY VALUE": the VALUE is the stray argument
        if word in ("--set", "--teacher-model") and "=" not in words[i + 1] and words[i + 2:i + 3] == extras[:1]:
            hint = f"; {word} takes KEY=VALUE as one argument: {word} {words[i + 1]}={extras[0]}"
            break
    print(f"ppmp {args.command}: error: unrecognized arguments: {' '.join(extras)}{hint} "
          f"(see ppmp {args.command} --help)", file=sys.stderr)
    return 2


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser(chosen_command(argv))
    args, extras = parser.parse_known_args(argv)
    if extras:
        return _unrecognized(args, extras, argv)
    logging.basicConfig(level=logging.DEBUG if args.verbose else logging.WARNING,
                        format="%(levelname)s %(name)s: %(message)s")
    try:
        return int(args.handler(args) or 0)
    except CliError as exc:
        print(f"ppmp {args.command}: error: {exc}", file=sys.stderr)
        return exc.status
    except (ValueError, RuntimeError, FileNotFoundError, PermissionError) as exc:
        lines = str(exc).splitlines() or [type(exc).__name__]
        if args.verbose:  # every problem the message holds (a grid file's), one a line; bad input, not a bug
            from harness.schema import LISTED_WITH_V  # startup time: only on an error, and only with -v

            lines[0] = lines[0].replace(LISTED_WITH_V, "")
        print(f"ppmp {args.command}: error: {lines[0]}", file=sys.stderr)
        if args.verbose and lines[1:]:
            print("\n".join(lines[1:]), file=sys.stderr)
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
