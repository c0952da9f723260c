"""Fuzz test (issue 18): every reader, fed mutated real files, lets only the project's own errors escape.

The files are made once per module by the simulator (calibration, ground truth, detections with their
embedding and keypoint side files) and by the project's writers (a small depth file, a submission, the
default config as TOML). Hypothesis mutates their bytes (truncate, flip, insert, delete, replace a number by
a huge / negative / NaN / text value) or, for JSON, their structure (drop, duplicate or replace a value).
Any exception that is not a :class:`~mtmc3d.core.errors.Mtmc3dError` fails the test; the command line turns the
errors into one line and exit code 2.
"""

from __future__ import annotations

import io
import json
import re
import shutil
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mtmc3d.cli import main
from mtmc3d.config import load_config, to_toml
from mtmc3d.core.errors import ConfigError, Mtmc3dError, SceneFormatError
from mtmc3d.io.calibration import read_calibration
from mtmc3d.io.depth import DepthReader, DepthWriter
from mtmc3d.io.detstream import open_detections
from mtmc3d.io.ground_truth import read_ground_truth
from mtmc3d.io.motdet import read_detections
from mtmc3d.io.submission import format_submission, read_submission

FUZZ = settings(max_examples=40, deadline=None, derandomize=True,
                suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow,
                                       HealthCheck.data_too_large])

pytestmark = pytest.mark.slow  # the module's scene fixture takes seconds; `pytest -m 'not slow'` skips it

ROWS = 40  # detection rows kept (and side-file rows): small files, so mutations hit every part
GT_FRAMES = 3

WEIRD_NUMBERS = [b"1e400", b"-1e400", b"NaN", b"-Infinity", b"-5", b"-0", b"1e20", b"1.5", b"0",
                 b"99999999999999999999999", b"9223372036854775808", b"1" * 5000, b'"text"', b"true", b"null",
                 b"[]", b"{}", b"\xff\xfe", b"x"]
WEIRD_VALUES: list[Any] = [None, True, "x", "", -1, 0, 1e308, float("nan"), 10**30, 2**63, 10**400, -(10**400),
                           "1e400", "\x00", [], {}, [1, 2], {"a": 1}]
_NUMBER = re.compile(rb"-?\d+(?:\.\d+)?(?:[eE][-+]?\d+)?")


# ------------------------------------------------------------------------------------------- mutations
@st.composite
def mutated_bytes(draw: st.DrawFn, data: bytes, head: int = 0) -> bytes:
    """``data`` after 1-3 byte-level mutations; with ``head``, half of them fall in the first ``head`` bytes
    (a binary file's header: the ``.npy`` dict, the HDF5 superblock and root group)."""
    d = bytearray(data)
    for _ in range(draw(st.integers(1, 3))):
        if not d:
            break
        op = draw(st.sampled_from(["truncate", "flip", "insert", "delete", "number", "number"]))
        where = st.integers(0, len(d) - 1)
        i = draw(where | st.integers(0, min(head, len(d)) - 1) if head else where)
        if op == "truncate":
            d = d[:i]
        elif op == "flip":
            d[i] ^= 1 << draw(st.integers(0, 7))
        elif op == "insert":
            d[i:i] = draw(st.sampled_from(WEIRD_NUMBERS) | st.binary(min_size=1, max_size=4))
        elif op == "delete":
            del d[i:i + draw(st.integers(1, 32))]
        else:
            numbers = list(_NUMBER.finditer(bytes(d)))
            if numbers:
                m = numbers[draw(st.integers(0, len(numbers) - 1))]
                d[m.start():m.end()] = draw(st.sampled_from(WEIRD_NUMBERS))
    return bytes(d)


def _containers(x: Any, acc: list[Any]) -> list[Any]:
    if isinstance(x, dict):
        acc.append(x)
        for v in x.values():
            _containers(v, acc)
    elif isinstance(x, list):
        acc.append(x)
        for v in x:
            _containers(v, acc)
    return acc


@st.composite
def mutated_json(draw: st.DrawFn, data: bytes) -> bytes:
    """``data`` (a JSON document) with 1-3 keys or items dropped, duplicated or replaced by odd values."""
    doc = json.loads(data)
    for _ in range(draw(st.integers(1, 3))):
        cs = [c for c in _containers(doc, []) if c]
        if not cs:
            break
        c = cs[draw(st.integers(0, len(cs) - 1))]
        op = draw(st.sampled_from(["drop", "duplicate", "replace", "replace"]))
        if isinstance(c, dict):
            k = draw(st.sampled_from(sorted(c)))
            if op == "drop":
                del c[k]
            elif op == "duplicate":  # JSON keeps the last of two equal keys: a second, odd value
                c[k + " "] = c[k]
            else:
                c[k] = draw(st.sampled_from(WEIRD_VALUES))
        else:
            i = draw(st.integers(0, len(c) - 1))
            if op == "drop":
                del c[i]
            elif op == "duplicate":
                c.insert(i, c[i])
            else:
                c[i] = draw(st.sampled_from(WEIRD_VALUES))
    return json.dumps(doc).encode()


