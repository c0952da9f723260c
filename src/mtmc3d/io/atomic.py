"""Atomic file writes: write to a temporary file beside the target, fsync, then rename over it.

A crash or an exception while writing never leaves a half-written or truncated target; the previous
content (if any) stays intact until the rename.

:func:`atomic_write` writes, where the platform allows it (Linux, a file system with ``O_TMPFILE``), into an
anonymous file that gets a name only once it is complete (``link`` of ``/proc/self/fd/N`` to a hidden name,
then ``rename`` over the target): a process killed even by SIGKILL leaves nothing behind, because the kernel
frees a file without a name when its last descriptor closes. Elsewhere, and for :func:`atomic_path` (whose
callers need a path), the temporary file is a hidden ``.NAME.*.tmp`` beside the target, removed on any
exception and on SIGTERM (which the command line turns into one), but not on SIGKILL.
"""

from __future__ import annotations

import contextlib
import errno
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


def _anonymous_file(folder: Path) -> int | None:
    """A descriptor of a new nameless file in ``folder`` (``O_TMPFILE``), or None where that is unsupported
    (not Linux, no ``/proc`` to give it a name later, a file system without it)."""
    flag = getattr(os, "O_TMPFILE", 0)
    if not flag or not os.path.isdir("/proc/self/fd"):
        return None
    try:
        return os.open(folder, flag | os.O_WRONLY | getattr(os, "O_CLOEXEC", 0), 0o666)
    except OSError as exc:
        if exc.errno in (errno.EOPNOTSUPP, errno.EISDIR, errno.EINVAL, errno.ENOENT):
            return None  # the file system (or an old kernel) has no O_TMPFILE: use a named temporary file
        raise


def _link_and_publish(fd: int, target: Path) -> None:
    """Give the anonymous file ``fd`` a hidden name beside ``target``, then rename it over ``target``."""
    folder = os.open(target.parent, os.O_RDONLY | os.O_DIRECTORY)
    try:
        for _ in range(100):
            tmp = f".{target.name}.{os.urandom(6).hex()}.tmp"
            try:  # a dir_fd makes os.link call linkat(AT_SYMLINK_FOLLOW), which names the file behind the fd
                os.link(f"/proc/self/fd/{fd}", tmp, dst_dir_fd=folder)
                break
            except FileExistsError:
                continue
        else:  # pragma: no cover - 100 collisions of 48 random bits
            raise FileExistsError(errno.EEXIST, "no free temporary name", str(target))
        try:
            os.replace(tmp, target.name, src_dir_fd=folder, dst_dir_fd=folder)
        except BaseException:
            with contextlib.suppress(FileNotFoundError):
                os.unlink(tmp, dir_fd=folder)
            raise
    finally:
        os.close(folder)


@contextlib.contextmanager
def atomic_write(path: str | os.PathLike[str], mode: str = "w", **open_kw: Any) -> Iterator[IO[Any]]:
    """Open a temporary file for writing that replaces ``path`` only when the block exits without error
    (nameless until then where the platform allows it, see the module docstring). An ``OSError`` without a
    file name (a write that met a full disk or ``ulimit -f``) is re-raised naming ``path``."""
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    try:
        with _temporary_file(target, mode, **open_kw) as fh:
            yield fh
    except OSError as exc:
        if exc.filename is None and exc.errno is not None:
            raise OSError(exc.errno, exc.strerror, str(target)) from exc
        raise


@contextlib.contextmanager
def _temporary_file(target: Path, mode: str, **open_kw: Any) -> Iterator[IO[Any]]:
    fd = _anonymous_file(target.parent)
    if fd is not None:
        with os.fdopen(fd, mode, **open_kw) as fh:  # an exception closes it: the kernel frees the file
            yield fh
            fh.flush()
            os.fsync(fh.fileno())
            _link_and_publish(fh.fileno(), target)
        return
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
        if ok:
            try:
                self._release()
            except Exception as exc:  # e.g. h5py's RuntimeError when the final flush meets a full disk
                self._discard()
                if isinstance(exc, OSError):
                    raise
                raise OSError(f"cannot complete {type(self).__name__}'s file: {exc}") from exc
            self._atomic.__exit__(None, None, None)
            return
        # Aborting: the file is thrown away, so an error while closing it (the disk that filled up and made the
        # write fail fails the close too) must not hide the error that aborted the write.
        with contextlib.suppress(Exception):
            self._release()
        self._discard()

    def _discard(self) -> None:
        err = RuntimeError(f"{type(self).__name__} aborted")
        try:
            self._atomic.__exit__(type(err), err, None)
        except RuntimeError:
            pass

    def __enter__(self) -> Any:
        return self

    def __exit__(self, exc_type: object, *rest: object) -> None:
        self.close(ok=exc_type is None)
