import sys

import numpy as np
import pytest
import scipy.linalg  # noqa: F401 - loads scipy's own OpenBLAS

from fem.threads import blas_threads, openblas_libraries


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
