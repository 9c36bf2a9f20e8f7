"""BLAS threads for small dense work: reduced solves and the live loop.

A reduced step makes a few small BLAS calls (the reduced StVK's force and tangent: a few MB
of tables at most). A threaded OpenBLAS wakes its workers for each of them and leaves them
spinning after it — they take the cores the software rasterizer draws with, and waking them
costs more than the split saves (measured on this project's 2-core machine: a live step at 35
columns 0.39 ms on one thread, 0.98 ms on two; a full-Newton reduced Newmark step 7 ms against
48 ms). So reduced solves and live views run on one BLAS thread and give the rest back
afterwards.

numpy and scipy each bring their own OpenBLAS (and PETSc may load the system's), so every
OpenBLAS in the process is set, through its ``openblas_set_num_threads`` (under whichever of
its exported names the build uses). Elsewhere than Linux this finds none and does nothing.
"""

from __future__ import annotations

import contextlib
import ctypes
from pathlib import Path

_PREFIXES = ("openblas", "scipy_openblas")
_SUFFIXES = ("", "64_")


def _function(lib, name: str):
    for prefix in _PREFIXES:
        for suffix in _SUFFIXES:
            f = getattr(lib, f"{prefix}_{name}{suffix}", None)
            if f is not None:
                return f
    return None


def openblas_libraries() -> list[tuple[str, object, object]]:
    """``(path, get_num_threads, set_num_threads)`` of each OpenBLAS loaded in this process.

    >>> import numpy  # noqa: F401 - numpy's own OpenBLAS is loaded with it
    >>> libs = openblas_libraries()
    >>> all(get() >= 1 for _, get, _ in libs)
    True
    """
    try:
        maps = Path("/proc/self/maps").read_text().splitlines()
    except OSError:
        return []
    paths = sorted({line.split()[-1] for line in maps
                    if "openblas" in line.rsplit("/", 1)[-1].lower() and ".so" in line})
    found = []
    for path in paths:
        try:
            lib = ctypes.CDLL(path)   # already loaded: the same handle, nothing re-run
        except OSError:
            continue
        get, set_ = _function(lib, "get_num_threads"), _function(lib, "set_num_threads")
        if get is not None and set_ is not None:
            get.restype, set_.argtypes = ctypes.c_int, [ctypes.c_int]
            found.append((path, get, set_))
    return found


_LIBRARIES: list | None = None


@contextlib.contextmanager
def blas_threads(n: int):
    """Run the block with every loaded OpenBLAS on ``n`` threads, then restore each.

    >>> import numpy as np
    >>> with blas_threads(1):
    ...     inside = [get() for _, get, _ in openblas_libraries()]
    >>> set(inside) <= {1}
    True
    """
    global _LIBRARIES
    if _LIBRARIES is None:          # found once: by the first frame every BLAS is loaded
        _LIBRARIES = openblas_libraries()
    before = [get() for _, get, _ in _LIBRARIES]
    for (_, _, set_), now in zip(_LIBRARIES, before):
        if now != n:
            set_(n)
    try:
        yield
    finally:
        for (_, get, set_), was in zip(_LIBRARIES, before):
            if get() != was:
                set_(was)