def only_own_errors(fn: Callable[[], Any]) -> None:
    """Run ``fn``; an :class:`Mtmc3dError` is a good outcome, any other exception fails the test."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # readers may warn (calibration inconsistencies): not the point here
        try:
            fn()
        except Mtmc3dError as exc:
            assert str(exc), "errors must say what is wrong"


# ------------------------------------------------------------------------------------------- real files
def _npy(a: np.ndarray) -> bytes:
    buf = io.BytesIO()
    np.save(buf, a, allow_pickle=False)
    return buf.getvalue()


class Files(dict):  # type: ignore[type-arg]
    """The inputs; a short repr, so that a failing example does not print every file."""

    def __repr__(self) -> str:
        return f"Files({', '.join(self)})"


@pytest.fixture(scope="module")
def real(tmp_path_factory: pytest.TempPathFactory) -> Files:
    """Small real inputs as bytes, plus a work folder."""
    from mtmc3d.sim.generate import generate_scene, preset_config

    root = tmp_path_factory.mktemp("fuzz")
    scene = generate_scene(root / "scene", preset_config("tiny"))
    gt_doc = json.loads((scene / "ground_truth.json").read_bytes())
    gt_small = {k: gt_doc[k] for k in list(gt_doc)[:GT_FRAMES]}
    dets = scene / "detections"
    lines = (dets / "Camera.txt").read_bytes().splitlines(keepends=True)[:ROWS]
    emb = np.load(dets / "Camera.emb.npy")[:ROWS]
    kpt = np.load(dets / "Camera.kpt.npy")[:ROWS]
    depth = root / "depth.h5"
    with DepthWriter(depth, chunk=16) as w:
        for f in range(2):
            w.write(f, (np.arange(32 * 48).reshape(32, 48) % 4000 + 100).astype(np.uint16))
    gt_table = read_ground_truth(scene / "ground_truth.json").to_table(3)
    work = root / "work"
    work.mkdir()
    return Files({
        "scene": scene, "work": work,
        "calibration": (scene / "calibration.json").read_bytes(),
        "ground_truth": json.dumps(gt_small).encode(),
        "detections": b"".join(lines), "emb": _npy(emb), "kpt": _npy(kpt),
        "depth": depth.read_bytes(),
        "submission": format_submission(gt_table[:60]).encode(),
        "config": to_toml(load_config(), comments=False).encode(),
    })


def _put(real: dict[str, Any], name: str, data: bytes) -> Path:
    p = real["work"] / name
    p.write_bytes(data)
    return p


def test_real_files_are_read(real: dict[str, Any]):
    """The unmutated inputs are valid (otherwise the fuzzing below would only exercise rejection)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        assert len(read_calibration(_put(real, "calibration.json", real["calibration"])).cameras) == 3
        assert len(read_ground_truth(_put(real, "gt.json", real["ground_truth"]))) == GT_FRAMES
    txt = _put(real, "Camera.txt", real["detections"])
    _put(real, "Camera.emb.npy", real["emb"])
    _put(real, "Camera.kpt.npy", real["kpt"])
    t = read_detections(txt)
    assert len(t) == ROWS and t.has_embeddings and t.has_keypoints
    with DepthReader(_put(real, "depth.h5", real["depth"])) as r:
        assert r.frames == [0, 1] and r.read(1).shape == (32, 48)
    assert len(read_submission(_put(real, "sub.txt", real["submission"]))) == 60
    load_config(_put(real, "config.toml", real["config"]))


# ------------------------------------------------------------------------------------------- readers
@FUZZ
@given(data=st.data())
def test_fuzz_calibration(real: dict[str, Any], data: st.DataObject):
    raw = data.draw(mutated_bytes(real["calibration"]) | mutated_json(real["calibration"]))
    p = _put(real, "calibration.json", raw)
    only_own_errors(lambda: read_calibration(p))


@FUZZ
@given(data=st.data())
def test_fuzz_ground_truth(real: dict[str, Any], data: st.DataObject):
    raw = data.draw(mutated_bytes(real["ground_truth"]) | mutated_json(real["ground_truth"]))
    p = _put(real, "gt.json", raw)
    only_own_errors(lambda: read_ground_truth(p))


