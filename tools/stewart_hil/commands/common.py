"""What every subcommand's parser shares: help that shows each option's default, and the
`add(name, help=...)` that makes a subcommand whose --help starts with its one-line help."""

from __future__ import annotations

import argparse
from collections.abc import Callable

# add(name, help=..., **kw) -> the subcommand's parser (adder)
Adder = Callable[..., argparse.ArgumentParser]


class Help(argparse.HelpFormatter):
    """Help that shows an option's default where it has one and its text does not say it."""

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        d = action.default
        if d in (None, False, argparse.SUPPRESS) or d == [] or "default" in text:
            return text
        if action.option_strings or action.nargs in (argparse.OPTIONAL, argparse.ZERO_OR_MORE):
            return text + " (default: %(default)s)"
        return text


def adder(sub: argparse._SubParsersAction) -> Adder:
    """add(name, help=..., ...): a subcommand whose --help starts with its one-line help as a
    sentence and shows its options' defaults (Help)."""

    def add(name: str, help: str, **kw: object) -> argparse.ArgumentParser:  # noqa: A002
        return sub.add_parser(
            name,
            help=help,
            description=help[0].upper() + help[1:] + ".",
            formatter_class=Help,
            **kw,
        )

    return add


def add_workers(p: argparse.ArgumentParser) -> None:
    """--jobs N or --cluster ADDRESS, one of them: where many SIL runs go (sweep, campaign)."""
    where = p.add_mutually_exclusive_group()
    where.add_argument("--jobs", type=int, help="local processes (default: all cores)")
    where.add_argument(
        "--cluster",
        metavar="ADDRESS",
        help="submit to the Dask distributed scheduler at ADDRESS (tcp://host:port)",
    )
