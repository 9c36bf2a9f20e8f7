"""Fixtures of the eigen-solver tests."""

import pytest
from beams import beam


@pytest.fixture(scope="module")
def small_beam():
    return beam(2, length_per_width=3)


@pytest.fixture(scope="module")
def medium_beam():
    return beam(3, length_per_width=5)
