"""Robustness of the whole system to generator choices the AIC25 format leaves free.

Each variant is a ``preset_config("small", ...)`` scene (seed 5, 300 frames, no masks) with the overrides
below, scored after learning the class priors from a separate training scene of the same settings (seed 11,
GT only); variants whose training scene differs say so. Prints one row per variant (official 3D HOTA /
DetA / AssA / LocA from ``mtmc3d track --eval``); results and findings: docs/benchmarks/robustness.md.

    python benchmarks/bench_robustness.py OUT_DIR [VARIANT ...]

A run of all variants takes about 15 minutes on the 2-core machine (scene generation dominates).
"""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path
from typing import Any

from mtmc3d.sim.generate import generate_scene, preset_config

BASE: dict[str, Any] = {"num_frames": 300, "masks": False}
VARIANTS: dict[str, dict[str, Any]] = {
    "ref": {},
    "heading_x": {"heading_axis": ("x",) * 6, "width": 1280, "height": 720, "num_cameras": 3},
    "ctl_720p_3cam": {"width": 1280, "height": 720, "num_cameras": 3},
    "heading_flip": {"heading_axis": ("x", "x", "y", "y", "x", "x")},
    "res_720p": {"width": 1280, "height": 720},
    "res_360p": {"width": 640, "height": 360},
    "no_emb_no_kpt": {"embeddings": False, "keypoints": False},
    "depth_noise_2pc": {"depth_noise": 0.02, "depth_hole_fraction": 0.1},
    "depth3_hard_det": {"depth_noise": 0.03, "depth_hole_fraction": 0.1, "det_noise": "hard"},
    "idle": {"idle_prob": 0.9, "idle_min_s": 5.0, "idle_max_s": 20.0},
    "rare_360p_6cam": {"class_counts": (8, 1, 1, 1, 1, 1), "num_cameras": 6, "width": 640, "height": 360},
    "missing_classes": {"class_counts": (8, 2, 1, 1, 1, 2)},
}
# training scenes that differ from the test settings (class missing from the training GT)
TRAIN_OVERRIDES: dict[str, dict[str, Any]] = {
    "rare_360p_6cam": {"class_counts": (8, 2, 2, 0, 2, 2)},      # no Transporter
    "missing_classes": {"class_counts": (8, 0, 2, 2, 2, 0)},     # no Forklift, no AgilityDigit
}
SCORE = re.compile(r"HOTA=([\d.]+) DetA=([\d.]+) AssA=([\d.]+) LocA=([\d.]+)")


def run_variant(out: Path, name: str) -> tuple[float, ...]:
    kw = {**BASE, **VARIANTS[name]}
    # folder names without digits: `mtmc3d track` takes the scene id from the digits of the folder name
    stem = re.sub(r"\d", lambda d: "abcdefghij"[int(d.group())], name)
    test, train = out / f"{stem}-test", out / f"{stem}-train"
    if not (train / "ground_truth.json").is_file():
        generate_scene(train, preset_config("small", seed=11, video=False, detections=False,
                                            **{**kw, **TRAIN_OVERRIDES.get(name, {})}))
    if not (test / "ground_truth.json").is_file():
        generate_scene(test, preset_config("small", seed=5, **kw))
    priors = out / f"{test.name}.priors.json"
    cli = [sys.executable, "-m", "mtmc3d.cli"]
    subprocess.run([*cli, "priors", str(train / "ground_truth.json"), "-o", str(priors)], check=True,
                   capture_output=True)
    res = subprocess.run([*cli, "track", str(test), "--no-progress", "--priors", str(priors), "-o",
                          str(out / f"{test.name}.txt"), "--eval"], check=True, capture_output=True, text=True)
    m = SCORE.search(res.stdout + res.stderr)
    if m is None:
        raise RuntimeError(f"{name}: no score in the track output:\n{res.stdout}\n{res.stderr}")
    return tuple(float(v) for v in m.groups())


def main(argv: list[str]) -> int:
    if not argv:
        print(__doc__)
        return 2
    out = Path(argv[0])
    out.mkdir(parents=True, exist_ok=True)
    names = argv[1:] or list(VARIANTS)
    print(f"{'variant':18s} {'HOTA':>6s} {'DetA':>6s} {'AssA':>6s} {'LocA':>6s}")
    for name in names:
        h, d, a, loc = run_variant(out, name)
        print(f"{name:18s} {h:6.2f} {d:6.2f} {a:6.2f} {loc:6.2f}", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
