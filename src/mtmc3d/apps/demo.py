"""The demo: simulate a small warehouse, learn class priors, run the paper's ablation, write a report.

Everything runs offline on a fresh install:

1. a short *training* scene (ground truth only) from which the class priors are learned, as the paper takes
   class means from the training set (``mtmc3d priors``);
2. the *demo* scene: 4 cameras, simulated detections with medium noise, simulated ReID embeddings and
   keypoints, depth maps and videos;
3. the four rows of the paper's Table 2 (``mtmc3d ablate``), scored with the official AIC25 3D HOTA and the
   centre-distance location variant;
4. ``report.html`` with the metrics, the per-class scores and HOTA(alpha) curves of the full system, a
   bird's-eye plot GT vs prediction (prediction coloured by matched GT object, id switches and teleports
   marked), an animated bird's-eye preview, every camera's frame with the projected 3D boxes, the nested
   stage timings and the configuration as TOML (each row as ``--set`` options, the default system as a
   ``--config`` file); ``bev.mp4`` (H.264, linked) when an encoder is installed (``mtmc3d[video]``).

The scene id is the one rule of every command (:func:`mtmc3d.commands.common.scene_id_of`: the demo's folder
``scene`` ends in no number, so 0), so ``mtmc3d track`` / ``eval`` on ``OUT/scene`` agree with the demo.
``quick=True`` is a smoke test: one object of most classes, so HOTA = DetA = AssA per class and the rows'
order is noise, which it says.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

# Every class appears at least twice in both scenes: the official score is a per-class mean, so a class with
# one object would swing the demo's numbers with that object's luck, and priors need each class once.
TRAIN_SCENE: dict[str, Any] = {
    "num_cameras": 2, "num_frames": 300, "width": 320, "height": 180, "class_counts": (6, 2, 2, 2, 2, 2),
    "room_x": 24.0, "room_y": 16.0, "video": False, "detections": False, "masks": False,
    "embeddings": False, "keypoints": False,
}
DEMO_SCENE: dict[str, Any] = {
    "num_cameras": 4, "num_frames": 240, "width": 640, "height": 360, "class_counts": (8, 2, 2, 2, 2, 2),
    "room_x": 24.0, "room_y": 16.0, "video": True, "detections": True, "masks": False,
    "embeddings": True, "keypoints": True, "det_noise": "medium",
}
QUICK_SCENE: dict[str, Any] = {**DEMO_SCENE, "num_cameras": 3, "num_frames": 60, "width": 480, "height": 270,
                               "class_counts": (3, 1, 1, 1, 1, 1)}
QUICK_TRAIN: dict[str, Any] = {**TRAIN_SCENE, "num_frames": 90}
QUICK_NOTE = ("--quick is a smoke test, not a measurement: with one object of most classes each class's HOTA, "
              "DetA and AssA are that object's luck, so the rows need not keep the paper's order (run "
              "`mtmc3d demo` without --quick for the real table)")


def config_sections(rows: Any, cfg: Any) -> tuple[str, str]:
    """The report's configuration texts: one line of ``--set`` options per ablation row (values in TOML, as
    ``--set`` reads them back) and ``cfg`` as a TOML file that ``--config`` loads."""
    from mtmc3d.config import override_text, to_toml

    settings = "\n".join(f"{row.name}: " + " ".join(f"--set {override_text(k, v)}" for k, v in row.overrides.items())
                         for row in rows)
    return settings, to_toml(cfg, comments=False)


def _warm_kernels() -> None:
    """Compile the lift stage's numba kernels into numba's on-disk cache (a worker process of the demo)."""
    from mtmc3d.lift import kernels, observe_kernels

    try:
        if kernels.usable("auto"):
            observe_kernels.usable("auto")
    except Exception:  # the tracking rows report any failure themselves
        pass


def run_demo(out_dir: str | Path, *, seed: int = 3, quick: bool = False, workers: int = 2,
             progress: bool | None = None, log: Callable[[str], None] = print) -> Path:
    """Run the demo into ``out_dir`` and return the path of ``report.html``."""
    import json

    from mtmc3d.apps.ablation import BEYOND_ROWS, METRICS, TABLE2_ROWS, format_table, run_ablation
    from mtmc3d.config import PipelineConfig
    from mtmc3d.core.types import CLASS_NAMES
    from mtmc3d.eval.aic25 import ALPHAS, load_ground_truth_table
    from mtmc3d.eval.scoring import score_submission
    from mtmc3d.io.atomic import atomic_write
    from mtmc3d.io.scene import Scene
    from mtmc3d.io.sceneid import scene_id_of, scene_id_story
    from mtmc3d.io.submission import read_submission
    from mtmc3d.io.video import find_ffmpeg
    from mtmc3d.lift.priors import learn_priors
    from mtmc3d.sim.config import SimConfig
    from mtmc3d.sim.generate import generate_scene
    from mtmc3d.viz.bev import bev_video
    from mtmc3d.viz.config import VizConfig
    from mtmc3d.viz.report import Section, scene_figures, write_report

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    t_start = time.perf_counter()
    warm = None
    if workers > 1:  # the row workers would each compile the kernels at once: compile them once, beside the sim
        from multiprocessing import get_context

        from mtmc3d.lift.kernels import HAVE_NUMBA

        if HAVE_NUMBA:
            warm = get_context("spawn").Process(target=_warm_kernels, daemon=True)
            warm.start()
    train_cfg = SimConfig(**(QUICK_TRAIN if quick else TRAIN_SCENE), seed=seed + 1000, workers=workers)
    scene_cfg = SimConfig(**(QUICK_SCENE if quick else DEMO_SCENE), seed=seed, workers=workers)

    log(f"[1/4] simulating a training scene ({train_cfg.num_cameras} cameras, {train_cfg.num_frames} frames, "
        "ground truth only) and learning class priors")
    train_dir = generate_scene(out / "train_scene", train_cfg)
    priors = learn_priors([train_dir / "ground_truth.json"])
    priors.save(out / "priors.json")

    if quick:
        log(f"note: {QUICK_NOTE}")
    log(f"[2/4] simulating the demo scene ({scene_cfg.num_cameras} cameras x {scene_cfg.num_frames} frames at "
        f"{scene_cfg.width}x{scene_cfg.height}, {sum(scene_cfg.class_counts)} agents, detections with "
        f"{scene_cfg.det_noise} noise)")
    scene_dir = generate_scene(out / "scene", scene_cfg)
    t_sim = time.perf_counter() - t_start
    scene_id = scene_id_of(scene_dir, None)
    gt_path = scene_dir / "ground_truth.json"
    gt = load_ground_truth_table(gt_path, scene_id)
    n_objects = len(set(zip(gt.class_id.tolist(), gt.object_id.tolist(), strict=True)))
    unseen = sum(scene_cfg.class_counts) - n_objects
    log(f"      ground truth: {n_objects} objects" + (f" (the other {unseen} agents are never seen well enough "
        "by a camera to be in it)" if unseen > 0 else "") + f"; {scene_id_story(scene_dir, None)}")

    if warm is not None:
        warm.join()
    log("[3/4] tracking: the paper's ablation rows (Table 2), then the default system's additions one by one")
    cfg = PipelineConfig()

    width = max(len(r.name) for r in TABLE2_ROWS + BEYOND_ROWS)  # the scores in one column

    def show(row: dict[str, Any]) -> None:
        log(f"      {row['name']:<{width}} HOTA={row['HOTA']:.2f} DetA={row['DetA']:.2f} AssA={row['AssA']:.2f} "
            f"LocA={row['LocA']:.2f} ({row['seconds']:.1f} s)")

    rows = run_ablation(cfg, scene_dir, out / "rows", scene_id=scene_id, priors=priors, progress=progress,
                        on_row=show, rows=TABLE2_ROWS + BEYOND_ROWS, workers=workers)
    for r in rows:  # the 2D-MTMC view of each row (paper Table 1 scores ground positions)
        loc = score_submission(gt_path, r["submission"], scene_id=scene_id, metric="location")
        r["HOTA (location)"] = 100.0 * loc.final["HOTA"]
    final = rows[-1]  # the default system
    res = score_submission(gt_path, final["submission"], scene_id=scene_id)

    log("[4/4] writing the report")
    scene = Scene.open(scene_dir)
    pred = read_submission(final["submission"])
    for stale in out.glob("frame_*.png"):  # figures of an earlier run into the same folder
        stale.unlink()
    for stale in ("bev.mp4",):
        (out / stale).unlink(missing_ok=True)
    images = scene_figures(out, scene, pred, gt)
    video_links = []
    if find_ffmpeg() is not None:  # a browser-playable H.264 bird's-eye video of the whole run
        video_links = [("bird's-eye video (H.264)", bev_video(scene, pred, out / "bev.mp4", gt=gt,
                                                               config=VizConfig(video_codec="h264")))]
    alphas = [float(a) for a in ALPHAS]
    curves = {CLASS_NAMES[c]: {k: [100.0 * x for x in v] for k, v in cv.items()}
              for (_, c), cv in sorted(res.curves.items())}
    per_class = {CLASS_NAMES[c]: {m: 100.0 * v[m] for m in (*METRICS, "IDF1", "MOTA")} | {
        "GT rows": int(v.get("GT_rows", 0)), "pred rows": int(v.get("pred_rows", 0))}
        for (_, c), v in sorted(res.per_class.items())}
    timings = {k: v for k, v in final["timings"]["seconds"].items()}
    n_frames = final["timings"]["frames"]
    table_rows = [{"name": r["name"], **{m: r[m] for m in METRICS}, "HOTA (location)": r["HOTA (location)"],
                   "seconds": r["seconds"]} for r in rows]
    settings, default_toml = config_sections(TABLE2_ROWS + BEYOND_ROWS, cfg)
    about = (("" if not quick else f"{QUICK_NOTE}.\n")
             + f"Simulated warehouse: {scene_cfg.num_cameras} cameras at {scene_cfg.width}x{scene_cfg.height}, "
             f"{scene_cfg.num_frames} frames, {n_objects} objects of all classes in the ground truth (scene id "
             f"{scene_id}); detections with "
             f"{scene_cfg.det_noise} noise, simulated ReID embeddings and keypoints; class priors learned from a "
             f"separate training scene (seed {train_cfg.seed}). Scores are the official AIC25 protocol (rotated "
             "3D IoU HOTA); 'HOTA (location)' uses the centre-distance similarity max(0, 1 - d / 2 m).\n"
             "The first four rows are the paper's Table 2 (variants of the 'paper' preset); each later row "
             "switches on one more component of the default system, and the last row is the default "
             "configuration, shown in the per-class table and figures. Each row is a plain configuration "
             "variant (below: its --set options).\n"
             f"Simulation took {t_sim:.0f} s; the full system tracked {n_frames} frames in "
             f"{final['seconds']:.1f} s ({n_frames / max(final['seconds'], 1e-9):.1f} frames/s).")
    report = write_report(
        out, title="mtmc3d demo", subtitle="online 3D multi-camera tracking with late 3D aggregation",
        metrics_rows=table_rows, per_class=per_class, timings=timings, images=images,
        extra_sections=[
            Section("About this run", about),
            Section("Each row as options of mtmc3d track SCENE (values in TOML, as --set reads them)", pre=settings),
            Section("Configuration of the default system (TOML: save it and pass --config FILE)",
                    pre=default_toml)],
        alpha_curves=(alphas, curves),
        links=[("submission of the default system", final["submission"]), *video_links,
               ("class priors", out / "priors.json"), ("scene", scene_dir)])
    with atomic_write(out / "ablation.json") as fh:
        json.dump({"rows": [{k: r[k] for k in ("name", *METRICS, "HOTA (location)", "submission")}
                            for r in rows]}, fh, indent=1)
    counters = final["timings"]["counters"]
    if counters:
        log("counters of the default system: " + ", ".join(f"{k}={v}" for k, v in sorted(counters.items())))
    log("")
    if quick:
        log(f"note: {QUICK_NOTE}")
    log(format_table(rows))
    log(f"\nreport: {report.resolve()}  ({time.perf_counter() - t_start:.0f} s in all)")
    return report
