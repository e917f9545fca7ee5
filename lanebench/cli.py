"""The ``lanebench`` command line: one subcommand per verb of the library.

Each subcommand lives in :mod:`lanebench.commands` as a module with ``add_parser(subparsers)``, which registers
its options and sets ``func(args) -> int``.  Command modules import only the standard library at import time, so
``lanebench --help`` and ``lanebench evaluate`` start fast and never import torch.
"""

from __future__ import annotations

import argparse
import gc
import importlib
import os
import sys
from collections.abc import Sequence

from lanebench.errors import LaneFormatError
from lanebench.heap import keep_freed_memory

# OpenBLAS (numpy's, and scipy's, which numba imports when it starts) starts a thread per core that spins for
# 2**28 cycles waiting for work: ~0.13 s of CPU per extra core on every command, for nothing in a scorer or a
# converter.  A spin of 2**4 cycles keeps BLAS threaded.  Set here, before numpy loads (`import lanebench` does not
# import it); a value the user exported wins.
os.environ.setdefault("OPENBLAS_THREAD_TIMEOUT", "4")
# numba's array maths probes scipy's BLAS when it loads (~0.1-0.15 s CPU per command); lanebench's kernels need no
# BLAS (lanebench.jit._skip_blas_probe).  A value the user exported wins.
os.environ.setdefault("LANEBENCH_NUMBA_BLAS_PROBE", "0")

#: Subcommands in the order ``--help`` lists them (module names in :mod:`lanebench.commands`).
COMMANDS: tuple[str, ...] = (
    "demo", "synth", "convert", "info", "export", "cache", "train", "predict", "evaluate", "reproduce", "table",
    "show", "profile",
)


def build_parser() -> argparse.ArgumentParser:
    """The full argument parser with every subcommand registered."""
    from lanebench import __version__

    parser = argparse.ArgumentParser(
        prog="lanebench",
        description="Lane-detection benchmarks: convert labels, build LaneAF caches, score detectors exactly as "
        "the official TuSimple / CULane / LLAMAS tools do, and train the LaneAF baseline.",
    )
    parser.add_argument("--version", action="version", version=f"lanebench {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for name in COMMANDS:
        importlib.import_module(f"lanebench.commands.{name}").add_parser(sub)
    _name_commands(parser)
    return parser


def _name_commands(parser: argparse.ArgumentParser) -> None:
    """Give every (sub)command's arguments its full name (``args.command_path``: 'lanebench cache build'), so that
    every error line starts the same way whichever level printed it."""
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for child in dict.fromkeys(action.choices.values()):  # aliases share a parser
                child.set_defaults(command_path=child.prog)
                _name_commands(child)


#: Python's default collector thresholds, and the third one the command uses instead (see :func:`_defer_full_gc`).
_DEFAULT_GC = (700, 10, 10)
_FULL_GC_EVERY = 1000


def _defer_full_gc() -> None:
    """Make the collector's full (generation 2) passes rare in this process, where the thresholds are Python's
    defaults (a value set by the user's site customisation is left alone).

    A command holds the module graphs of numba, scipy or torch: each full pass walks all of them and frees nothing
    (two to three passes per evaluation, 50 ms of a 1.3 s CULane run and 110 ms of a 3.3 s LLAMAS run here).  A
    full pass now comes after 1,000 passes of generation 1 instead of 10; generations 0 and 1 still collect young
    cycles as before, so a long command (training) still frees its garbage, its old cycles later."""
    if gc.get_threshold() == _DEFAULT_GC:
        gc.set_threshold(_DEFAULT_GC[0], _DEFAULT_GC[1], _FULL_GC_EVERY)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the CLI and return the exit code (0 on success, 1 on bad input, 2 on bad usage)."""
    _defer_full_gc()
    keep_freed_memory()
    parser = build_parser()
    args = parser.parse_args(argv)
    name = getattr(args, "command_path", f"lanebench {args.command}")
    try:
        return int(args.func(args) or 0)
    except LaneFormatError as exc:
        print(f"{name}: error: {exc}", file=sys.stderr)
        return 1
    except (FileNotFoundError, NotADirectoryError, IsADirectoryError, ValueError) as exc:
        # Bad input or options (unknown split, malformed range, ...): one line, no traceback.
        # LANEBENCH_DEBUG=1 shows the traceback for bug reports.
        if os.environ.get("LANEBENCH_DEBUG"):
            raise
        print(f"{name}: error: {exc}", file=sys.stderr)
        return 1
    except BrokenPipeError:
        return _quiet_broken_pipe()
    except OSError as exc:
        # Disk full, permission denied, a link refused, ...: one line naming the file and the cause.
        if os.environ.get("LANEBENCH_DEBUG"):
            raise
        print(f"{name}: error: {_os_error_line(exc)}", file=sys.stderr)
        return 1
    except MemoryError as exc:
        if os.environ.get("LANEBENCH_DEBUG"):
            raise
        detail = f" ({exc})" if str(exc) else ""
        print(f"{name}: error: out of memory{detail}; see 'Resource bounds' in the README "
              "(LANEBENCH_DEBUG=1 shows the traceback)", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"{name}: interrupted", file=sys.stderr)
        return 130


def _os_error_line(exc: OSError) -> str:
    """``'<file>: <cause>'`` for an ``OSError`` (the cause in words: 'disk full (no space left on device)', ...)."""
    from lanebench.outputs import OutputError, describe_os_error

    if isinstance(exc, OutputError):
        return str(exc)
    cause = describe_os_error(exc)
    return f"{exc.filename}: {cause}" if exc.filename is not None else cause


def _quiet_broken_pipe() -> int:
    # stdout closed early (e.g. piped into `head`): stop quietly, as Unix tools do.
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, sys.stdout.fileno())
    return 141
