"""The offline pass (issue 19): each refinement step's row on online runs, its time, and its memory.

Accuracy: for every input ``NAME=SUBMISSION,SCENE,PRIORS`` (an online run of the default system written with
``mtmc3d track ... --evidence``), the online score and the cumulative rows of ``mtmc3d.apps.ablation.REFINE_ROWS``
(each refines the same online output with one more step), with the refinement's seconds and, when
``SUBMISSION``'s folder holds the ``track`` log (``NAME.log`` with its "tracked N frames in S s" line), its
share of the online run's time::

    python benchmarks/bench_refine.py fp=/tmp/res/rbase/foreign_perfect.txt,SCENE,PRIORS ...

Memory: ``--memory FRAMES...`` writes a synthetic submission + evidence of ``--objects`` objects walking for
each number of frames (with 12 cameras in the evidence masks) and refines each in a fresh process, printing
its peak resident memory and time (streaming over tracks: the peak must not grow with the frames).
"""

from __future__ import annotations

import argparse
import re
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np


def accuracy(inputs: list[str]) -> None:
    from mtmc3d.apps.ablation import METRICS, REFINE_OPTIONAL_ROWS, REFINE_ROWS
    from mtmc3d.config import load_config
    from mtmc3d.eval.scoring import score_submission
    from mtmc3d.lift.priors import ClassPriors
    from mtmc3d.refine.refiner import refine_from_pipeline_config

    table: dict[str, dict[str, dict[str, float]]] = {}
    times: dict[str, str] = {}
    with tempfile.TemporaryDirectory(prefix="bench-refine-") as tmp:
        for item in inputs:
            name, _, rest = item.partition("=")
            sub, scene, pri = rest.split(",")
            sid = int(re.search(r"(\d+)$", Path(scene).name).group(1))  # type: ignore[union-attr]
            gt = Path(scene) / "ground_truth.json"
            priors = ClassPriors.load(pri)
            ev = Path(sub + ".evidence")
            rows: dict[str, dict[str, float]] = {}
            res = score_submission(gt, sub, scene_id=sid)
            rows["online default"] = {m: 100 * float(res.final[m]) for m in METRICS}
            secs: list[float] = []
            for row in REFINE_ROWS + REFINE_OPTIONAL_ROWS:
                cfg = load_config(None, row.overrides)
                out = Path(tmp) / f"{name}_{row.slug}.txt"
                s = refine_from_pipeline_config(sub, out, scene, cfg, evidence=ev if ev.is_file() else None,
                                                priors=priors)
                if not row.name.startswith("offline +"):
                    secs.append(s.seconds)
                res = score_submission(gt, out, scene_id=sid)
                rows[row.name] = {m: 100 * float(res.final[m]) for m in METRICS}
                print(f"{name} {row.name:<32} " + " ".join(f"{m} {rows[row.name][m]:.2f}" for m in METRICS)
                      + f"  ({s.seconds:.2f} s; merged {s.merged_rows}, dup {s.duplicate_rows}, cuts {s.cuts}, "
                        f"links {s.links}, filled {s.filled}, start {s.head_rows}, held "
                        f"{s.held_rows}, dropped {s.dropped_rows})", flush=True)
            table[name] = rows
            log = Path(sub).with_suffix(".log")
            m = re.search(r"tracked (\d+) frames in ([\d.]+) s", log.read_text()) if log.is_file() else None
            full = float(np.median(secs))
            times[name] = (f"refine {full:.2f} s" + (f" = {100 * full / float(m.group(2)):.2f} % of the online "
                                                     f"run's {float(m.group(2)):.0f} s" if m else ""))
    names = list(table)
    print()
    print("| row | " + " | ".join(f"{n} HOTA / AssA / LocA" for n in names) + " |")
    print("|---|" + "---:|" * len(names))
    for row in table[names[0]]:
        cells = [f"{table[n][row]['HOTA']:.2f} / {table[n][row]['AssA']:.2f} / {table[n][row]['LocA']:.2f}"
                 for n in names]
        print(f"| {row} | " + " | ".join(cells) + " |")
    print()
    for n in names:
        print(f"{n}: {times[n]}")