def _read_all_detections(txt: Path, emb: Path | bool, kpt: Path | bool) -> None:
    read_detections(txt, emb=emb, kpt=kpt)
    stream = open_detections(txt, emb=emb, kpt=kpt, window=4)
    for f in stream.frames:
        stream.frame(f, with_ids=True)


@FUZZ
@given(data=st.data())
def test_fuzz_detection_text(real: dict[str, Any], data: st.DataObject):
    txt = _put(real, "Fuzz.txt", data.draw(mutated_bytes(real["detections"])))
    only_own_errors(lambda: _read_all_detections(txt, False, False))


@FUZZ
@given(data=st.data(), which=st.sampled_from(["emb", "kpt"]))
def test_fuzz_detection_side_files(real: dict[str, Any], data: st.DataObject, which: str):
    txt = _put(real, "Side.txt", real["detections"])
    side = _put(real, f"Side.{which}.npy", data.draw(mutated_bytes(real[which], head=128)))
    emb, kpt = (side, False) if which == "emb" else (False, side)
    only_own_errors(lambda: _read_all_detections(txt, emb, kpt))


@FUZZ
@given(data=st.data())
def test_fuzz_depth(real: dict[str, Any], data: st.DataObject):
    p = _put(real, "depth.h5", data.draw(mutated_bytes(real["depth"], head=2048)))

    def read() -> None:
        with DepthReader(p, camera="Camera") as r:
            for f in r.frames[:2]:
                assert f in r
                r.read(f)
                r.read(f, roi=(3, 2, 30, 20))
                r.read_regions(f, [[0.0, 0.0, 20.0, 20.0], [17.5, 5.0, 47.0, 31.0]])

    only_own_errors(read)


@FUZZ
@given(data=st.data())
def test_fuzz_submission(real: dict[str, Any], data: st.DataObject):
    p = _put(real, "sub.txt", data.draw(mutated_bytes(real["submission"])))
    only_own_errors(lambda: read_submission(p))


@FUZZ
@given(data=st.data())
def test_fuzz_config(real: dict[str, Any], data: st.DataObject):
    p = _put(real, "config.toml", data.draw(mutated_bytes(real["config"])))
    only_own_errors(lambda: load_config(p))


# ------------------------------------------------------------------------------------------- commands
def _cli(capsys: pytest.CaptureFixture[str], argv: list[str]) -> None:
    """``mtmc3d ARGV`` in-process: exit 0, exit 1 (``inspect``: problems found, said in one line) or exit 2 with
    one line on stderr; never a traceback."""
    capsys.readouterr()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        rc = main(argv)
    err = capsys.readouterr().err.strip()
    assert "Traceback" not in err, err
    assert rc in ((0, 1, 2) if argv[0] == "inspect" else (0, 2)), (rc, err)
    if rc == 1:
        assert err.endswith("problem(s) found in " + argv[1]) and len(err.splitlines()) == 1, err
    if rc == 2:
        assert len(err.splitlines()) == 1 and err.startswith(f"mtmc3d {argv[0]}: error: "), err


@pytest.fixture(scope="module")
def small_scene(real: dict[str, Any]) -> Path:
    """A scene folder with only calibration.json and ground_truth.json (``inspect`` reads both)."""
    root = real["work"] / "cli_scene"
    root.mkdir()
    shutil.copy(real["scene"] / "calibration.json", root)
    (root / "ground_truth.json").write_bytes(real["ground_truth"])
    return root


@settings(FUZZ, max_examples=30)
@given(data=st.data(), which=st.sampled_from(["calibration", "ground_truth"]))
def test_fuzz_inspect_command(real: dict[str, Any], small_scene: Path, capsys: pytest.CaptureFixture[str],
                              data: st.DataObject, which: str):
    good = real[which]
    (small_scene / f"{which}.json").write_bytes(data.draw(mutated_bytes(good) | mutated_json(good)))
    try:
        _cli(capsys, ["inspect", str(small_scene)])
    finally:
        (small_scene / f"{which}.json").write_bytes(good)


@settings(FUZZ, max_examples=30)
@given(data=st.data())
def test_fuzz_eval_command(real: dict[str, Any], small_scene: Path, capsys: pytest.CaptureFixture[str],
                           data: st.DataObject):
    pred = _put(real, "pred.txt", data.draw(mutated_bytes(real["submission"])))
    _cli(capsys, ["eval", "--gt", str(small_scene / "ground_truth.json"), "--scene-id", "3", "--pred", str(pred),
                  "--no-extra"])


