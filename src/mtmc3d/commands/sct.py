"""``mtmc3d sct DETS_DIR -o TRACKS_DIR [--embeddings] [--set k=v]``: per-camera Deep OC-SORT over detection files.

Reads every ``<cam>.txt`` in DETS_DIR (MOTChallenge det style ``frame,-1,left,top,width,height,score,class_id``,
frame 1-based; with ``--embeddings`` also the row-aligned ``<cam>.emb.npy``), runs one tracker per camera
over frames 0 .. last frame (empty frames included) and writes ``TRACKS_DIR/<cam>.txt`` with
``frame,id,left,top,width,height,score,class_id`` (the original detection boxes of the tracked rows).
Without ``--embeddings`` Deep OC-SORT runs as OC-SORT (motion only), and says so.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import TYPE_CHECKING

from mtmc3d.commands.common import add_format_argument, add_out_argument, add_progress_argument, note

if TYPE_CHECKING:
    from mtmc3d.sct.config import SCTConfig

HELP = "single-camera tracking (Deep OC-SORT) of per-camera detection files"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("dets_dir", metavar="DETS_DIR", help="folder of per-camera detection files <cam>.txt")
    add_out_argument(p, metavar="TRACKS_DIR", help="folder for <cam>.txt track files")
    p.add_argument("--embeddings", action="store_true",
                   help="use the appearance embeddings <cam>.emb.npy beside each file (required to exist)")
    p.add_argument("--method", choices=("deepocsort", "ocsort", "sort"), default=None,
                   help="shortcut for --set sct.method=...")
    p.add_argument("--config", metavar="TOML", default=None, help="configuration file (section [sct] is used)")
    p.add_argument("--set", metavar="KEY=VALUE", action="append", default=[],
                   help="override a config key, e.g. --set max_age=40 or --set sct.det_thresh=0.5 (repeatable)")
    p.add_argument("--cameras", nargs="+", default=None, help="only these camera ids (file stems)")
    add_format_argument(p, "track files")
    add_progress_argument(p)


def _sct_config(args: argparse.Namespace) -> SCTConfig:
    from mtmc3d.config import load_config

    sets = [s if "." in s.partition("=")[0] else "sct." + s for s in args.set]
    if args.method:
        sets.append(f"sct.method={args.method}")
    return load_config(args.config, sets).sct


def track_file(txt: Path, out: Path, config: SCTConfig, *, embeddings: bool, camera: str,
               progress: bool | None = None, file_format: str = "mtmc3d") -> tuple[int, int, int]:
    """Track one camera's detection file into ``out``; returns (frames, input rows, output rows)."""
    from mtmc3d.core.errors import SceneFormatError
    from mtmc3d.core.progress import make_bar
    from mtmc3d.io.motdet import read_detections, side_paths, write_tracks
    from mtmc3d.sct import make_tracker

    emb_path = side_paths(txt)[0]
    table = read_detections(txt, emb=bool(embeddings and emb_path.exists()), kpt=False)
    if embeddings and not emb_path.exists() and len(table):   # a camera without rows needs no embeddings
        raise SceneFormatError(f"{emb_path}: missing (--embeddings needs a row-aligned (N, D) float32 array "
                               f"beside {txt.name})")
    tracker = make_tracker(config, camera=camera)
    busy = table.frames  # sorted frames with rows
    n_frames = (busy[-1] + 1) if busy else 0
    results = []
    n_out = 0
    f, k = 0, 0  # frame, index in busy of the first busy frame >= f
    with make_bar(total=n_frames, desc=camera, enabled=progress) as bar:
        while f < n_frames:
            while busy[k] < f:
                k += 1
            if busy[k] > f and tracker.num_tracks == 0:  # an empty stretch with nothing alive: jump over it
                tracker.skip_empty(busy[k] - f)
                bar.update(busy[k] - f)
                f = busy[k]
                continue
            try:
                tracked = tracker.update(table.frame(f))
            except SceneFormatError as exc:
                raise SceneFormatError(f"{txt}: {exc}") from None
            if len(tracked):
                results.append((f, tracked))
                n_out += len(tracked)
            bar.update(1)
            f += 1
    write_tracks(out, results, file_format)
    return n_frames, len(table), n_out


def run(args: argparse.Namespace) -> int:
    from mtmc3d.core.errors import SceneFormatError

    dets_dir = Path(args.dets_dir)
    if not dets_dir.is_dir():
        raise SceneFormatError(f"{dets_dir}: not a folder of detection files")
    cfg = _sct_config(args)
    files = sorted(p for p in dets_dir.glob("*.txt") if not p.name.startswith("."))
    if args.cameras:
        wanted = set(args.cameras)
        missing = wanted - {p.stem for p in files}
        if missing:
            raise SceneFormatError(f"{dets_dir}: no detection file for camera(s) {', '.join(sorted(missing))}")
        files = [p for p in files if p.stem in wanted]
    if not files:
        raise SceneFormatError(f"{dets_dir}: no <cam>.txt detection files")
    if cfg.method == "deepocsort" and not args.embeddings and not cfg.embedding_off:
        note("sct", "no --embeddings, Deep OC-SORT runs as OC-SORT (motion only)")
    out_dir = Path(args.out)
    out_dir.mkdir(parents=True, exist_ok=True)
    for txt in files:
        frames, rows, out_rows = track_file(txt, out_dir / txt.name, cfg, embeddings=args.embeddings,
                                            camera=txt.stem, progress=args.progress, file_format=args.file_format)
        print(f"{txt.stem}: {frames} frames, {rows} detections -> {out_rows} tracked rows ({cfg.method})")
    return 0
