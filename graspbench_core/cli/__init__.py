"""The ``graspbench`` command line: one module per subcommand, each with ``register()``."""

from __future__ import annotations

import argparse
import logging
import sys
from collections.abc import Sequence

from . import (
    app_cmd,
    compare_cmd,
    data_cmd,
    pose_errors_cmd,
    report_cmd,
    run_cmd,
    sample_cmd,
    status_cmd,
    trial_cmd,
)

# Subcommand modules in the order they appear in ``--help``. Each exposes
# ``register(subparsers) -> None`` which adds its parser and sets ``func``.
# One entry per line, so concurrent additions merge cleanly.
SUBCOMMANDS = [
    app_cmd,
    pose_errors_cmd,
    sample_cmd,
    trial_cmd,
    run_cmd,
    report_cmd,
    status_cmd,
    compare_cmd,
    data_cmd,
]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="graspbench",
        description="Benchmark how pose estimation and reconstruction affect robotic grasping.",
    )
    parser.add_argument("-v", "--verbose", action="store_true", help="log debug messages")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for module in SUBCOMMANDS:
        module.register(sub)
    return parser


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
        print(f"graspbench {args.command}: error: {msg}", file=sys.stderr)
        return 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
