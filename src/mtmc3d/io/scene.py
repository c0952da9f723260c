"""An AIC25 scene folder: calibration, ground truth, depth maps, videos, map, (simulator) masks.

Layout (docs/formats.md)::

    SCENE/calibration.json  ground_truth.json (absent in test scenes)  map.png
          depth_maps/<cam>.h5  videos/<cam>.mp4  [masks/<cam>.h5]  [detections/<cam>.txt ...]

Only calibration.json is required to open a scene; cameras without depth or video are reported by
:meth:`Scene.inspect`, and a stage that needs the missing file fails then with a clear error.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mtmc3d.core.errors import SceneFormatError
from mtmc3d.geometry.camera import Camera
from mtmc3d.io.calibration import MapInfo, read_calibration


def camera_sort_key(cam: str) -> tuple[int, str]:
    """``Camera`` < ``Camera_01`` < ``Camera_02`` < ... < ``Camera_10`` (numeric suffix order)."""
    m = re.search(r"(\d+)$", cam)
    return (int(m.group(1)) if m else -1, cam)


@dataclass
class Scene:
    root: Path
    cameras: dict[str, Camera]
    map_info: MapInfo | None
    calibration_warnings: list[str] = field(default_factory=list)

    @classmethod
    def open(cls, root: str | Path) -> Scene:
        root = Path(root)
        if not root.is_dir():
            raise SceneFormatError(f"{root}: scene folder not found")
        calib = root / "calibration.json"
        if not calib.is_file():
            raise SceneFormatError(f"{calib}: calibration file not found (every AIC25 scene has one)")
        c = read_calibration(calib)
        cams = {k: c.cameras[k] for k in sorted(c.cameras, key=camera_sort_key)}
        return cls(root=root, cameras=cams, map_info=c.map_info, calibration_warnings=list(c.warnings))

    @property
    def camera_ids(self) -> list[str]:
        return list(self.cameras)

    @property
    def gt_path(self) -> Path:
        return self.root / "ground_truth.json"

    @property
    def has_gt(self) -> bool:
        return self.gt_path.is_file()

    def depth_path(self, cam: str) -> Path:
        return self.root / "depth_maps" / f"{cam}.h5"

    def video_path(self, cam: str) -> Path:
        return self.root / "videos" / f"{cam}.mp4"

    def masks_path(self, cam: str) -> Path:
        return self.root / "masks" / f"{cam}.h5"

    @property
    def map_path(self) -> Path:
        return self.root / "map.png"

    def detections_dir(self) -> Path:
        return self.root / "detections"

    def read_map(self) -> Any:
        """map.png as an RGB uint8 array, or None when absent."""
        import cv2

        if not self.map_path.is_file():
            return None
        img = cv2.imread(str(self.map_path), cv2.IMREAD_COLOR)
        if img is None:
            raise SceneFormatError(f"{self.map_path}: cannot decode map image")
        return cv2.cvtColor(img, cv2.COLOR_BGR2RGB)

    # ------------------------------------------------------------------------------------------ inspection
    def inspect(self, read_gt: bool = True) -> dict[str, Any]:
        """A JSON-able description of the scene and every inconsistency found (see ``mtmc3d inspect``)."""
        from mtmc3d.core.types import CLASS_NAMES
        from mtmc3d.io.depth import DepthReader
        from mtmc3d.io.video import VideoReader

        problems: list[str] = list(self.calibration_warnings)
        cams_out = []
        for cid, cam in self.cameras.items():
            entry: dict[str, Any] = {"id": cid, "width": cam.width, "height": cam.height, "fps": cam.fps,
                                     "position": [round(float(v), 3) for v in cam.centre],
                                     "has_depth": False, "depth_frames": 0, "has_video": False, "video_frames": 0}
            if self.depth_path(cid).is_file():
                try:
                    with DepthReader(self.depth_path(cid), cid) as d:
                        entry["has_depth"] = True
                        entry["depth_frames"] = len(d.frames)
                        if d.frames:
                            shape = d.shape(d.frames[0])
                            if shape != (cam.height, cam.width):
                                problems.append(f"camera {cid}: depth frames are {shape[1]}x{shape[0]}, "
                                                f"calibration says {cam.width}x{cam.height}")
                except SceneFormatError as exc:
                    problems.append(str(exc))
            else:
                problems.append(f"camera {cid}: no depth file {self.depth_path(cid)}")
            if self.video_path(cid).is_file():
                try:
                    with VideoReader(self.video_path(cid)) as v:
                        entry["has_video"] = True
                        entry["video_frames"] = v.frame_count
                        if v.size != (cam.width, cam.height):
                            problems.append(f"camera {cid}: video is {v.size[0]}x{v.size[1]}, "
                                            f"calibration says {cam.width}x{cam.height}")
                except SceneFormatError as exc:
                    problems.append(str(exc))
            else:
                problems.append(f"camera {cid}: no video file {self.video_path(cid)}")
            cams_out.append(entry)
        out: dict[str, Any] = {"scene": str(self.root), "cameras": cams_out, "gt_frames": 0, "gt_rows": 0,
                               "objects_per_class": {}, "problems": problems,
                               "map": self.map_path.is_file()}
        if read_gt and self.has_gt:
            from mtmc3d.io.ground_truth import iter_ground_truth

            ids_per_class: dict[int, set[int]] = {}
            n_frames = n_rows = 0
            unknown_cams: set[str] = set()
            for _, fr in iter_ground_truth(self.gt_path):
                n_frames += 1
                n_rows += len(fr.boxes)
                for c, i in zip(fr.boxes.class_id.tolist(), fr.boxes.track_id.tolist(), strict=True):
                    ids_per_class.setdefault(c, set()).add(i)
                unknown_cams.update(set(fr.visible) - set(self.cameras))
            out["gt_frames"] = n_frames
            out["gt_rows"] = n_rows
            out["objects_per_class"] = {CLASS_NAMES[c]: len(s) for c, s in sorted(ids_per_class.items())}
            for c in cams_out:
                for kind in ("depth", "video"):
                    n = c[f"{kind}_frames"]
                    if c[f"has_{kind}"] and n < n_frames:
                        problems.append(f"camera {c['id']}: {n} {kind} frames but {n_frames} GT frames")
            for cam in sorted(unknown_cams):
                problems.append(f"ground truth names camera {cam} which is not in calibration.json")
        elif not self.has_gt:
            problems.append("no ground_truth.json (a test scene?)")
        return out
