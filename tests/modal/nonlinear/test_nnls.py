"""The cubature's sparse NNLS: its tolerance, its weights' signs, and scipy's optimum."""

import numpy as np
import pytest

from voxmodal import fem
from voxmodal.modal.nonlinear.nnls import nnls_cubature


def test_nnls_stops_at_its_tolerance_with_non_negative_weights():
    rng = np.random.default_rng(1)
    G = rng.random((60, 300))
    b = G @ np.where(rng.random(300) < 0.2, rng.random(300), 0.0)      # ~60 columns
    bricks, weights, error = nnls_cubature(G, b, rtol=1e-2)
    assert np.all(weights > 0) and len(bricks) < 60
    assert np.linalg.norm(G[:, bricks] @ weights - b) <= 1e-2 * np.linalg.norm(b)
    assert error <= 1e-2
    with pytest.raises(fem.VoxmodalError, match="points match the training forces") as exc:
        nnls_cubature(G, b, rtol=1e-6, max_columns=3)
    assert "\n" not in str(exc.value)


def test_nnls_steps_back_to_the_non_negative_optimum():
    """Asked for scipy's optimal residual (to 1e-10), the early-stopped active set — its QR
    grown and shrunk a column at a time — lands on scipy's NNLS weights, where the
    unconstrained least squares has negative ones (on this problem a chosen column is dropped
    once on the way: the step back and the QR's downdate run); asked for less than the
    optimum, it says what it reached, in one line."""
    from scipy.optimize import nnls

    rng = np.random.default_rng(2)
    G = rng.random((120, 60))
    b = G @ rng.standard_normal(60)
    reference, res = nnls(G, b)
    optimum = res / np.linalg.norm(b)
    assert optimum > 0.1 and 0 < np.count_nonzero(reference) < 60     # the constraint binds
    columns, weights, error = nnls_cubature(G, b, rtol=optimum * (1 + 1e-10))
    w = np.zeros(60)
    w[columns] = weights
    assert error <= optimum * (1 + 1e-10)
    assert np.abs(w - reference).max() < 1e-9 * np.abs(reference).max()
    with pytest.raises(fem.VoxmodalError, match=f"to {optimum:.1e} only") as exc:
        nnls_cubature(G, b, rtol=0.5 * optimum)
    assert "\n" not in str(exc.value)
