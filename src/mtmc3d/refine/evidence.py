"""Per-track evidence the online run can save beside its submission, for the offline pass (:mod:`mtmc3d.refine`).

The submission holds the output boxes only; the offline pass also wants to know, per output row, whether a
camera saw the object or the track state coasted it, how many and which cameras saw it, and per track what
it looked like at its start and its end. :class:`EvidenceWriter` is an ``on_frame`` hook of
:meth:`mtmc3d.pipeline.Pipeline.run`: it only reads the frame's :class:`~mtmc3d.pipeline.FrameOutput`, so the
submission is byte-identical with and without it (tested).

Two files, both written atomically when the run ends:

* ``EVIDENCE`` (text, streamed): a header ``# mtmc3d evidence 1 cameras=Camera,Camera_01,...`` then one line per
  output box, ``frame object_id class_id observed views cameras score``: ``observed`` 1 when the box came
  from this frame's detections (0: coasted by the track state), ``views`` the number of cameras that saw it,
  ``cameras`` a bit mask over the header's camera order, ``score`` the box's score.
* ``EVIDENCE.npz`` (when the detections carry embeddings): per track ``object_id``, ``count`` (frames with an
  embedding), ``head`` (the L2-normalised mean of its first :data:`HEAD_FRAMES` frames' view embeddings) and
  ``tail`` (an exponential moving average of its latest frames, momentum :data:`TAIL_MOMENTUM`), float32.

Cost: O(B + M) per frame for B output boxes and M associated views; memory O(T * D) for T tracks with
D-dimensional embeddings, whatever the sequence length.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from mtmc3d.core.errors import SceneFormatError
from mtmc3d.core.types import NUM_CLASSES
from mtmc3d.io.atomic import AtomicOutput, atomic_write

MAGIC = "# mtmc3d evidence 1"
FIELDS = ("frame", "object_id", "class_id", "observed", "views", "cameras", "score")
HEAD_FRAMES = 15
TAIL_MOMENTUM = 0.9


def appearance_path(path: str | Path) -> Path:
    """The appearance file beside an evidence file (``EVIDENCE.npz``)."""
    p = Path(path)
    return p.with_name(p.name + ".npz")


def default_evidence_path(submission: str | Path) -> Path:
    """Where ``track --offline`` / ``--evidence`` without a path put the evidence: ``SUBMISSION.evidence``."""
    p = Path(submission)
    return p.with_name(p.name + ".evidence")


class EvidenceWriter(AtomicOutput):
    """Streams a run's evidence (see module docstring); an ``on_frame`` hook of ``Pipeline.run``."""

    def __init__(self, path: str | Path, camera_ids: tuple[str, ...] | list[str]):
        self.path = Path(path)
        self.camera_ids = tuple(camera_ids)
        if len(self.camera_ids) > 62:
            raise SceneFormatError(f"{self.path}: evidence holds at most 62 cameras (got {len(self.camera_ids)})")
        self._atomic = atomic_write(self.path)
        self._fh = self._atomic.__enter__()
        self._fh.write(f"{MAGIC} cameras={','.join(self.camera_ids)}\n")
        self.rows = 0
        # per-track appearance, struct of arrays grown on demand (object id -> slot)
        self._slot: dict[int, int] = {}
        self._count = np.zeros(0, dtype=np.int64)
        self._head = np.zeros((0, 0), dtype=np.float64)
        self._tail = np.zeros((0, 0), dtype=np.float64)

    def __call__(self, res: Any) -> None:
        boxes, mf = res.boxes, res.mtmc
        if len(boxes) == 0:
            return
        nt = len(mf)
        gid_of = np.asarray(mf.track_id, dtype=np.int64)
        # per mtmc track: camera bit mask and number of views
        mask = np.zeros(nt, dtype=np.int64)
        np.bitwise_or.at(mask, mf.member_track, np.left_shift(1, mf.member_camera.astype(np.int64)))
        views = np.bincount(mf.member_track, minlength=nt)
        order = np.argsort(gid_of, kind="stable")
        pos = np.searchsorted(gid_of[order], boxes.track_id) if nt else np.zeros(len(boxes), dtype=np.int64)
        pos = np.minimum(pos, max(nt - 1, 0))
        hit = (gid_of[order[pos]] == boxes.track_id) if nt else np.zeros(len(boxes), dtype=bool)
        k = order[pos]
        b_views = np.where(hit, views[k] if nt else 0, 0)
        b_mask = np.where(hit, mask[k] if nt else 0, 0)
        srt = np.lexsort((boxes.track_id, boxes.class_id))
        lines = [f"{res.frame} {int(boxes.track_id[i])} {int(boxes.class_id[i])} {int(hit[i])} {int(b_views[i])} "
                 f"{int(b_mask[i])} {float(boxes.score[i]):.4f}\n" for i in srt.tolist()]
        self._fh.write("".join(lines))
        self.rows += len(lines)
        self._appearance(res, gid_of)

    def _appearance(self, res: Any, gid_of: npt.NDArray[np.int64]) -> None:
        mf = res.mtmc
        if len(mf.member_track) == 0:
            return
        embs, tracks = [], []
        for c, cam in enumerate(mf.camera_ids):
            sel = mf.member_camera == c
            if not sel.any():
                continue
            det = res.tracked.get(cam)
            if det is None or det.embedding is None:
                return  # no appearance in this run
            embs.append(det.embedding[mf.member_row[sel]].astype(np.float64))
            tracks.append(mf.member_track[sel])
        e, t = np.concatenate(embs), np.concatenate(tracks)
        e /= np.maximum(np.linalg.norm(e, axis=1, keepdims=True), 1e-12)
        nt, d = len(mf), e.shape[1]
        mean = np.zeros((nt, d))
        np.add.at(mean, t, e)
        has = np.bincount(t, minlength=nt) > 0
        mean /= np.maximum(np.linalg.norm(mean, axis=1, keepdims=True), 1e-12)
        slots = np.array([self._slot_of(int(g), d) for g in gid_of[has].tolist()], dtype=np.int64)
        m = mean[has]
        c = self._count[slots]
        w = (c < HEAD_FRAMES)[:, None]
        self._head[slots] += np.where(w, m, 0.0)
        first = (c == 0)[:, None]
        self._tail[slots] = np.where(first, m, TAIL_MOMENTUM * self._tail[slots] + (1 - TAIL_MOMENTUM) * m)
        self._count[slots] = c + 1

    def _slot_of(self, gid: int, dim: int) -> int:
        s = self._slot.get(gid)
        if s is not None:
            return s
        if self._head.shape[1] != dim:
            if self._head.shape[0]:
                raise SceneFormatError(f"{self.path}: embedding dimension changed from {self._head.shape[1]} "
                                       f"to {dim}")
            self._head = np.zeros((0, dim))
            self._tail = np.zeros((0, dim))
        s = len(self._slot)
        if s >= self._count.shape[0]:  # grow by doubling (amortised O(1) per track)
            cap = max(16, 2 * self._count.shape[0])
            self._count = np.concatenate([self._count, np.zeros(cap - self._count.shape[0], dtype=np.int64)])
            pad = np.zeros((cap - self._head.shape[0], dim))
            self._head = np.concatenate([self._head, pad])
            self._tail = np.concatenate([self._tail, pad])
        self._slot[gid] = s
        return s

    def _release(self) -> None:
        self._fh.flush()
        n = len(self._slot)
        if n:
            ids = np.fromiter(self._slot.keys(), dtype=np.int64, count=n)
            slots = np.fromiter(self._slot.values(), dtype=np.int64, count=n)
            order = np.argsort(ids)
            ids, slots = ids[order], slots[order]

            def unit(a: np.ndarray) -> np.ndarray:
                return (a / np.maximum(np.linalg.norm(a, axis=1, keepdims=True), 1e-12)).astype(np.float32)

            with atomic_write(appearance_path(self.path), "wb") as fh:
                np.savez(fh, object_id=ids, count=self._count[slots], head=unit(self._head[slots]),
                         tail=unit(self._tail[slots]))
        self._atomic.__exit__(None, None, None)
        self._atomic = _Done()

    def close(self, ok: bool = True) -> None:
        if ok:
            self._release()
            return
        super().close(ok=False)


