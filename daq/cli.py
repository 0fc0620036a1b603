"""``valvebench``: one command whose subcommands the packages contribute.

Each package registers ``add_subparser(subparsers)`` functions in the ``valvebench.commands``
entry-point group (pyproject.toml), so this module never imports ``controller`` or
``analysis``. A subcommand sets ``func(args) -> int``. Errors become ``error: …`` lines (exit 2
for bad input, 1 for other failures) unless ``--debug`` is given.

Only the named subcommand's entry point is loaded. Without a subcommand, or for ``--help``, all
are, so an entry point's module imports only what its parser needs: argparse, the wire
contract, the option names and defaults (:mod:`valvebench.controller.choices`, :mod:`valvebench.analysis.spec`). The
subcommand's ``func`` imports the rest (numpy, pandas, scipy, numba, matplotlib, filterpy,
cantools: seconds on a busy machine), so ``valvebench --help`` takes ≈ 0.2 s
(bench/cli_startup.py) and a usage error comes at once.

Help is plain text: :func:`plain` strips the reST markup of the module docstrings that the
subcommands give as descriptions, :class:`HelpFormatter` shows the defaults, and the global
options are accepted after the subcommand as well.
"""

from __future__ import annotations

import argparse
import re
import sys
import textwrap
from importlib.metadata import entry_points
from typing import Sequence

import zenoh

from .logs import setup_logging
from .shutdown import Terminated, follow_parent, unwind_on_sigterm
from .zconf import zenoh_message

GROUP = "valvebench.commands"


#: the global options that take a value (to find the subcommand in argv without parsing)
VALUED = ("--log-level", "--log-format")


_ROLE = re.compile(r":(?:[\w-]+:)+`~?([^`]*)`")  # :func:`x`, :py:class:`~x`


def _fill_item(item: str, width: int, indent: str) -> str:
    """One paragraph or bullet, refilled; a bullet's continuation lines hang under its text."""
    words = " ".join(item.split())
    hang = "  " if words[:2] in ("* ", "- ") else ""
    return textwrap.fill(words, width, initial_indent=indent, subsequent_indent=indent + hang)


def plain(text: str | None) -> str | None:
    """``text`` without reST markup (``double backticks``, :role:`targets`), for argparse."""
    return None if text is None else _ROLE.sub(r"\1", text).replace("``", "")


class HelpFormatter(argparse.HelpFormatter):
    """Adds "(default: …)" to an option's help unless the default is None, a flag's, empty or
    already said in the help; descriptions keep their paragraphs and ``*``/``-`` bullets."""

    def _fill_text(self, text: str, width: int, indent: str) -> str:
        paragraphs = re.split(r"\n\s*\n", text.strip())
        return "\n\n".join("\n".join(_fill_item(item, width, indent)
                                      for item in re.split(r"\n(?=\s*[*-] )", para))
                           for para in paragraphs)

    def _get_help_string(self, action: argparse.Action) -> str | None:
        text, default = action.help, action.default
        if (text and action.option_strings and "default" not in text
                and default not in (None, argparse.SUPPRESS) and not isinstance(default, bool)
                and default != []):
            text += " (default: %(default)s)"
        return text


def add_global_arguments(parser: argparse.ArgumentParser, subcommand: bool = False) -> None:
    """--debug, --log-level and --log-format. On a subcommand's parser they default to SUPPRESS:
    a value given before the subcommand is not overwritten."""
    def default(value: object) -> object:
        return argparse.SUPPRESS if subcommand else value

    group = parser.add_argument_group("global options")
    group.add_argument("--debug", action="store_true", default=default(False),
                       help="show tracebacks, log at DEBUG")
    group.add_argument("--log-level", default=default("INFO"),
                       help="DEBUG, INFO, WARNING or ERROR (default: INFO)")
    group.add_argument("--log-format", choices=["text", "json"], default=default("text"),
                       help="log line format (default: text)")


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The parser with every subcommand, or with ``command``'s only when an entry point of that
    name defines it."""
    parser = argparse.ArgumentParser(prog="valvebench", description=plain(__doc__.splitlines()[0]),
                                     formatter_class=HelpFormatter)
    add_global_arguments(parser)
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    eps = sorted(entry_points(group=GROUP), key=lambda e: e.name)
    named = [ep for ep in eps if ep.name == command]
    for ep in named:
        ep.load()(subparsers)
    if command is None or command not in subparsers.choices:
        if named:  # the entry point is not named as its subcommand: load them all
            return build_parser()
        for ep in eps:
            ep.load()(subparsers)
    for sub in {id(p): p for p in subparsers.choices.values()}.values():  # aliases once
        sub.description, sub.epilog = plain(sub.description), plain(sub.epilog)
        sub.formatter_class = HelpFormatter
        add_global_arguments(sub, subcommand=True)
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
    unwind_on_sigterm()
    try:
        follow_parent()
        return int(args.func(args) or 0)
    except Terminated:
        print("stopped by SIGTERM", file=sys.stderr)
        return 143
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
