"""Parity of our OC-SORT / Deep OC-SORT with boxmot's OcSort / DeepOcSort on one fixed detection stream.

    .venv/bin/python benchmarks/bench_boxmot_parity.py --boxmot-python /tmp/boxmot-venv/bin/python
    .venv/bin/python benchmarks/bench_boxmot_parity.py --boxmot-python ... --seeds 1 2 3 --frames 600

boxmot is never a dependency of mtmc3d (AGPL-3.0, and it pulls torch): install it in a venv of its own, e.g.
``python -m venv /tmp/boxmot-venv && /tmp/boxmot-venv/bin/pip install torch boxmot``, and name that
interpreter with ``--boxmot-python``. This script runs our trackers in this interpreter and boxmot's in that one
(a child process reading the stream from an ``.npz`` and writing its tracks back), so the two never share a
process or an import path.

The stream: :mod:`mtmc3d.sim.boxes2d` (one 1920x1080 camera, 30 persons / robots, occlusion, the sim's
"medium" detector model, look-alike ReID embeddings, ~1 false positive a frame), the same for both sides.
Both run the published reference settings (det_thresh 0.6, max_age 30, min_hits 3, IoU 0.3, delta_t 3,
inertia 0.2, IoU association, BYTE off; Deep OC-SORT w_emb 0.75, aw_param 0.5, alpha 0.95, CMC off: the
camera is static), classes tracked separately (boxmot ``per_class=True``), and our output rule as the
references' (``output_confirmed=False``). boxmot's DeepOcSort is given our embeddings, so no ReID model runs.

Reported per tracker: the share of output rows both emit (the same detection of the same frame; both keep
the input row index), of those the share whose ids agree under the best one-to-one id mapping, and 2D HOTA /
IDF1 / IDSW of each against the generator's ground truth (:func:`mtmc3d.sim.boxes2d.score_2d`).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import textwrap
from pathlib import Path

import numpy as np

from mtmc3d.core.types import Detections
from mtmc3d.eval.eval2d import rows, score_2d
from mtmc3d.sct import SCTConfig, make_tracker
from mtmc3d.sim.boxes2d import MovingBoxes, moving_boxes

W, H = 1920, 1080
REFERENCE = {"det_thresh": 0.6, "max_age": 30, "min_hits": 3, "iou_threshold": 0.3, "delta_t": 3, "inertia": 0.2,
             "asso_func": "iou", "use_byte": False}
DEEP = {"w_association_emb": 0.75, "aw_param": 0.5, "alpha_fixed_emb": 0.95}

# Runs in the boxmot interpreter: stream .npz in, {tracker: (frame, det_index, id) rows} .npz out.
_BOXMOT_SIDE = textwrap.dedent("""
    import json, sys
    import numpy as np
    import torch
    from boxmot.structures.detections import Detections
    from boxmot.structures.geometry import Boxes
    from boxmot.trackers.box.deepocsort.tracker import DeepOcSort
    from boxmot.trackers.box.ocsort.tracker import OcSort

    stream, out, ref, deep = sys.argv[1], sys.argv[2], json.loads(sys.argv[3]), json.loads(sys.argv[4])
    data = np.load(stream)
    frame_of, img = data["frame"], np.zeros((int(data["height"]), int(data["width"]), 3), np.uint8)
    common = {k: ref[k] for k in ("det_thresh", "max_age", "min_hits", "iou_threshold", "asso_func")}
    trackers = {"ocsort": OcSort(delta_t=ref["delta_t"], inertia=ref["inertia"], use_byte=ref["use_byte"],
                                 per_class=True, **common),
                "deepocsort": DeepOcSort(delta_t=ref["delta_t"], inertia=ref["inertia"], cmc_off=True,
                                         per_class=True, **deep, **common)}
    result = {}
    for name, trk in trackers.items():
        got = []
        for f in range(int(data["num_frames"])):
            sel = np.flatnonzero(frame_of == f)
            dets = Detections(geometry=Boxes(torch.as_tensor(data["xyxy"][sel], dtype=torch.float32)),
                              scores=torch.as_tensor(data["score"][sel], dtype=torch.float32),
                              class_ids=torch.as_tensor(data["class_id"][sel], dtype=torch.int64),
                              sample_id=str(f),
                              embeddings=torch.as_tensor(data["embedding"][sel], dtype=torch.float32)
                              if name == "deepocsort" else None)
            tr = trk.update(dets, img)
            idx = tr.detection_indices.numpy().astype(np.int64)
            ok = idx >= 0
            got.append(np.column_stack([np.full(int(ok.sum()), f), sel[idx[ok]], tr.track_ids.numpy()[ok]]))
        result[name] = np.concatenate(got).astype(np.int64) if got else np.zeros((0, 3), np.int64)
    np.savez(out, **result)
