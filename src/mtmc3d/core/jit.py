"""Optional compiled kernels (numba, ``pip install mtmc3d[fast]``) outside the lift stage: one place that
compiles a kernel, caches it on disk where it can, and says whether it runs.

A kernel is a plain Python function written in numba's subset with a numpy twin elsewhere giving the same
bits; :func:`compiled` returns its jitted version (``nogil``, so threads run it in parallel) or None when
numba is missing or cannot compile it (the caller then runs the numpy twin, with one warning naming it). The
lift stage's kernels (:mod:`mtmc3d.lift.kernels`) predate this module and keep their own loader.
"""

from __future__ import annotations

import functools
import importlib.util
import logging
import os
from collections.abc import Callable
from typing import Any

log = logging.getLogger(__name__)

#: numba is imported on the first compile, not here (its import takes ~0.4 s and ~70 MiB of libraries).
HAVE_NUMBA = importlib.util.find_spec("numba") is not None


@functools.cache
def _jit(fn: Callable[..., Any]) -> Any:
    import numba

    # numba caches beside the kernel's module, else in NUMBA_CACHE_DIR; without either (a read-only install)
    # it compiles once per process
    here = os.path.dirname(os.path.abspath(fn.__code__.co_filename))
    cache = os.access(here, os.W_OK) or bool(os.environ.get("NUMBA_CACHE_DIR"))
    return numba.njit(cache=cache, nogil=True)(fn)


@functools.cache
def _probed(fn: Callable[..., Any], probe: Callable[[Any], None]) -> Any:
    try:
        kernel = _jit(fn)
        probe(kernel)  # compile every signature used now, not mid-run
    except Exception as exc:
        log.warning("the numba kernel %s is unavailable (%s); its numpy twin runs", fn.__qualname__, exc)
        return None
    return kernel


def compiled(fn: Callable[..., Any], probe: Callable[[Any], None], kernels: str = "auto") -> Any:
    """The jitted ``fn`` for ``kernels`` ('auto', 'numba', 'numpy'), or None for the numpy twin: 'numpy', or
    'auto' without a working numba. ``probe(kernel)`` calls it with every signature the caller uses (once per
    process). With 'numba' a kernel that cannot run is a :class:`~mtmc3d.core.errors.ConfigError`."""
    if kernels == "numpy":
        return None
    kernel = _probed(fn, probe) if HAVE_NUMBA else None
    if kernel is None and kernels == "numba":
        from mtmc3d.core.errors import ConfigError

        raise ConfigError(f"kernels = 'numba': the compiled {fn.__qualname__} is unavailable (numba "
                          f"{'cannot compile it' if HAVE_NUMBA else 'is not installed'}; see the log)")
    return kernel
