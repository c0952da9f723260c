"""The paper's Table 2 on simulated scenes: Baseline, + MOT ID Consistency, + Late 3D Aggregation, + Yaw.

Then the rows beyond the paper (``mtmc3d.apps.ablation.BEYOND_ROWS``), the last one the default system.
Per seed: a training scene (ground truth only) gives the class priors (``mtmc3d priors``), a test scene
(simulated detections with medium noise, ReID embeddings, keypoints) is tracked once per ablation row and
scored with the official AIC25 3D HOTA; the location-variant HOTA (centre distance) is printed beside it.
Scores over several seeds are combined GT-row-weighted, as the official protocol combines scenes.

    .venv/bin/python benchmarks/bench_ablation.py --seeds 6 --agents 24 --frames 900
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, nargs="+", default=[6])
    ap.add_argument("--agents", type=int, default=24)
    ap.add_argument("--frames", type=int, default=900)
    ap.add_argument("--cameras", type=int, default=4)
    ap.add_argument("--width", type=int, default=960)
    ap.add_argument("--height", type=int, default=540)
    ap.add_argument("--segmenter", default="depth", choices=("depth", "oracle", "box"))
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--keep", metavar="DIR", help="keep scenes and submissions here (scenes already there are reused)")
    args = ap.parse_args()

    from mtmc3d.apps.ablation import BEYOND_ROWS, METRICS, TABLE2_ROWS, format_table, run_ablation
    from mtmc3d.config import PipelineConfig
    from mtmc3d.eval.scoring import score_submission
    from mtmc3d.lift.priors import learn_priors
    from mtmc3d.sim.config import SimConfig
    from mtmc3d.sim.generate import generate_scene

    root_ctx = tempfile.TemporaryDirectory(prefix="bench-ablation-")
    root = Path(args.keep) if args.keep else Path(root_ctx.name)
    cfg = PipelineConfig().with_overrides({"lift.segmenter": args.segmenter})
    per_seed: list[tuple[int, list[dict], dict[str, float]]] = []
    for seed in args.seeds:
        t0 = time.perf_counter()
        train_cfg = SimConfig(seed=seed + 1000, num_cameras=2, num_frames=300, width=320, height=180,
                              num_agents=args.agents, room_x=24.0, room_y=16.0, video=False, detections=False,
                              workers=args.workers)
        scene_cfg = SimConfig(seed=seed, num_cameras=args.cameras, num_frames=args.frames, width=args.width,
                              height=args.height, num_agents=args.agents, room_x=24.0, room_y=16.0,
                              det_noise="medium", embeddings=True, keypoints=True, masks=args.segmenter == "oracle",
                              video=False, workers=args.workers)
        train, scene = root / f"train_{seed}", root / f"Warehouse_{seed:03d}"
        for path, sim_cfg in ((train, train_cfg), (scene, scene_cfg)):
            if not (args.keep and (path / "ground_truth.json").is_file()):
                generate_scene(path, sim_cfg)
        priors = learn_priors([train / "ground_truth.json"])
        t_sim = time.perf_counter() - t0
        rows = run_ablation(cfg, scene, root / f"rows_{seed}", scene_id=seed, priors=priors, progress=False,
                            rows=TABLE2_ROWS + BEYOND_ROWS)
        loc = {}
        for r in rows:
            res = score_submission(scene / "ground_truth.json", r["submission"], scene_id=seed, metric="location")
            loc[r["name"]] = 100 * res.final["HOTA"]
        gt_rows = score_submission(scene / "ground_truth.json", rows[-1]["submission"], scene_id=seed)
        weight = float(sum(gt_rows.scene_weights.values()))
        per_seed.append((seed, rows, {"weight": weight, **loc}))
        print(f"seed {seed}: simulated in {t_sim:.0f} s; tracking "
              + ", ".join(f"{r['name']} {r['seconds']:.0f} s" for r in rows))
        print(format_table(rows))
        print()
    total = sum(w["weight"] for _, _, w in per_seed)
    print(f"Table 2 on {len(per_seed)} simulated scene(s) ({args.cameras} cameras, {args.width}x{args.height}, "
          f"{args.frames} frames, {args.agents} agents, medium detection noise, segmenter {args.segmenter}):")
    print(f"| {'Method':<30} | " + " | ".join(f"{m:>6}" for m in METRICS) + " | HOTA (location) |")
    print("|---|" + "---|" * (len(METRICS) + 1))
    for k, row in enumerate(TABLE2_ROWS + BEYOND_ROWS):
        vals = {m: sum(w["weight"] * rows[k][m] for _, rows, w in per_seed) / total for m in METRICS}
        locv = sum(w["weight"] * w[row.name] for _, _, w in per_seed) / total
        print(f"| {row.name:<30} | " + " | ".join(f"{vals[m]:6.2f}" for m in METRICS) + f" | {locv:15.2f} |")
    root_ctx.cleanup()


if __name__ == "__main__":
    main()
