"""``mtmc3d config --defaults``: the configuration as TOML with every key documented; the implementation and
speed settings at their defaults only with ``--all``."""

from __future__ import annotations

import argparse

from mtmc3d.commands.common import PRESET_NAMES, add_out_argument

HELP = "print the default configuration (TOML with comments)"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--defaults", action="store_true", help="print the defaults (the best measured system)")
    p.add_argument("--all", action="store_true", dest="all_keys",
                   help="also the implementation and speed settings (Kalman noise, kernels, threads, backends, "
                        "model input layouts) that are at their defaults")
    p.add_argument("--preset", default="default", choices=PRESET_NAMES,
                   help="print this preset's values ('paper' = the paper's system)")
    p.add_argument("--config", metavar="FILE", help="print this file merged over the defaults, validated")
    p.add_argument("--set", metavar="SECTION.KEY=VALUE", action="append", default=[], dest="overrides")
    p.add_argument("--no-comments", action="store_true", help="keys and values only")
    add_out_argument(p, metavar="TOML", required=False, help="write the TOML to this file (default: stdout)")


def run(args: argparse.Namespace) -> int:
    from mtmc3d.config import load_config, to_toml

    cfg = load_config(args.config, args.overrides, preset=args.preset)
    text = to_toml(cfg, comments=not args.no_comments, advanced=args.all_keys)
    if args.out is None:
        print(text, end="")
        return 0
    from mtmc3d.commands.common import check_output_file
    from mtmc3d.io.atomic import atomic_write

    check_output_file(args.out, "-o")
    with atomic_write(args.out) as fh:
        fh.write(text)
    return 0
