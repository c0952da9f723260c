"""The scene id of a scene folder: the one rule of every command and of the library (track, ablate, batch,
demo, eval). Imports nothing heavy (the command line's ``--help`` reads it)."""

from __future__ import annotations

import re
from pathlib import Path

from mtmc3d.core.errors import ConfigError

# Largest scene id accepted: ids go through float64 in the submission reader, exact only below 2^53.
MAX_SCENE_ID = (1 << 53) - 1
# Scene id of a folder whose name does not end in a number (see scene_id_of).
DEFAULT_SCENE_ID = 0


def scene_id_of(scene: str | Path, given: int | None) -> int:
    """The scene id of a scene folder, the one rule of every command (track, ablate, batch, demo, eval):
    ``given`` (``--scene-id``) when set, else the number at the end of the folder's name (``Warehouse_017``
    -> 17), else :data:`DEFAULT_SCENE_ID`. ``scene`` may also be the folder's ``ground_truth.json``."""
    if given is not None:
        return given
    path = Path(scene).resolve()
    if path.suffix.lower() == ".json":
        path = path.parent
    name = path.name
    m = re.search(r"(\d+)$", name)
    if not m:
        return DEFAULT_SCENE_ID
    if len(m.group(1)) > 16 or int(m.group(1)) > MAX_SCENE_ID:
        raise ConfigError(f"{scene}: the number in the folder name {name!r} is too large for a scene id; "
                          "give one with --scene-id")
    return int(m.group(1))


def scene_id_story(scene: str | Path, given: int | None) -> str:
    """Where the scene id of ``scene`` comes from, for the line a command prints (see :func:`scene_id_of`)."""
    sid = scene_id_of(scene, given)
    if given is not None:
        return f"scene id {sid} (--scene-id)"
    path = Path(scene).resolve()
    name = (path.parent if path.suffix.lower() == ".json" else path).name
    if re.search(r"(\d+)$", name):
        return f"scene id {sid} (from the folder name {name!r}; --scene-id sets another)"
    return f"scene id {sid} (the folder name {name!r} ends in no number: the default; --scene-id sets another)"
