"""fem.threads: BLAS thread counts set for a block and given back (observed through
threadpoolctl's own listing), and the solver's gemm against numpy."""

import sys

import numpy as np
import pytest
import scipy.linalg  # noqa: F401 - loads scipy's own OpenBLAS
from threadpoolctl import threadpool_info

from voxmodal.fem import threads
from voxmodal.fem.threads import blas_threads


def counts() -> dict[str, int]:
    return {lib["filepath"]: lib["num_threads"] for lib in threadpool_info()
            if lib["user_api"] == "blas"}


def test_numpy_and_scipy_blas_are_found():
    names = [lib.filepath.rsplit("/", 1)[-1] for lib in threads.blas_controller().lib_controllers]
    assert any("openblas" in n for n in names)
    assert set(counts()) == {lib.filepath for lib in threads.blas_controller().lib_controllers}


def test_the_block_runs_on_one_thread_and_every_library_gets_its_count_back():
    before = counts()
    with blas_threads(1):
        assert set(counts().values()) == {1}
        a = np.random.default_rng(0).standard_normal((300, 300))
        assert np.allclose(a @ np.linalg.inv(a), np.eye(300), atol=1e-8)
    assert counts() == before


def test_the_counts_come_back_after_an_error():
    before = counts()
    with pytest.raises(ZeroDivisionError), blas_threads(1):
        raise ZeroDivisionError
    assert counts() == before


def test_wheels_only_leaves_the_openblas_that_petsc_uses():
    from threadpoolctl import threadpool_limits

    from voxmodal.fem.petsc import petsc_modules

    petsc_modules()                            # PETSc's solvers bring the system OpenBLAS
    paths = list(counts())
    system = [p for p in paths if not threads.is_wheel_library(p)]
    wheels = [p for p in paths if threads.is_wheel_library(p)]
    if not (system and wheels):
        pytest.skip("needs both a wheel's and the system's OpenBLAS loaded")
    with threadpool_limits(limits=2, user_api="blas"):
        with blas_threads(1, wheels_only=True):
            inside = counts()
            assert [inside[p] for p in wheels] == [1] * len(wheels)
            assert [inside[p] for p in system] == [2] * len(system)
        assert set(counts().values()) == {2}


@pytest.mark.parametrize("transpose_a", [False, True])
def test_solver_gemm_equals_numpy_on_column_slices_and_falls_back_elsewhere(transpose_a):
    from voxmodal.fem.petsc import petsc_modules

    petsc_modules()                            # loads the OpenBLAS it calls, where there is one
    rng = np.random.default_rng(3)
    Q = np.asfortranarray(rng.standard_normal((9000, 40)))
    A = Q[:, 5:21]                             # a column slice: strided, as Lanczos's basis
    B = np.asfortranarray(rng.standard_normal((16 if not transpose_a else 9000, 7)))
    C0 = np.asfortranarray(rng.standard_normal((9000 if not transpose_a else 16, 7)))
    expected = 2.5 * (A.T if transpose_a else A) @ B - 0.5 * C0
    for C in (C0.copy(order="F"), np.ascontiguousarray(C0)):   # BLAS, then numpy's path
        out = threads.solver_gemm(A, B, C, alpha=2.5, beta=-0.5, transpose_a=transpose_a)
        assert out is C and np.allclose(C, expected, rtol=1e-12, atol=1e-10)
    if sys.platform.startswith("linux") and any(
            lib["internal_api"] == "openblas" and not threads.is_wheel_library(lib["filepath"])
            for lib in threadpool_info()):
        assert threads._solver_gemm() is not None   # the BLAS path was the one taken
    with pytest.raises(ValueError, match="do not match"):
        threads.solver_gemm(A, B[:3], C0, transpose_a=transpose_a)
