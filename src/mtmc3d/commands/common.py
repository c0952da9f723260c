"""Arguments and helpers shared by the commands: the one flag vocabulary (docs/cli.md) and the tracker's options.

Every command takes its options from here, so that a flag means the same everywhere: ``-o/--out`` the main
output (``--output`` is a hidden alias), ``--json FILE`` every number as JSON (``-`` = stdout, the tables are
then left out), ``--progress/--no-progress`` on the long commands, and ``-q/--quiet`` / ``-v/--verbose`` (the
logging level, added to every command by :func:`mtmc3d.cli.build_parser`).
"""

from __future__ import annotations

import argparse
import re
from pathlib import Path
from typing import Any

from mtmc3d.core.errors import ConfigError
from mtmc3d.io.sceneid import DEFAULT_SCENE_ID, MAX_SCENE_ID, scene_id_of, scene_id_story  # noqa: F401  (the commands' vocabulary)

# --preset's choices, the names of mtmc3d.config.PRESETS (not imported here: it would slow down --help)
PRESET_NAMES = ("default", "paper")


def scene_id_arg(text: str) -> int:
    """argparse type of ``--scene-id``: an integer 0 <= id < 2^53 (what a submission can hold exactly)."""
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
    if not 0 <= v <= MAX_SCENE_ID:
        raise argparse.ArgumentTypeError(f"{text}: expected 0 <= scene id < 2^53")
    return v


def check_output_file(path: str | Path, option: str) -> Path:
    """Fail now, before any work, when ``path`` cannot be written as a file: it is a folder, a parent is a
    file, or the nearest existing folder above it refuses a new file (read-only, no permission)."""
    p = Path(path)
    if p.is_dir():
        raise ConfigError(f"{option} {p}: is a folder, expected a file path")
    check_output_dir(p.parent, option, creating=str(p))
    return p


def check_output_dir(path: str | Path, option: str, creating: str | None = None) -> Path:
    """Fail now when folder ``path`` cannot be created or written into: a temporary file is created (and
    removed at once) in the nearest existing folder, which is what the atomic writers will do."""
    import os
    import tempfile

    p = Path(path)
    what = f"{option} {creating or p}"
    for a in (p, *p.parents):
        if not a.exists() and not a.is_symlink():
            continue
        if not a.is_dir():
            raise ConfigError(f"{what}: {a} is not a folder")
        try:
            fd, tmp = tempfile.mkstemp(prefix=".mtmc3d-probe.", dir=a)
        except OSError as exc:
            raise ConfigError(f"{what}: cannot write in folder {a} ({exc.strerror})") from None
        os.close(fd)
        os.unlink(tmp)
        break
    return p


def add_out_argument(p: argparse.ArgumentParser, *, metavar: str, help: str, required: bool = True,
                     default: str | None = None) -> None:
    """``-o/--out``: the command's main output (a file or a folder); ``--output`` is kept as a hidden alias."""
    g = p.add_mutually_exclusive_group(required=required)  # either spelling satisfies a required output
    g.add_argument("-o", "--out", default=default, metavar=metavar, help=help)
    g.add_argument("--output", dest="out", help=argparse.SUPPRESS)


def add_json_argument(p: argparse.ArgumentParser, what: str = "every number") -> None:
    """``--json FILE``: write ``what`` as JSON to FILE (atomically), or to stdout with ``-``."""
    p.add_argument("--json", metavar="FILE", default=None,
                   help=f"write {what} as JSON to FILE ('-' = stdout, instead of the tables)")


def add_progress_argument(p: argparse.ArgumentParser) -> None:
    """``--progress/--no-progress``; the default shows bars only when stderr is a terminal."""
    p.add_argument("--progress", action=argparse.BooleanOptionalAction, default=None,
                   help="show progress bars on stderr (default: when stderr is a terminal)")


def add_logging_arguments(p: argparse.ArgumentParser) -> None:
    """``-q/--quiet`` and ``-v/--verbose`` (repeatable): the logging level of the run."""
    g = p.add_argument_group("logging")
    g.add_argument("-q", "--quiet", action="store_true",
                   help="log errors only: no warnings or info lines on stderr (results are still printed)")
    g.add_argument("-v", "--verbose", action="count", default=0, help="more log lines (-v info, -vv debug)")


