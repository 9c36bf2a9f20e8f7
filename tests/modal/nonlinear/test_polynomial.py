"""Unique-monomial polynomials: value, gradient and Hessian equal a dense symmetric tensor's, the
conversion from pair forms keeps the value, and the float32 tables agree to their resolution."""

import itertools

import numpy as np
import pytest

from voxmodal.modal.nonlinear import polynomial


def dense_tensors(c3, c4, r):
    """The fully symmetric tensors T3, T4 with Σ c3 qqq = T3·qqq and Σ c4 qqqq = T4·qqqq, by
    enumerating the monomials in the documented (lexicographic) order."""
    T3, T4 = np.zeros((r,) * 3), np.zeros((r,) * 4)
    for k, m in enumerate(itertools.combinations_with_replacement(range(r), 3)):
        perms = set(itertools.permutations(m))
        for p in perms:
            T3[p] = c3[k] / len(perms)
    for k, m in enumerate(itertools.combinations_with_replacement(range(r), 4)):
        perms = set(itertools.permutations(m))
        for p in perms:
            T4[p] = c4[k] / len(perms)
    return T3, T4


@pytest.fixture(scope="module", params=[1, 2, 5])
def case(request):
    r = request.param
    rng = np.random.default_rng(r)
    n3, n4 = polynomial.sizes(r)
    c3, c4 = rng.standard_normal(n3), rng.standard_normal(n4)
    return r, c3, c4, dense_tensors(c3, c4, r), rng.standard_normal(r)


def test_sizes_count_the_monomials():
    for r in (1, 3, 7):
        n3 = sum(1 for _ in itertools.combinations_with_replacement(range(r), 3))
        n4 = sum(1 for _ in itertools.combinations_with_replacement(range(r), 4))
        assert polynomial.sizes(r) == (n3, n4)


def test_value_gradient_hessian_equal_the_dense_tensors(case):
    r, c3, c4, (T3, T4), q = case
    value = np.einsum("abc,a,b,c->", T3, q, q, q) + np.einsum("abcd,a,b,c,d->", T4, q, q, q, q)
    grad = 3 * np.einsum("abc,b,c->a", T3, q, q) + 4 * np.einsum("abcd,b,c,d->a", T4, q, q, q)
    hess = 6 * np.einsum("abc,c->ab", T3, q) + 12 * np.einsum("abcd,c,d->ab", T4, q, q)
    assert polynomial.energy(c3, c4, q) == pytest.approx(value, rel=1e-12, abs=1e-12)
    assert np.allclose(polynomial.gradient(c3, c4, q), grad, rtol=1e-12, atol=1e-12)
    assert np.allclose(polynomial.hessian(c3, c4, q), hess, rtol=1e-12, atol=1e-12)


def test_from_pair_forms_keeps_the_value_of_the_pair_forms():
    r = 6
    rng = np.random.default_rng(7)
    i, j, start = polynomial.pair_index(r)
    A = rng.standard_normal((r, i.size))
    B = rng.standard_normal((i.size, i.size))
    B = B + B.T
    c3, c4 = polynomial.from_pair_forms(A, B)
    for _ in range(3):
        q = rng.standard_normal(r)
        z = q[i] * q[j]
        assert polynomial.energy(c3, c4, q) == pytest.approx(q @ A @ z + 0.5 * z @ B @ z,
                                                             rel=1e-12)


def test_single_precision_tables_agree_to_float32_resolution():
    r = 20
    rng = np.random.default_rng(8)
    c3, c4 = (rng.standard_normal(n) for n in polynomial.sizes(r))
    q = rng.standard_normal(r)
    g, g32 = (polynomial.gradient(c3, c4, q),
              polynomial.gradient(c3.astype(np.float32), c4.astype(np.float32), q))
    H, H32 = (polynomial.hessian(c3, c4, q),
              polynomial.hessian(c3.astype(np.float32), c4.astype(np.float32), q))
    assert 0 < np.abs(g32 - g).max() < 1e-5 * np.abs(g).max()
    assert 0 < np.abs(H32 - H).max() < 1e-5 * np.abs(H).max()


def test_wrong_table_sizes_are_refused_with_the_sizes_allowed():
    c3, c4 = np.zeros(polynomial.sizes(3)[0]), np.zeros(polynomial.sizes(3)[1])
    with pytest.raises(ValueError, match=r"need \(20,\) and \(35,\)"):
        polynomial.gradient(c3, c4, np.zeros(4))


def test_the_hessian_from_given_square_rows_equals_the_one_made_inside():
    r = 9
    rng = np.random.default_rng(9)
    c3, c4 = (rng.standard_normal(n) for n in polynomial.sizes(r))
    q = rng.standard_normal(r)
    rows = polynomial.squares(c3, c4)
    assert np.array_equal(polynomial.hessian(c3, c4, q, rows), polynomial.hessian(c3, c4, q))
    assert rows[1].size == sum((b + 1) * (r - b) ** 2 for b in range(r))
    with pytest.raises(ValueError, match="one dtype"):
        polynomial.hessian(c3, c4, q, tuple(a.astype(np.float32) for a in rows))
    with pytest.raises(ValueError, match="are no r's"):
        polynomial.squares(c3[:-1], c4)
