"""BLAS threads for small dense work: reduced solves and the live loop.

A reduced step makes a few small BLAS calls (the reduced StVK's force and tangent: a few MB
of tables at most). A threaded OpenBLAS wakes its workers for each of them and leaves them
spinning after it — they take the cores the software rasterizer draws with, and waking them
costs more than the split saves (measured on this project's 2-core machine: a live step at 35
columns 0.39 ms on one thread, 0.98 ms on two; a full-Newton reduced Newmark step 7 ms against
48 ms). So reduced solves and live views run on one BLAS thread and give the rest back
afterwards. Block Lanczos sets only numpy's and scipy's (``wheels_only``) between its factor's
solves, which run on PETSc's OpenBLAS: the idle spinning of numpy's workers after each
orthogonalization had taken the cores from those solves.

numpy and scipy each bring their own OpenBLAS (and PETSc may load the system's), so every
OpenBLAS in the process is set, through its ``openblas_set_num_threads`` (under whichever of
its exported names the build uses). Elsewhere than Linux this finds none and does nothing.
"""

from __future__ import annotations

import contextlib
import ctypes
import sys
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


_LIBRARIES: tuple[int, list] | None = None   # (modules imported, libraries)


def is_wheel_library(path: str) -> bool:
    """Whether ``path`` is an OpenBLAS a Python wheel brought (numpy's, scipy's: in a
    ``*.libs`` folder), not the system's that PETSc's solvers call.

    >>> is_wheel_library("/venv/site-packages/numpy.libs/libopenblas64_p-r0.so")
    True
    >>> is_wheel_library("/usr/lib/x86_64-linux-gnu/openblas-pthread/libopenblasp-r0.3.21.so")
    False
    """
    return Path(path).parent.name.endswith(".libs")


@contextlib.contextmanager
def blas_threads(n: int, wheels_only: bool = False):
    """Run the block with every loaded OpenBLAS on ``n`` threads (``wheels_only``: only
    numpy's and scipy's, leaving the one PETSc's factors use), then restore each.

    >>> import numpy as np
    >>> with blas_threads(1):
    ...     inside = [get() for _, get, _ in openblas_libraries()]
    >>> set(inside) <= {1}
    True
    """
    global _LIBRARIES
    # found again only when modules were imported since (PETSc brings its OpenBLAS with
    # petsc4py): reading the process's maps every live frame would cost more than the frame
    if _LIBRARIES is None or _LIBRARIES[0] != len(sys.modules):
        _LIBRARIES = (len(sys.modules), openblas_libraries())
    chosen = [lib for lib in _LIBRARIES[1] if not wheels_only or is_wheel_library(lib[0])]
    before = [get() for _, get, _ in chosen]
    for (_, _, set_), now in zip(chosen, before):
        if now != n:
            set_(n)
    try:
        yield
    finally:
        for (_, get, set_), was in zip(chosen, before):
            if get() != was:
                set_(was)
