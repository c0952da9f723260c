"""Inflating (zlib / deflate) the stored chunks of depth files with the fastest library installed.

Every conforming inflate returns the same bytes for the same stream, so the backend changes the time, never
the result (tested against :mod:`zlib` on every installed backend). Backends, in the order ``auto`` tries
them (their speed on HDF5 depth chunks: ``benchmarks/bench_scale.py inflate``, docs/benchmarks/scale.md):

- ``zlib-ng`` (PyPI ``zlib-ng``, module ``zlib_ng``; in the ``fast`` extras);
- ``libdeflate`` (PyPI ``deflate``, in the ``fast`` extras): whole-buffer inflate, needs the output size
  (known: one chunk);
- ``isal`` (PyPI ``isal``, Intel ISA-L);
- ``zlib`` (the standard library): always there, the fallback.

Which is fastest depends on how well a chunk compresses: zlib-ng on nearly flat depth (the bench's exact
ray-cast planes), libdeflate on depth with sensor noise (AIC25's files, the simulator's sensor model). With
both installed, ``auto`` picks per chunk: libdeflate when the stream holds more than
:data:`LIBDEFLATE_ABOVE` of the chunk's bytes, else zlib-ng (reported as ``zlib-ng/libdeflate``).

All four release the GIL while inflating, so two threads decode two cameras in parallel. Cost: linear in the
compressed bytes; one call per stored chunk.
"""

from __future__ import annotations

import importlib
import zlib
from collections.abc import Callable

from mtmc3d.core.errors import ConfigError

Inflate = Callable[[bytes, int], bytes]  # (compressed chunk, expected size in bytes) -> inflated bytes

BACKENDS = ("zlib-ng", "libdeflate", "isal", "zlib")
CHOICES = ("auto", *BACKENDS)

#: ``auto`` with zlib-ng and libdeflate: a stream longer than this share of its inflated size goes to libdeflate.
#: Only the speed depends on it (measured crossover: docs/benchmarks/scale.md).
LIBDEFLATE_ABOVE = 0.125

#: What a corrupt stream raises from any backend (each library's own error is turned into ``zlib.error``).
INFLATE_ERRORS: tuple[type[BaseException], ...] = (zlib.error,)


def _guarded(dec: Callable[[bytes, int], bytes], errors: tuple[type[BaseException], ...]) -> Inflate:
    def run(data: bytes, size: int) -> bytes:
        try:
            return dec(data, size)
        except errors as exc:
            raise zlib.error(f"{type(exc).__name__}: {exc}") from None

    return run


def _zlib_ng() -> Inflate:
    from zlib_ng import zlib_ng

    dec = zlib_ng.decompress
    return _guarded(lambda data, size: dec(data, bufsize=max(size, 1)), (zlib_ng.error,))


def _libdeflate() -> Inflate:
    import deflate

    dec = deflate.zlib_decompress
    return _guarded(lambda data, size: dec(data, size), (deflate.DeflateError, ValueError))


def _isal() -> Inflate:
    from isal import isal_zlib

    dec = isal_zlib.decompress
    return _guarded(lambda data, size: dec(data, bufsize=max(size, 1)), (isal_zlib.error,))


def _zlib() -> Inflate:
    dec = zlib.decompress
    return lambda data, size: dec(data, bufsize=max(size, 1))


_MAKERS: dict[str, Callable[[], Inflate]] = {"zlib-ng": _zlib_ng, "libdeflate": _libdeflate, "isal": _isal,
                                             "zlib": _zlib}
_MODULES = {"zlib-ng": "zlib_ng", "libdeflate": "deflate", "isal": "isal", "zlib": "zlib"}


def available() -> list[str]:
    """The backends whose package imports here, in :data:`BACKENDS` order (``zlib`` always)."""
    out = []
    for name in BACKENDS:
        try:
            importlib.import_module(_MODULES[name])
        except ImportError:
            continue
        out.append(name)
    return out


def _by_ratio(small: Inflate, large: Inflate) -> Inflate:
    def run(data: bytes, size: int) -> bytes:
        return (large if len(data) > LIBDEFLATE_ABOVE * size else small)(data, size)

    return run


def resolve(name: str = "auto") -> tuple[str, Inflate]:
    """``(backend name, inflate)`` for ``run.inflate``: ``auto`` = zlib-ng and libdeflate by stream size when
    both are installed (``zlib-ng/libdeflate``), else the first installed of :data:`BACKENDS`; a named
    backend that is not installed is a :class:`ConfigError` saying which package to install."""
    if name not in CHOICES:
        raise ConfigError(f"config run.inflate = {name!r}: expected one of {', '.join(CHOICES)}")
    if name == "auto":
        try:
            return "zlib-ng/libdeflate", _by_ratio(_zlib_ng(), _libdeflate())
        except ImportError:
            pass
    for cand in (BACKENDS if name == "auto" else (name,)):
        try:
            return cand, _MAKERS[cand]()
        except ImportError:
            if name != "auto":
                pkg = {"zlib-ng": "zlib-ng", "libdeflate": "deflate", "isal": "isal"}[cand]
                raise ConfigError(f"config run.inflate = {name!r}: the package is not installed "
                                  f"(pip install {pkg}, or run.inflate = auto)") from None
    raise AssertionError("zlib is always importable")  # pragma: no cover
