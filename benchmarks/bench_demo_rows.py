"""Time the demo's ablation phase alone: ``run_ablation`` of the demo's 25 online rows on a demo output folder.

    .venv/bin/mtmc3d demo --out /tmp/demo                                  # once: the scene and priors
    PYTHONPATH=src .venv/bin/python benchmarks/bench_demo_rows.py /tmp/demo /tmp/rows --workers 2

Prints one JSON line: wall seconds, CPU seconds of this process and of its (waited-for) worker processes, the
sum of the rows' ``seconds`` and the shared passes' wall seconds (``timings["shared"]``; absent before the
rows were shared). Run two checkouts interleaved (``PYTHONPATH=.../src``) to compare them; the row
submissions in OUT can then be compared with ``cmp``.
"""

from __future__ import annotations

import argparse
import json
import resource
import time
from pathlib import Path


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("demo", type=Path, help="a demo output folder (scene/, priors.json)")
    ap.add_argument("out", type=Path, help="where the rows' submissions go")
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args()

    from mtmc3d.apps.ablation import BEYOND_ROWS, METRICS, TABLE2_ROWS, run_ablation
    from mtmc3d.config import PipelineConfig
    from mtmc3d.lift.priors import ClassPriors

    priors = ClassPriors.load(args.demo / "priors.json")
    t0, c0 = time.perf_counter(), time.process_time()
    rows = run_ablation(PipelineConfig(), args.demo / "scene", args.out, scene_id=0, priors=priors, progress=False,
                        rows=TABLE2_ROWS + BEYOND_ROWS, workers=args.workers)
    wall = time.perf_counter() - t0
    ch = resource.getrusage(resource.RUSAGE_CHILDREN)
    passes = sorted({r["timings"]["shared"]["wall_seconds"] for r in rows if "shared" in r["timings"]})
    print(json.dumps({"wall": wall, "cpu_main": time.process_time() - c0, "cpu_children": ch.ru_utime + ch.ru_stime,
                      "row_seconds_sum": sum(r["seconds"] for r in rows), "pass_walls": passes}))
    with (args.out / "metrics.json").open("w") as fh:
        json.dump([{k: r[k] for k in ("name", *METRICS)} for r in rows], fh, indent=1)


if __name__ == "__main__":
    main()
