"""Progress reporting to stderr (tqdm), disabled automatically when stderr is not a terminal unless forced."""

from __future__ import annotations

import sys
from collections.abc import Iterable, Iterator
from typing import Any, TypeVar

T = TypeVar("T")


def progress(iterable: Iterable[T], *, total: int | None = None, desc: str = "", enabled: bool | None = None,
             unit: str = "frame", **kw: Any) -> Iterator[T]:
    """Wrap ``iterable`` in a progress bar on stderr.

    ``enabled=None`` shows the bar only when stderr is a terminal, so logs and tests stay clean.
    """
    if enabled is None:
        enabled = sys.stderr.isatty()
    if not enabled:
        yield from iterable
        return
    from tqdm import tqdm

    with tqdm(iterable, total=total, desc=desc, unit=unit, file=sys.stderr, dynamic_ncols=True, **kw) as bar:
        yield from bar


def make_bar(*, total: int | None, desc: str = "", enabled: bool | None = None, unit: str = "frame") -> Any:
    """A manual progress bar with ``update(n)``, ``set_postfix(**kw)`` and ``close()`` (a no-op when disabled)."""
    if enabled is None:
        enabled = sys.stderr.isatty()
    if not enabled:
        return _NullBar()
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, unit=unit, file=sys.stderr, dynamic_ncols=True)


class _NullBar:
    def update(self, n: int = 1) -> None:
        pass

    def set_postfix(self, **kw: Any) -> None:
        pass

    def close(self) -> None:
        pass

    def __enter__(self) -> _NullBar:
        return self

    def __exit__(self, *exc: object) -> None:
        pass
