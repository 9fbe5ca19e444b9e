"""Fixtures shared by the test modules."""

from pathlib import Path

import pytest

SHARED_DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"


@pytest.fixture(scope="session")
def shared_data():
    """The real traversals of ``../shared/data``; skip the test where absent."""
    if not SHARED_DATA.is_dir():
        pytest.skip(f"real traversal data not found at {SHARED_DATA}")
    return SHARED_DATA
