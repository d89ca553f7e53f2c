"""The ``awp-console`` command.

Each sub-command lives in its own module under :mod:`awp_console.commands` exposing
``add_parser(subparsers)``, which registers its options and sets ``func(args) -> int``. Modules
keep heavy imports inside ``func`` so ``awp-console kinematics`` never loads viser or the plant.
Every :class:`AwpError` (and argument error, and a ``ValueError`` raised while reading a machine
file) ends as one clear line on stderr and a non-zero exit. Logging and progress go to stderr;
stdout carries only the command's output (one JSON document with ``--json``).
"""

from __future__ import annotations

import os

# One BLAS thread: the math here is small (eigen-solves at start-up, short vectors), and
# OpenBLAS's spinning worker threads steal a core on a 2-core machine for seconds after each call.
# Set before numpy is first imported; the user's own setting wins.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import logging  # noqa: E402
import sys  # noqa: E402
from pathlib import Path  # noqa: E402
from types import TracebackType  # noqa: E402

from awp_console import __version__  # noqa: E402
from awp_console.errors import AwpError  # noqa: E402
from awp_console.registry import import_if_present  # noqa: E402

DESCRIPTION = """\
Operator console and digital twin of a 24 m articulated aerial work platform (boom lift) and of the
thesis's flexible beam test bed: a browser console (viser) on the simulated twin or on a CAN bus,
the paper's coordinated Cartesian control with deflection compensation and input shaping, the
experiments that reproduce the seeds' results, CAN tools (hub, vehicle node, record, replay, monitor),
benchmarks and exports (MCAP, URDF)."""

EPILOG = """\
examples:
  awp-console serve                                  # console on the twin: http://127.0.0.1:8080
  awp-console kinematics --fk 0 -45 15 0 --json      # joints -> actuators and tip pose
  awp-console shaper --kind tvzv --l3 15             # the time-varying ZV at l3 = 15 m
  awp-console experiment NAME --help                 # the experiments (see `experiment --help`)
  awp-console export urdf -o awp24.urdf              # the machine for ROS tools
  awp-console exercise list                          # the training exercises and their criteria

Machine parameters come from the machine files (awp24, fbtb, or a YAML path via --machine)."""

# sub-command modules, in help order
COMMANDS = [
    "awp_console.commands.serve",
    "awp_console.commands.kinematics",
    "awp_console.commands.shaper",
    "awp_console.commands.experiment",
    "awp_console.commands.bench",
    "awp_console.commands.can",
    "awp_console.commands.monitor",
    "awp_console.commands.export",
    "awp_console.commands.watch",
    "awp_console.commands.exercise",
    "awp_console.commands.records",
]

LOG_LEVELS = ("debug", "info", "warning", "error")


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # type: ignore[override]  # one line, exit 2, no usage dump
        sys.stderr.write(f"{self.prog}: error: {message}\n")
        raise SystemExit(2)


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="awp-console", description=DESCRIPTION, epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--version", action="version", version=f"awp-console {__version__}")
    parser.add_argument(
        "-v", "--verbose", action="count", default=0, help="more log output on stderr (-v: info, -vv: debug)"
    )
    parser.add_argument(
        "--log-level", choices=LOG_LEVELS, default=None, help="log level on stderr (default warning; overrides -v)"
    )
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser, metavar="COMMAND")
    for name in COMMANDS:
        module = import_if_present(name)
        if module is not None:
            module.add_parser(sub)
    return parser


class _StderrHandler(logging.StreamHandler):  # type: ignore[type-arg]  # (StreamHandler is generic in typeshed)
    """Writes to whatever ``sys.stderr`` is when a record is emitted, not to the stream of the
    call that set logging up (a replaced or closed stream would swallow or break later records)."""

    @property
    def stream(self):  # type: ignore[no-untyped-def]  # a property where StreamHandler has an attribute
        return sys.stderr

    @stream.setter
    def stream(self, _value) -> None:  # type: ignore[no-untyped-def]
        pass


def setup_logging(args: argparse.Namespace) -> None:
    """Log records to stderr (never stdout: that is the command's output)."""
    if args.log_level is not None:
        level = getattr(logging, args.log_level.upper())
    else:
        level = {0: logging.WARNING, 1: logging.INFO}.get(args.verbose, logging.DEBUG)
    logging.basicConfig(
        level=level, handlers=[_StderrHandler()], format="%(levelname)s %(name)s: %(message)s", force=True
    )


_CONFIG_DIR = Path(__file__).resolve().parent / "config"


def _from_config(tb: TracebackType | None) -> bool:
    """True when the innermost frame of ``tb`` is in the machine-file loader (awp_console/config)."""
    last = None
    while tb is not None:
        last, tb = tb, tb.tb_next
    return last is not None and Path(last.tb_frame.f_code.co_filename).resolve().parent == _CONFIG_DIR


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    setup_logging(args)
    try:
        return int(args.func(args) or 0)
    except AwpError as e:
        sys.stderr.write(f"awp-console {args.command}: error: {e}\n")
        return 1
    except ValueError as e:
        if not _from_config(e.__traceback__):
            raise
        sys.stderr.write(f"awp-console {args.command}: error: machine file: {e}\n")
        return 1
    except KeyboardInterrupt:
        return 130
    except BrokenPipeError:  # output piped into `head` and closed: not an error
        sys.stderr.close()
        return 0


if __name__ == "__main__":
    raise SystemExit(main())
