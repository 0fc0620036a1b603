"""``valvebench``: one command whose subcommands the packages contribute.

Each package registers ``add_subparser(subparsers)`` functions in the ``valvebench.commands``
entry-point group (pyproject.toml), so this module never imports ``controller`` or
``analysis``. A subcommand sets ``func(args) -> int``. Errors become ``error: …`` lines (exit 2
for bad input, 1 for other failures) unless ``--debug`` is given.

Only the named subcommand's entry point is loaded (some pull in pandas and scipy, seconds on a
busy machine): ``valvebench bench status`` answers, or fails with its ``error:`` line, without
them. Without a subcommand, or for ``--help``, all are loaded.
"""

from __future__ import annotations

import argparse
import sys
from importlib.metadata import entry_points
from typing import Sequence

import zenoh

from .logs import setup_logging
from .zconf import zenoh_message

GROUP = "valvebench.commands"


#: the global options that take a value (to find the subcommand in argv without parsing)
VALUED = ("--log-level", "--log-format")


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The parser with every subcommand, or with ``command``'s only when an entry point of that
    name defines it."""
    parser = argparse.ArgumentParser(prog="valvebench", description=__doc__.splitlines()[0])
    parser.add_argument("--debug", action="store_true", help="show tracebacks, log at DEBUG")
    parser.add_argument("--log-level", default="INFO", help="DEBUG, INFO, WARNING, ERROR")
    parser.add_argument("--log-format", choices=["text", "json"], default="text")
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    eps = sorted(entry_points(group=GROUP), key=lambda e: e.name)
    named = [ep for ep in eps if ep.name == command]
    for ep in named:
        ep.load()(subparsers)
    if command is not None and command in subparsers.choices:
        return parser
    if named:  # the entry point is not named as its subcommand: load them all
        return build_parser()
    for ep in eps:
        ep.load()(subparsers)
    return parser


def command_of(argv: Sequence[str]) -> str | None:
    """The subcommand named in ``argv`` (None before it: ``--help``, or none)."""
    it = iter(argv)
    for arg in it:
        if arg in VALUED:
            next(it, None)
        elif not arg.startswith("-"):
            return arg
        elif arg in ("-h", "--help"):
            return None
    return None


def main(argv: Sequence[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    args = build_parser(command_of(argv)).parse_args(argv)
    setup_logging("DEBUG" if args.debug else args.log_level, args.log_format)
    try:
        return int(args.func(args) or 0)
    except KeyboardInterrupt:
        return 130
    except (ValueError, OSError) as err:
        if args.debug:
            raise
        print(f"error: {err}", file=sys.stderr)
        return 2 if isinstance(err, ValueError) else 1
    except zenoh.ZError as err:  # after start-up (daq.zconf.open_session translates those)
        if args.debug:
            raise
        print(f"error: zenoh: {zenoh_message(err)}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