class _Done:
    def __exit__(self, *exc: object) -> None:
        return None


def read_header(path: str | Path) -> tuple[str, ...]:
    """The camera ids of an evidence file's header line (raises naming the file when it is not one)."""
    p = Path(path)
    try:
        with open(p, encoding="utf-8") as fh:
            first = fh.readline()
    except (OSError, UnicodeDecodeError) as exc:
        raise SceneFormatError(f"{p}: cannot read evidence ({exc})") from None
    if not first.startswith(MAGIC):
        raise SceneFormatError(f"{p}: line 1: not an mtmc3d evidence file (expected {MAGIC!r})")
    _, _, cams = first.partition("cameras=")
    return tuple(c for c in cams.strip().split(",") if c)


def parse_evidence_block(text: str, path: str | Path, first_line: int = 1) -> npt.NDArray[np.float64]:
    """(N, 7) rows (:data:`FIELDS`) of a block of evidence text whose first line is ``first_line`` of the file
    (the header is skipped as a comment); bad input raises naming file, line and field."""
    from mtmc3d.io.textrows import split_rows, to_matrix

    rows, lines = split_rows(text, str(path), FIELDS, str.split, "space-separated", comments=True)
    lines = [ln + first_line - 1 for ln in lines]
    if not rows:
        return np.zeros((0, len(FIELDS)))
    m = to_matrix(rows, lines, str(path), FIELDS)
    ints = m[:, :6]
    bad = (ints != np.round(ints)) | (ints < 0) | ~np.isfinite(ints)
    bad[:, 3] |= ~np.isin(ints[:, 3], (0, 1))
    bad[:, 2] |= ints[:, 2] >= NUM_CLASSES
    if bad.any():
        r, c = (int(v) for v in np.argwhere(bad)[0])
        want = "0 or 1" if c == 3 else ("a class id" if c == 2 else "a non-negative integer")
        raise SceneFormatError(f"{path}: line {lines[r]}: field {FIELDS[c]!r}: expected {want} (got {rows[r][c]!r})")
    if not np.isfinite(m[:, 6]).all():
        r = int(np.flatnonzero(~np.isfinite(m[:, 6]))[0])
        raise SceneFormatError(f"{path}: line {lines[r]}: field 'score': not a finite number (got {rows[r][6]!r})")
    return m


def read_appearance(path: str | Path) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.float32],
                                               npt.NDArray[np.float32]]:
    """``(object_id (A,), head (A, D), tail (A, D))`` of the appearance file beside evidence ``path``; A = 0
    when there is none (a run without embeddings)."""
    app = appearance_path(path)
    if not app.is_file():
        return np.zeros(0, dtype=np.int64), np.zeros((0, 0), np.float32), np.zeros((0, 0), np.float32)
    try:
        with np.load(app) as z:
            aid, head, tail = z["object_id"].astype(np.int64), z["head"], z["tail"]
    except (OSError, ValueError, KeyError) as exc:
        raise SceneFormatError(f"{app}: not an evidence appearance file ({exc})") from None
    if head.shape != tail.shape or head.ndim != 2 or head.shape[0] != aid.shape[0]:
        raise SceneFormatError(f"{app}: field 'head'/'tail': expected ({aid.shape[0]}, D) arrays, got "
                               f"{head.shape} and {tail.shape}")
    return aid, head.astype(np.float32), tail.astype(np.float32)
