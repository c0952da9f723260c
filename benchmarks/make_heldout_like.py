"""Write held-out-like own scenes: the settings of the AIC25-format scenes we are measured on from outside.

    .venv/bin/python benchmarks/make_heldout_like.py OUT 11 12 13

Per seed S: ``OUT/Classic_0SS`` (5 cameras at 960x540, 600 frames, 18 agents in a 24 x 16 m room, medium
detection noise, a video per camera and no embeddings or keypoints, so appearance comes from the classic
descriptor), a ground-truth-only training scene ``OUT/ctrain_S`` (seed S + 1000, 2 cameras, 300 frames) and the
class priors learned from it, ``OUT/cpriors_S.json``. Scenes already there are kept. Then, per scene:

    mtmc3d track OUT/Classic_0SS --detections OUT/Classic_0SS/detections --priors OUT/cpriors_S.json -o S.txt --eval

docs/benchmarks/world.md ("classic 11-13") has the scores of seeds 11-13.
"""

from __future__ import annotations

import argparse
from pathlib import Path


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out", type=Path)
    ap.add_argument("seeds", type=int, nargs="+")
    ap.add_argument("--workers", type=int, default=1)
    args = ap.parse_args()

    from mtmc3d.lift.priors import learn_priors
    from mtmc3d.sim.config import SimConfig
    from mtmc3d.sim.generate import generate_scene

    for seed in args.seeds:
        train_cfg = SimConfig(seed=seed + 1000, num_cameras=2, num_frames=300, width=320, height=180, num_agents=18,
                              room_x=24.0, room_y=16.0, video=False, detections=False, workers=args.workers)
        scene_cfg = SimConfig(seed=seed, num_cameras=5, num_frames=600, width=960, height=540, num_agents=18,
                              room_x=24.0, room_y=16.0, det_noise="medium", embeddings=False, keypoints=False,
                              masks=False, video=True, workers=args.workers)
        train, scene = args.out / f"ctrain_{seed}", args.out / f"Classic_{seed:03d}"
        for path, cfg in ((train, train_cfg), (scene, scene_cfg)):
            if not (path / "ground_truth.json").is_file():
                generate_scene(path, cfg)
        learn_priors([train / "ground_truth.json"]).save(args.out / f"cpriors_{seed}.json")
        print(f"seed {seed}: {scene}", flush=True)


if __name__ == "__main__":
    main()
