"""Progress reporting to stderr (tqdm), disabled automatically when stderr is not a terminal unless forced.

:class:`BarSafeHandler` is the logging handler of the command line: a record is written with ``tqdm.write``
(the bars are cleared, the line printed, the bars redrawn) so that log lines never land inside a bar.
"""

from __future__ import annotations

import logging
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

    @staticmethod
    def write(text: str, file: Any = None) -> None:
        """Print a line (``tqdm.write``'s signature: on a real bar the line goes above it)."""
        print(text, file=sys.stdout if file is None else file, flush=True)

    def set_postfix(self, **kw: Any) -> None:
        pass

    def close(self) -> None:
        pass

    def __enter__(self) -> _NullBar:
        return self

    def __exit__(self, *exc: object) -> None:
        pass


class BarSafeHandler(logging.Handler):
    """Log records as ``<prefix><level>: <message>`` lines on the current ``sys.stderr``, above any bar."""

    def __init__(self, prefix: str = "") -> None:
        super().__init__()
        self.prefix = prefix

    def emit(self, record: logging.LogRecord) -> None:
        try:
            self.write_line(f"{record.levelname.lower()}: {record.getMessage()}")
        except Exception:  # a logging call must never stop the run
            self.handleError(record)

    def write_line(self, text: str) -> None:
        line = self.prefix + text
        tqdm = sys.modules.get("tqdm")  # bars exist only when tqdm was imported; never import it for a log line
        if tqdm is not None:
            tqdm.tqdm.write(line, file=sys.stderr)
        else:
            print(line, file=sys.stderr)