""")


def stream(seed: int, frames: int) -> tuple[dict[str, np.ndarray], np.ndarray]:
    """The detection stream as flat arrays (``frame`` per row) and the GT rows for :func:`score_2d`."""
    parts: dict[str, list[np.ndarray]] = {k: [] for k in ("frame", "xyxy", "score", "class_id", "embedding")}
    gt = []
    for f, fr in enumerate(moving_boxes(seed, MovingBoxes(num_frames=frames, width=W, height=H))):
        d = fr.detections
        parts["frame"].append(np.full(len(d), f))
        parts["xyxy"].append(d.xyxy)
        parts["score"].append(d.score)
        parts["class_id"].append(d.class_id)
        parts["embedding"].append(d.embedding.astype(np.float32))
        gt.append(rows(f, fr.gt_id, fr.gt_class, fr.gt_xyxy))
    flat = {k: np.concatenate(v) for k, v in parts.items()}
    for k in ("xyxy", "score"):  # boxmot holds boxes and scores as float32: give both sides the same values
        flat[k] = flat[k].astype(np.float32).astype(np.float64)
    flat.update(num_frames=np.array(frames), width=np.array(W), height=np.array(H))
    return flat, np.concatenate(gt)


def ours(data: dict[str, np.ndarray], method: str) -> np.ndarray:
    """(frame, row index in the stream, track id) of our tracker's output rows."""
    cfg = SCTConfig(method=method, output_confirmed=False, **REFERENCE,
                    **(DEEP if method == "deepocsort" else {}))
    trk = make_tracker(cfg)
    out = []
    for f in range(int(data["num_frames"])):
        sel = np.flatnonzero(data["frame"] == f)
        dets = Detections(xyxy=data["xyxy"][sel], score=data["score"][sel], class_id=data["class_id"][sel],
                          det_index=sel, embedding=data["embedding"][sel] if method == "deepocsort" else None)
        res = trk.update(dets)
        out.append(np.column_stack([np.full(len(res), f), res.det_index, res.track_id]))
    return np.concatenate(out).astype(np.int64)


def agreement(a: np.ndarray, b: np.ndarray) -> dict[str, float]:
    """Shares of common output rows and of id-consistent ones among them (best one-to-one id mapping)."""
    from scipy.optimize import linear_sum_assignment

    ka = {(int(f), int(i)): int(t) for f, i, t in a}
    kb = {(int(f), int(i)): int(t) for f, i, t in b}
    common = sorted(set(ka) & set(kb))
    if not common:
        return {"rows_ours": len(ka), "rows_boxmot": len(kb), "common": 0.0, "ids_agree": float("nan")}
    pa = np.array([ka[k] for k in common])
    pb = np.array([kb[k] for k in common])
    ua, ia = np.unique(pa, return_inverse=True)
    ub, ib = np.unique(pb, return_inverse=True)
    counts = np.zeros((ua.size, ub.size))
    np.add.at(counts, (ia, ib), 1)
    r, c = linear_sum_assignment(-counts)
    return {"rows_ours": len(ka), "rows_boxmot": len(kb), "common": len(common) / max(len(ka), len(kb)),
            "ids_agree": float(counts[r, c].sum() / len(common))}


def track_rows(data: dict[str, np.ndarray], out: np.ndarray) -> np.ndarray:
    f, i, t = out.T
    return np.column_stack([f, t, data["class_id"][i], data["xyxy"][i]])


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--boxmot-python", required=True, help="python of a venv with boxmot installed")
    ap.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3])
    ap.add_argument("--frames", type=int, default=600)
    ap.add_argument("--json", help="also write the numbers here")
    args = ap.parse_args(argv)
    table = []
    with tempfile.TemporaryDirectory() as tmp:
        for seed in args.seeds:
            data, gt = stream(seed, args.frames)
            np.savez(Path(tmp) / "stream.npz", **data)
            subprocess.run([args.boxmot_python, "-c", _BOXMOT_SIDE, str(Path(tmp) / "stream.npz"),
                            str(Path(tmp) / "boxmot.npz"), json.dumps(REFERENCE), json.dumps(DEEP)], check=True,
                           stdout=subprocess.DEVNULL)
            theirs = np.load(Path(tmp) / "boxmot.npz")
            for method in ("ocsort", "deepocsort"):
                mine = ours(data, method)
                row = {"seed": seed, "tracker": method, **agreement(mine, theirs[method])}
                for side, out in (("ours", mine), ("boxmot", theirs[method])):
                    s = score_2d(gt, track_rows(data, out))
                    row.update({f"HOTA {side}": 100 * s["HOTA"], f"IDF1 {side}": 100 * s["IDF1"],
                                f"IDSW {side}": int(s["IDSW"])})
                table.append(row)
    cols = ["seed", "tracker", "rows_ours", "rows_boxmot", "common", "ids_agree", "HOTA ours", "HOTA boxmot",
            "IDF1 ours", "IDF1 boxmot", "IDSW ours", "IDSW boxmot"]
    print("| " + " | ".join(cols) + " |")
    print("|" + "---|" * len(cols))
    for r in table:
        cells = [f"{100 * r[c]:.2f} %" if c in ("common", "ids_agree") else
                 f"{r[c]:.2f}" if isinstance(r[c], float) else str(r[c]) for c in cols]
        print("| " + " | ".join(cells) + " |")
    if args.json:
        Path(args.json).write_text(json.dumps(table, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
