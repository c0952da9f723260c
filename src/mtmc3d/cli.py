"""The ``mtmc3d`` command line: a table of sub-commands, each in its own module under ``mtmc3d.commands``.

Each command module defines ``HELP`` (one line), ``add_arguments(parser)`` and ``run(args) -> int``. Modules
are imported only when their command runs, so ``mtmc3d --help`` stays fast and an optional dependency of
one command never breaks another. Every command also gets ``-q/--quiet`` and ``-v/--verbose``; while it runs,
log records and Python warnings become one line each on stderr (``mtmc3d CMD: warning: ...``), written
above any progress bar rather than through it (docs/cli.md lists the whole flag vocabulary).
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import os
import signal
import sys
from collections.abc import Iterator, Sequence
from typing import Any

from mtmc3d.core.errors import Mtmc3dError

# name -> (module, one-line help). The only name -> implementation table of the package.
COMMANDS: dict[str, tuple[str, str]] = {
    "demo": ("mtmc3d.commands.demo", "simulate a small scene, track it, score it and write a report"),
    "sim": ("mtmc3d.commands.sim", "generate a synthetic AIC25-format scene with simulated perception"),
    "inspect": ("mtmc3d.commands.inspect", "describe an AIC25 scene folder and report inconsistencies"),
    "detect": ("mtmc3d.commands.detect", "run ONNX detector / ReID / pose models over a scene's videos"),
    "sct": ("mtmc3d.commands.sct", "single-camera tracking (Deep OC-SORT) of per-camera detection files"),
    "track": ("mtmc3d.commands.track", "run the online 3D multi-camera tracker on a scene"),
    "refine": ("mtmc3d.commands.refine", "offline refinement of a submission: relink, smooth, fill, extend "
               "(when latency does not matter)"),
    "ablate": ("mtmc3d.commands.ablate", "run the paper's ablation rows (Table 2) on a scene"),
    "batch": ("mtmc3d.commands.batch", "track many scenes (process pool or dask) into one submission"),
    "eval": ("mtmc3d.commands.eval", "official AIC25 3D HOTA of a submission"),
    "diagnose": ("mtmc3d.commands.diagnose", "explain a submission's score per class: id switches, misses and "
                 "false rows by cause, errors, jumps"),
    "eval2d": ("mtmc3d.commands.eval2d", "2D per-camera / multi-camera HOTA of MOT-format track files"),
    "priors": ("mtmc3d.commands.priors", "learn per-class size and heading-to-yaw priors from ground truth"),
    "config": ("mtmc3d.commands.config", "print the default configuration (TOML with comments)"),
    "render": ("mtmc3d.commands.render", "draw projected 3D boxes over a camera's video"),
    "bev": ("mtmc3d.commands.bev", "bird's-eye view of tracks on the scene map"),
}


def build_parser(commands: Sequence[str] | None = None) -> argparse.ArgumentParser:
    from mtmc3d import __version__

    parser = argparse.ArgumentParser(
        prog="mtmc3d", description="Online 3D multi-target multi-camera tracking with depth-based late aggregation.",
        epilog="Run `mtmc3d COMMAND --help` for a command's options; `mtmc3d demo` runs everything on a "
               "simulated scene.")
    parser.add_argument("--version", action="version", version=f"mtmc3d {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    from mtmc3d.commands.common import add_logging_arguments

    for name, (module, help_) in COMMANDS.items():
        p = sub.add_parser(name, help=help_, description=help_)
        if commands is None or name in commands:
            importlib.import_module(module).add_arguments(p)
            add_logging_arguments(p)
    return parser


def _log_level(args: argparse.Namespace) -> int:
    import logging

    if getattr(args, "quiet", False):
        return logging.ERROR
    return {0: logging.WARNING, 1: logging.INFO}.get(getattr(args, "verbose", 0), logging.DEBUG)


@contextlib.contextmanager
def _one_line_diagnostics(command: str, level: int) -> Iterator[None]:
    """While a command runs: the ``mtmc3d`` loggers at ``level`` through a handler that writes above progress
    bars, and Python warnings as ``mtmc3d CMD: warning: message`` (no source line), errors-only with -q."""
    import logging
    import warnings

    from mtmc3d.core.progress import BarSafeHandler

    root = logging.getLogger("mtmc3d")
    handler = BarSafeHandler(f"mtmc3d {command}: ")
    old_level, old_propagate = root.level, root.propagate
    root.addHandler(handler)
    root.setLevel(level)
    root.propagate = False
    show = warnings.showwarning

    def one_line(message: Warning | str, category: type[Warning], *rest: Any, **kw: Any) -> None:
        if level <= logging.WARNING:
            handler.write_line(f"warning: {message}")

    warnings.showwarning = one_line
    try:
        yield
    finally:
        warnings.showwarning = show
        root.removeHandler(handler)
        root.setLevel(old_level)
        root.propagate = old_propagate


# The tracker's matrices are small (tens of rows): multi-threaded BLAS only adds synchronisation, and on a
# loaded 2-core machine a 200x200 product ran ~20x slower with it. Users can still set these themselves.
_SINGLE_THREAD_ENV = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised in the main thread so that every ``with`` block unwinds: the atomic writers remove
    their temporary files and pools stop their workers, exactly as after Ctrl-C."""


def _on_sigterm(signum: int, frame: Any) -> None:
    raise Terminated


@contextlib.contextmanager
def _sigterm_unwinds() -> Iterator[None]:
    """Turn SIGTERM into :class:`Terminated` while a command runs (main thread only; restored after)."""
    try:
        previous = signal.signal(signal.SIGTERM, _on_sigterm)
    except ValueError:  # not the main thread (main() called from a thread): leave signals alone
        yield
        return
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def _silence_stdout() -> None:
    """Point stdout at /dev/null so that the interpreter's final flush of a closed pipe raises nothing."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError, AttributeError):  # no real stdout (a test's capture): nothing to flush
        pass


def main(argv: Sequence[str] | None = None) -> int:
    for var in _SINGLE_THREAD_ENV:
        os.environ.setdefault(var, "1")
    argv = list(sys.argv[1:] if argv is None else argv)
    # Import only the module of the command being run (see module docstring).
    chosen = next((a for a in argv if not a.startswith("-")), None)
    parser = build_parser([chosen] if chosen in COMMANDS else [])
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 2
    module = importlib.import_module(COMMANDS[args.command][0])
    try:
        with _sigterm_unwinds(), _one_line_diagnostics(args.command, _log_level(args)):
            return int(module.run(args) or 0)
    except Mtmc3dError as exc:
        print(f"mtmc3d {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except Terminated:
        print(f"mtmc3d {args.command}: terminated", file=sys.stderr)
        return 128 + signal.SIGTERM
    except KeyboardInterrupt:
        print(f"mtmc3d {args.command}: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # the reader of stdout went away (`| head`): stop quietly, as Unix tools do
        _silence_stdout()
        return 141
    except OSError as exc:  # the file system refused an output: read-only, full disk, file size limit
        name = f": {exc.filename}" if exc.filename else ""
        what = " ".join(str(exc.strerror or exc).split())  # one line (h5py's messages span several)
        print(f"mtmc3d {args.command}: error: {what}{name}", file=sys.stderr)
        return 2
    except MemoryError:
        print(f"mtmc3d {args.command}: error: out of memory (an input far larger than expected?)",
              file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