# ------------------------------------------------------------------------------------------- regressions
# Plain tests for what the fuzzing above found escaping the readers (each was a traceback before).
BIG = 10**400  # a JSON / TOML integer too large for a float (OverflowError)
LONG = "1" * 5000  # more digits than int() converts from text (a plain ValueError, not a JSONDecodeError)


def _calibration_doc(real: Files) -> dict[str, Any]:
    return json.loads(real["calibration"])


@pytest.mark.parametrize(("edit", "field"), [
    (lambda s: s.__setitem__("intrinsicMatrix", [[BIG, 0, 1], [0, 1, 1], [0, 0, 1]]), "intrinsicMatrix"),
    (lambda s: s.__setitem__("scaleFactor", BIG), "scaleFactor"),
    (lambda s: s.__setitem__("coordinates", {"x": -BIG, "y": 0}), "coordinates.x"),
    (lambda s: s.__setitem__("attributes", 5), "attributes"),
    (lambda s: s.__setitem__("translationToGlobalCoordinates", 3), "translationToGlobalCoordinates"),
], ids=["matrix", "scale", "position", "attributes", "translation"])
def test_calibration_odd_values_name_camera_and_field(real: Files, edit: Callable[[dict[str, Any]], None],
                                                      field: str):
    doc = _calibration_doc(real)
    for sensor in doc["sensors"]:
        edit(sensor)
    p = _put(real, "calibration.json", json.dumps(doc).encode())
    with pytest.raises(SceneFormatError, match=rf"camera Camera: field '{field}'"):
        read_calibration(p)


def test_calibration_integer_of_5000_digits_is_malformed_json(real: Files):
    raw = real["calibration"].replace(b'"scaleFactor": 20.0', f'"scaleFactor": {LONG}'.encode(), 1)
    with pytest.raises(SceneFormatError, match="malformed JSON"):
        read_calibration(_put(real, "calibration.json", raw))


def test_ground_truth_huge_or_endless_numbers_name_the_field(real: Files):
    doc = json.loads(real["ground_truth"])
    doc["1"][0]["3d location"][0] = BIG
    with pytest.raises(SceneFormatError, match=r"frame 1: object 1: field '3d location': non-numeric"):
        read_ground_truth(_put(real, "gt.json", json.dumps(doc).encode()))
    raw = real["ground_truth"].replace(b'"object id": 1,', f'"object id": {LONG},'.encode(), 1)
    with pytest.raises(SceneFormatError, match="malformed JSON near character"):
        read_ground_truth(_put(real, "gt.json", raw))


def test_config_huge_integers_are_config_errors(real: Files):
    with pytest.raises(ConfigError, match="malformed TOML"):
        load_config(_put(real, "config.toml", f"[lift]\nvoxel_size = {LONG}\n".encode()))
    with pytest.raises(ConfigError, match=r"lift\.voxel_size: an integer of 401 digits is too large"):
        load_config(_put(real, "config.toml", f"[lift]\nvoxel_size = {BIG}\n".encode()))


def _npy_with_header(real: Files, header: bytes) -> bytes:
    """The embedding file with its header dict replaced (padded as numpy pads it)."""
    data = real["emb"]
    n = int.from_bytes(data[8:10], "little")  # format 1.0: header length after the magic
    header = header.ljust(n - 1) + b"\n"
    assert len(header) == n
    return data[:10] + header + data[10 + n:]


@pytest.mark.parametrize("header", [
    b"{'descr': '<f4', 'fortran_order': False, 'shape': (40, 64), ",  # unterminated dict: a TokenError
    b"{'descr': '<f4', 'fortran_order': False, 'shape': (40, 99999999999999999999), }",  # OverflowError
    b"{'descr': '<f4', 'fortran_order': False, 'shape': (40, -64), }",
    b"{'descr': '<f4', 'fortran_order': False, 'shape': (40, 65), }",  # more data than the file holds
], ids=["unterminated", "huge-shape", "negative-shape", "short"])
def test_side_file_with_damaged_header_names_the_file(real: Files, header: bytes):
    txt = _put(real, "Hdr.txt", real["detections"])
    emb = _put(real, "Hdr.emb.npy", _npy_with_header(real, header))
    with pytest.raises(SceneFormatError, match=r"Hdr\.emb\.npy"):
        read_detections(txt, emb=emb, kpt=False)
    with pytest.raises(SceneFormatError, match=r"Hdr\.emb\.npy"):
        open_detections(txt, emb=emb, kpt=False)
