"""Fixtures shared by the test modules."""

from pathlib import Path

import numpy as np
import pytest

SHARED_DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"


@pytest.fixture(scope="session")
def shared_data():
    """The real traversals of ``../shared/data``; skip the test where absent."""
    if not SHARED_DATA.is_dir():
        pytest.skip(f"real traversal data not found at {SHARED_DATA}")
    return SHARED_DATA


@pytest.fixture(scope="session")
def route():
    """A small reference traversal (40 places x 128 pixels) and a noisy query of it.

    Returns ``(X, y, query)``: reference rows, place labels 0..39, query rows.
    """
    rng = np.random.RandomState(0)
    X = rng.rand(40, 128).astype(np.float32)
    query = (X + 0.05 * rng.rand(40, 128)).astype(np.float32)
    return X, np.arange(40), query
