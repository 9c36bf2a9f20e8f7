"""BLAS threads for small dense work: reduced solves and the live loop.

A reduced step makes a few small BLAS calls (the reduced StVK's force and tangent: a few MB
of tables at most). A threaded OpenBLAS wakes its workers for each of them and leaves them
spinning after it — they take the cores the software rasterizer draws with, and waking them
costs more than the split saves (measured on this project's 2-core machine: a live step at 35
columns 0.39 ms on one thread, 0.98 ms on two; a full-Newton reduced Newmark step 7 ms against
48 ms). So reduced solves and live views run on one BLAS thread and give the rest back
afterwards. Block Lanczos sets only numpy's and scipy's (``wheels_only``) between its factor's
solves, which run on PETSc's OpenBLAS: the idle spinning of numpy's workers after each
orthogonalization had taken the cores from those solves. Its orthogonalization itself runs on
PETSc's OpenBLAS (:func:`solver_gemm`), on both cores: whatever that library leaves spinning
are the threads that solve next (1x phantom, 50 modes: 7.2 → 3.7 s, one run each).

numpy and scipy each bring their own OpenBLAS (and PETSc may load the system's): threadpoolctl
finds every BLAS loaded in the process and sets each one's thread count.
"""

from __future__ import annotations

import contextlib
import ctypes
import sys
from pathlib import Path

import numpy as np
from threadpoolctl import ThreadpoolController

_PREFIXES = ("openblas", "scipy_openblas")
_SUFFIXES = ("", "64_")


def _function(lib, name: str):
    for prefix in _PREFIXES:
        for suffix in _SUFFIXES:
            f = getattr(lib, f"{prefix}_{name}{suffix}", None)
            if f is not None:
                return f
    return None


def is_wheel_library(path: str) -> bool:
    """Whether ``path`` is an OpenBLAS a Python wheel brought (numpy's, scipy's: in a
    ``*.libs`` folder), not the system's that PETSc's solvers call.

    >>> is_wheel_library("/venv/site-packages/numpy.libs/libopenblas64_p-r0.so")
    True
    >>> is_wheel_library("/usr/lib/x86_64-linux-gnu/openblas-pthread/libopenblasp-r0.3.21.so")
    False
    """
    return Path(path).parent.name.endswith(".libs")


_CONTROLLER: tuple[int, ThreadpoolController] | None = None   # (modules imported, its BLAS)


def blas_controller() -> ThreadpoolController:
    """threadpoolctl's view of the BLAS libraries loaded now: looked up again only when modules
    were imported since (PETSc brings its OpenBLAS with petsc4py): looking every live frame
    would cost more than the frame.

    >>> import numpy  # noqa: F401 - numpy's own OpenBLAS is loaded with it
    >>> all(lib.num_threads >= 1 for lib in blas_controller().lib_controllers)
    True
    """
    global _CONTROLLER
    if _CONTROLLER is None or _CONTROLLER[0] != len(sys.modules):
        _CONTROLLER = (len(sys.modules), ThreadpoolController().select(user_api="blas"))
    return _CONTROLLER[1]


@contextlib.contextmanager
def blas_threads(n: int, wheels_only: bool = False):
    """Run the block with every loaded BLAS on ``n`` threads (``wheels_only``: only numpy's and
    scipy's, leaving the one PETSc's factors use), then restore each.

    >>> from threadpoolctl import threadpool_info
    >>> with blas_threads(1):
    ...     inside = {lib["num_threads"] for lib in threadpool_info() if lib["user_api"] == "blas"}
    >>> inside <= {1}
    True
    """
    chosen = blas_controller()
    if wheels_only:
        chosen = chosen.select(filepath=[lib.filepath for lib in chosen.lib_controllers
                                         if is_wheel_library(lib.filepath)])
    with chosen.limit(limits=n):
        yield


_GEMMS: dict[str, object] = {}   # path → its cblas_dgemm, or None (not one this can call)


def _solver_gemm():
    """cblas_dgemm of the system OpenBLAS (the one PETSc's factors solve with), if loaded and
    built with 32-bit integers; else None."""
    for controller in blas_controller().lib_controllers:
        path = controller.filepath
        if controller.internal_api != "openblas" or is_wheel_library(path):
            continue
        if path not in _GEMMS:
            lib = controller.dynlib    # already loaded: the same handle, nothing re-run
            config, gemm = _function(lib, "get_config"), getattr(lib, "cblas_dgemm", None)
            if config is not None:
                config.restype = ctypes.c_char_p
            if gemm is None or config is None or b"USE64BITINT" in config():
                _GEMMS[path] = None
            else:
                i, p = ctypes.c_int, ctypes.c_void_p
                gemm.restype = None
                gemm.argtypes = [i, i, i, i, i, i, ctypes.c_double, p, i, p, i,
                                 ctypes.c_double, p, i]
                _GEMMS[path] = gemm
        if _GEMMS[path] is not None:
            return _GEMMS[path]
    return None


def _column_major(*arrays) -> bool:
    """Whether each is a float64 block BLAS takes as it is: unit row stride, columns evenly
    spaced (a column slice of a Fortran-ordered array is one)."""
    return all(a.dtype == np.float64 and a.ndim == 2 and a.strides[0] == 8
               and a.strides[1] % 8 == 0 and a.strides[1] // 8 >= max(a.shape[0], 1)
               for a in arrays)


def solver_gemm(A: np.ndarray, B: np.ndarray, C: np.ndarray, alpha: float = 1.0,
                beta: float = 0.0, transpose_a: bool = False) -> np.ndarray:
    """``C = alpha·op(A)·B + beta·C`` in C's memory, op(A) = Aᵀ if ``transpose_a``, on the
    OpenBLAS that PETSc's factors solve with, at its thread count.

    Dense work between a factor's solves (block Lanczos's orthogonalization) runs best there:
    that library's workers, left spinning after it, are the ones that solve next, where a wheel's
    would take the cores from them. Blocks BLAS cannot take as they are (not float64 columns,
    see :func:`_column_major`), or no such library: numpy, with the same result. C must not
    share memory with A or B.

    >>> import numpy as np
    >>> rng = np.random.default_rng(0)
    >>> A = np.asfortranarray(rng.standard_normal((500, 6)))
    >>> B = np.asfortranarray(rng.standard_normal((500, 3)))
    >>> C = np.zeros((6, 3), order="F")
    >>> bool(np.allclose(solver_gemm(A, B, C, transpose_a=True), A.T @ B))
    True
    >>> W = B.copy(order="F")
    >>> bool(np.allclose(solver_gemm(A, C, W, alpha=-1.0, beta=1.0), B - A @ C))
    True
    """
    opA = A.T if transpose_a else A
    if opA.shape[0] != C.shape[0] or opA.shape[1] != B.shape[0] or B.shape[1] != C.shape[1]:
        raise ValueError(f"gemm shapes {opA.shape} @ {B.shape} -> {C.shape} do not match")
    gemm = _solver_gemm() if _column_major(A, B, C) and min(*C.shape, opA.shape[1]) > 0 else None
    if gemm is None or not C.flags.writeable:
        product = opA @ B
        C[...] = alpha * product + beta * C if beta else alpha * product
        return C
    gemm(102, 112 if transpose_a else 111, 111, C.shape[0], C.shape[1], opA.shape[1],
         float(alpha), A.ctypes.data, A.strides[1] // 8, B.ctypes.data, B.strides[1] // 8,
         float(beta), C.ctypes.data, C.strides[1] // 8)
    return C
