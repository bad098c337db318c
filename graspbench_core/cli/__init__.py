"""The ``graspbench`` command line: one module per subcommand, each with ``register()``."""

from __future__ import annotations

import argparse
import logging
import sys
from collections.abc import Sequence

from . import (
    compare_cmd,
    config_cmd,
    data_cmd,
    pose_errors_cmd,
    rank_cmd,
    report_cmd,
    run_cmd,
    sample_cmd,
    status_cmd,
    trial_cmd,
)

COMMANDS_GROUP = "graspbench.commands"
"""Entry-point group of the commands packages other than the core add (``app``: demo, serve)."""

# Subcommand modules in the order they appear in ``--help``. Each exposes
# ``register(subparsers) -> None`` which adds its parser and sets ``func``.
# One entry per line, so concurrent additions merge cleanly.
SUBCOMMANDS = [
    pose_errors_cmd,
    sample_cmd,
    trial_cmd,
    run_cmd,
    report_cmd,
    status_cmd,
    rank_cmd,
    compare_cmd,
    data_cmd,
    config_cmd,
]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="graspbench",
        description="Benchmark how pose estimation and reconstruction affect robotic grasping.",
    )
    parser.add_argument("-v", "--verbose", action="store_true", help="log debug messages")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for register in plugin_commands():  # the inspector's demo / serve first
        register(sub)
    for module in SUBCOMMANDS:
        module.register(sub)
    return parser


def plugin_commands() -> list:
    """The ``register(subparsers)`` functions of the ``graspbench.commands`` entry points
    (the inspector's ``demo`` and ``serve``, registered from the app's side)."""
    from importlib.metadata import entry_points

    out = []
    for ep in sorted(entry_points(group=COMMANDS_GROUP), key=lambda e: e.name):
        try:
            out.append(ep.load())
        except Exception as exc:  # a broken plugin must not take the other commands down
            logging.getLogger(__name__).warning("command plugin %s not loaded: %s", ep.name, exc)
    return out


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(
        level=logging.DEBUG if args.verbose else logging.WARNING,
        format="%(levelname)s %(name)s: %(message)s",
    )
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except (ValueError, OSError, KeyError) as exc:  # OSError: also IsADirectory, Permission
        msg = exc.args[0] if isinstance(exc, KeyError) and exc.args else exc
        line = " ".join(str(msg).split())  # one line, whatever a library put in the message
        print(f"graspbench {args.command}: error: {line}", file=sys.stderr)
        return 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