def note(command: str, text: str) -> None:
    """An informational ``mtmc3d COMMAND: note: text`` line on stderr, left out with ``-q`` (as warnings are)."""
    import logging
    import sys

    if logging.getLogger("mtmc3d").isEnabledFor(logging.WARNING):
        print(f"mtmc3d {command}: note: {text}", file=sys.stderr)


def warn(text: str) -> None:
    """A ``mtmc3d COMMAND: warning: text`` line on stderr (the command's log handler), left out with ``-q``."""
    import logging

    logging.getLogger("mtmc3d.commands").warning(text)


def json_to_stdout(args: argparse.Namespace) -> bool:
    """True when ``--json -`` sends the JSON to stdout (the command then prints no tables there)."""
    return getattr(args, "json", None) == "-"


def check_json_target(args: argparse.Namespace) -> None:
    """Fail before any work when ``--json FILE`` cannot be written."""
    if getattr(args, "json", None) and not json_to_stdout(args):
        check_output_file(args.json, "--json")


def write_json_doc(target: str, doc: Any) -> None:
    """Write ``doc`` as indented JSON to file ``target`` (atomically) or to stdout when ``target`` is ``-``."""
    import json
    import sys

    if target == "-":
        json.dump(doc, sys.stdout, indent=1)
        sys.stdout.write("\n")
        return
    from mtmc3d.io.atomic import atomic_write

    with atomic_write(target) as fh:
        json.dump(doc, fh, indent=1)
        fh.write("\n")


def add_config_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--preset", default="default", choices=PRESET_NAMES,
                   help="base settings: 'default' = the best measured system, 'paper' = the paper's (its Table 2 "
                        "rows are variants of it); --config and --set apply on top")
    p.add_argument("--config", metavar="FILE", help="TOML configuration file (see `mtmc3d config --defaults`)")
    p.add_argument("--set", metavar="SECTION.KEY=VALUE", action="append", default=[], dest="overrides",
                   help="override one configuration key (repeatable), e.g. --set mtmc.temporal=hungarian")
    p.add_argument("--priors", metavar="JSON", help="class priors from `mtmc3d priors` (default: built-in)")


def add_scene_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("scene", help="scene folder (AIC25 layout)")
    p.add_argument("--detections", metavar="DIR", help="per-camera detection files (default: SCENE/detections)")
    p.add_argument("--scene-id", type=scene_id_arg, default=None,
                   help="scene id written to the submission (default: the number at the end of the folder "
                        f"name, e.g. Warehouse_017 -> 17, else {DEFAULT_SCENE_ID})")
    p.add_argument("--frames", metavar="A:B", help="process frames A <= f < B only, counted from 0 as in the ground "
                   "truth and submissions (MOT detection files count from 1); --eval then scores only them")
    add_progress_argument(p)


def parse_frames(text: str | None) -> range | None:
    if not text:
        return None
    m = re.fullmatch(r"\s*(\d*)\s*:\s*(\d*)\s*", text)
    if not m or not m.group(2):
        raise ConfigError(f"--frames {text!r}: expected A:B with B > A >= 0")
    a, b = int(m.group(1) or 0), int(m.group(2))
    if b <= a:
        raise ConfigError(f"--frames {text!r}: expected A:B with B > A >= 0")
    return range(a, b)


def load_from_args(args: argparse.Namespace) -> tuple[Any, Any]:
    """``(PipelineConfig, ClassPriors | None)`` from --config / --set / --priors."""
    from mtmc3d.config import load_config

    cfg = load_config(args.config, args.overrides, preset=getattr(args, "preset", "default"))
    priors = None
    if getattr(args, "priors", None):
        from mtmc3d.lift.priors import ClassPriors

        priors = ClassPriors.load(args.priors)
    return cfg, priors


def add_format_argument(p: argparse.ArgumentParser, what: str) -> None:
    """``--format mtmc3d|mot``: the layout of the 2D ``<cam>.txt`` files a command writes (docs/formats.md)."""
    p.add_argument("--format", choices=("mtmc3d", "mot"), default="mtmc3d", dest="file_format",
                   help=f"layout of the {what}: 'mtmc3d' (8 fields, class in field 8) or 'mot' (MOTChallenge "
                        "10 fields, x,y,z = -1, no class; TrackEval's MOT loader reads it); readers take both")
