"""Atomic file writes: write to a temporary file beside the target, fsync, then rename over it.

A crash or an exception while writing never leaves a half-written or truncated target; the previous
content (if any) stays intact until the rename.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import IO, Any


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _publish(tmp: str, target: Path) -> None:
    """Give the temporary file the permissions a plain ``open`` would have (mkstemp makes it 0600), rename."""
    os.chmod(tmp, 0o666 & ~_umask())
    os.replace(tmp, target)


@contextlib.contextmanager
def atomic_write(path: str | os.PathLike[str], mode: str = "w", **open_kw: Any) -> Iterator[IO[Any]]:
    """Open a temporary file for writing that replaces ``path`` only when the block exits without error."""
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent)
    try:
        with os.fdopen(fd, mode, **open_kw) as fh:
            yield fh
            fh.flush()
            os.fsync(fh.fileno())
        _publish(tmp, target)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike[str]) -> Iterator[Path]:
    """Yield a temporary path to write (e.g. by h5py or OpenCV); it is renamed to ``path`` on success."""
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{target.stem}.", suffix=target.suffix or ".tmp", dir=target.parent)
    os.close(fd)
    try:
        yield Path(tmp)
        _publish(tmp, target)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


class AtomicOutput:
    """Base of the streaming writers whose file appears atomically when they are closed.

    A subclass enters an :func:`atomic_path` / :func:`atomic_write` context, stores it in ``self._atomic``
    and implements :meth:`_release` (flush and close its own handle). ``close(ok=False)`` — also what leaving
    a ``with`` block by an exception does — discards the temporary file and leaves any previous target intact.
    """

    _atomic: contextlib.AbstractContextManager[Any]

    def _release(self) -> None:
        """Close the subclass's own handle on the temporary file (before it is renamed or removed)."""

    def close(self, ok: bool = True) -> None:
        self._release()
        if ok:
            self._atomic.__exit__(None, None, None)
            return
        err = RuntimeError(f"{type(self).__name__} aborted")
        try:
            self._atomic.__exit__(type(err), err, None)
        except RuntimeError:
            pass

    def __enter__(self) -> Any:
        return self

    def __exit__(self, exc_type: object, *rest: object) -> None:
        self.close(ok=exc_type is None)
