import sys

import numpy as np
import pytest
import scipy.linalg  # noqa: F401 - loads scipy's own OpenBLAS

from voxmodal.fem.threads import blas_threads, openblas_libraries


def counts():
    return [get() for _, get, _ in openblas_libraries()]


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc/self/maps")
def test_numpy_and_scipy_openblas_are_found():
    names = [path.rsplit("/", 1)[-1] for path, _, _ in openblas_libraries()]
    assert any("openblas" in n for n in names) and len(names) >= 1


def test_the_block_runs_on_one_thread_and_every_library_gets_its_count_back():
    before = counts()
    with blas_threads(1):
        assert all(c == 1 for c in counts())
        a = np.random.default_rng(0).standard_normal((300, 300))
        assert np.allclose(a @ np.linalg.inv(a), np.eye(300), atol=1e-8)
    assert counts() == before


def test_the_counts_come_back_after_an_error():
    before = counts()
    with pytest.raises(ZeroDivisionError), blas_threads(1):
        raise ZeroDivisionError
    assert counts() == before


def test_wheels_only_leaves_the_openblas_that_petsc_uses(monkeypatch):
    from voxmodal.fem import threads
    from voxmodal.fem.petsc import petsc_modules

    petsc_modules()                            # PETSc's solvers bring the system OpenBLAS
    monkeypatch.setattr(threads, "_LIBRARIES", None)
    libs = openblas_libraries()
    system = [lib for lib in libs if not threads.is_wheel_library(lib[0])]
    wheels = [lib for lib in libs if threads.is_wheel_library(lib[0])]
    if not (system and wheels):
        pytest.skip("needs both a wheel's and the system's OpenBLAS loaded")
    before = counts()
    try:
        for _, _, set_ in libs:
            set_(2)
        with blas_threads(1, wheels_only=True):
            assert [get() for _, get, _ in wheels] == [1] * len(wheels)
            assert [get() for _, get, _ in system] == [2] * len(system)
        assert all(get() == 2 for _, get, _ in libs)
    finally:
        for (_, _, set_), was in zip(libs, before):
            set_(was)


@pytest.mark.parametrize("transpose_a", [False, True])
def test_solver_gemm_equals_numpy_on_column_slices_and_falls_back_elsewhere(transpose_a):
    from voxmodal.fem import threads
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
            not threads.is_wheel_library(p) for p, _, _ in openblas_libraries()):
        assert threads._solver_gemm() is not None   # the BLAS path was the one taken
    with pytest.raises(ValueError, match="do not match"):
        threads.solver_gemm(A, B[:3], C0, transpose_a=transpose_a)
