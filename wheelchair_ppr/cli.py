"""``wheelchair-ppr``: one console command, one module of :mod:`wheelchair_ppr.commands` per subcommand.

Each module named in :data:`COMMANDS` defines ``NAME``, ``HELP``, ``add_arguments(parser)`` and
``run(args) -> int``. A user's mistake (:class:`~learning.errors.UserInputError`, a missing file)
exits 2 with one line on stderr, never a traceback.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from learning.errors import UserInputError
from wheelchair_ppr import __version__

DESCRIPTION = "Predictive Policy Representations on a grid world and a PyBullet wheelchair"

#: The subcommands, in the order ``--help`` lists them (modules of :mod:`wheelchair_ppr.commands`).
COMMANDS = ["demo", "rollout", "map", "render", "learn", "inspect", "evaluate", "detect", "reproduce", "calibrate",
            "results", "validate"]


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # one line, exit 2, as argparse does, but shorter
        self.exit(2, f"{self.prog}: error: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="wheelchair-ppr", description=DESCRIPTION)
    parser.add_argument("--version", action="version", version=f"wheelchair-ppr {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    for name in COMMANDS:
        module = importlib.import_module(f"wheelchair_ppr.commands.{name}")
        command = sub.add_parser(module.NAME, help=module.HELP, description=module.HELP)
        module.add_arguments(command)
        command.set_defaults(_run=module.run)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return int(args._run(args) or 0)
    except UserInputError as exc:
        print(f"wheelchair-ppr {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except (FileNotFoundError, IsADirectoryError, PermissionError) as exc:
        print(f"wheelchair-ppr {args.command}: error: {exc.filename}: {exc.strerror}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"wheelchair-ppr {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
