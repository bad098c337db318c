"""``graspbench config``: the experiment file's complete example and its reference page."""

from __future__ import annotations

import argparse
import sys


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``config`` subcommand to ``subparsers``."""
    p = subparsers.add_parser(
        "config",
        help="print a complete example experiment file, or the reference of its keys",
        description=(
            "Print the experiment file (the TOML `graspbench run` takes) with every key at its "
            "default and a comment on its type, unit and meaning (--example), or the Markdown "
            "reference of every key (--reference, the page docs/config.md)."
        ),
    )
    what = p.add_mutually_exclusive_group(required=True)
    what.add_argument(
        "--example",
        action="store_true",
        help="a complete, commented experiment file: graspbench config --example > exp.toml",
    )
    what.add_argument(
        "--reference",
        action="store_true",
        help="the Markdown reference: graspbench config --reference > docs/config.md",
    )
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Write the example or the reference to stdout."""
    from ..config_reference import example_toml, render_markdown

    sys.stdout.write(example_toml() if args.example else render_markdown())
    return 0