def synthetic(folder: Path, frames: int, objects: int, seed: int = 0) -> Path:
    """A submission of ``objects`` persons walking piecewise straight for ``frames`` frames, each lost for a
    second now and then (new ids), plus its evidence (12 cameras)."""
    from mtmc3d.io.submission import BoxTable, write_submission
    from mtmc3d.refine.evidence import MAGIC

    rng = np.random.default_rng(seed)
    f = np.arange(frames)
    parts, ev = [], []
    next_id = 1
    for _ in range(objects):
        v = rng.normal(size=(frames, 2)).cumsum(0) * 0.01
        xy = 10 + np.cumsum(np.clip(v, -1.5, 1.5) / 30.0, axis=0) + rng.normal(size=(frames, 2)) * 0.03
        seg = np.cumsum(rng.random(frames) < 1 / 600.0)  # a new tracklet every ~20 s
        lost = (rng.random(frames) < 1 / 300.0).nonzero()[0]
        keep = np.ones(frames, dtype=bool)
        for a in lost:
            keep[a:a + 30] = False
        oid = next_id + seg
        next_id = int(oid.max()) + 1
        n = int(keep.sum())
        parts.append(BoxTable(np.full(n, 1), np.zeros(n, int), oid[keep], f[keep],
                              np.column_stack([xy[keep], np.full(n, 0.9)]), np.tile([0.6, 0.46, 1.8], (n, 1)),
                              rng.normal(size=n) * 0.1))
        ev.append(np.column_stack([f[keep], oid[keep], np.zeros(n, int), np.ones(n, int),
                                   rng.integers(1, 4, n), rng.integers(1, 1 << 12, n)]))
    table = BoxTable.concat(parts).sorted()
    sub = folder / f"synthetic_{frames}.txt"
    write_submission(sub, table)
    e = np.concatenate(ev)
    e = e[np.lexsort((e[:, 1], e[:, 0]))]
    cams = ",".join(["Camera"] + [f"Camera_{k:02d}" for k in range(1, 12)])
    with open(str(sub) + ".evidence", "w") as fh:
        fh.write(f"{MAGIC} cameras={cams}\n")
        np.savetxt(fh, np.column_stack([e, np.full(len(e), 0.9)]), fmt=["%d"] * 6 + ["%.4f"])
    return sub


CHILD = """
import sys, time
from mtmc3d.geometry.camera import Camera
from mtmc3d.refine.refiner import refine_submission
import numpy as np
cams = {f"C{k}": Camera.look_at(f"C{k}", (10 + 15 * np.cos(k), 10 + 15 * np.sin(k), 6.0), (10, 10, 0),
                        width=1920, height=1080)
        for k in range(12)}
t = time.perf_counter()
s = refine_submission(sys.argv[1], sys.argv[2], cameras=cams, evidence=sys.argv[1] + ".evidence")
# the peak of this process's own memory (VmHWM); ru_maxrss is not it: Linux keeps across exec the peak of the
# forked parent's copy, i.e. the benchmark's memory after writing the synthetic scene
hwm = int(open("/proc/self/status").read().split("VmHWM:")[1].split()[0])
print(s.rows_in, s.tracks_in, time.perf_counter() - t, hwm / 1024)
"""


def memory(frame_counts: list[int], objects: int) -> None:
    with tempfile.TemporaryDirectory(prefix="bench-refine-mem-") as tmp:
        print("| frames | rows | tracks | refine s | peak RSS MiB |")
        print("|---:|---:|---:|---:|---:|")
        for n in frame_counts:
            sub = synthetic(Path(tmp), n, objects)
            out = subprocess.run([sys.executable, "-c", CHILD, str(sub), str(Path(tmp) / "out.txt")],
                                 capture_output=True, text=True, check=True).stdout.split()
            rows, tracks, secs, rss = int(out[0]), int(out[1]), float(out[2]), float(out[3])
            print(f"| {n} | {rows} | {tracks} | {secs:.1f} | {rss:.0f} |", flush=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("inputs", nargs="*", help="NAME=SUBMISSION,SCENE,PRIORS")
    ap.add_argument("--memory", type=int, nargs="+", metavar="FRAMES", help="synthetic scenes of these lengths")
    ap.add_argument("--objects", type=int, default=60, help="objects of the synthetic scenes (default 60)")
    args = ap.parse_args()
    if args.inputs:
        accuracy(args.inputs)
    if args.memory:
        memory(args.memory, args.objects)


if __name__ == "__main__":
    main()
