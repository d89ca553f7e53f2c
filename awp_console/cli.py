"""The ``awp-console`` command.

Each sub-command lives in its own module under :mod:`awp_console.commands` exposing
``add_parser(subparsers)``, which registers its options and sets ``func(args) -> int``. Modules
keep heavy imports inside ``func`` so ``awp-console kinematics`` never loads viser or the plant.
Every :class:`AwpError` (and argument error) ends as one clear line on stderr and a non-zero exit.
"""

from __future__ import annotations

import os

# One BLAS thread: the math here is small (eigen-solves at start-up, short vectors), and
# OpenBLAS's spinning worker threads steal a core on a 2-core machine for seconds after each call.
# Set before numpy is first imported; the user's own setting wins.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import sys  # noqa: E402

from awp_console.errors import AwpError  # noqa: E402
from awp_console.registry import import_if_present  # noqa: E402

# sub-command modules, in help order
COMMANDS = [
    "awp_console.commands.serve",
    "awp_console.commands.kinematics",
    "awp_console.commands.shaper",
    "awp_console.commands.experiment",
    "awp_console.commands.bench",
    "awp_console.commands.can",
    "awp_console.commands.watch",
]


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # one line, exit 2, no usage dump
        sys.stderr.write(f"{self.prog}: error: {message}\n")
        raise SystemExit(2)


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="awp-console", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    for name in COMMANDS:
        module = import_if_present(name)
        if module is not None:
            module.add_parser(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except AwpError as e:
        sys.stderr.write(f"awp-console {args.command}: error: {e}\n")
        return 1
    except KeyboardInterrupt:
        return 130
    except BrokenPipeError:  # output piped into `head` and closed: not an error
        sys.stderr.close()
        return 0


if __name__ == "__main__":
    raise SystemExit(main())
