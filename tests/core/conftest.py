"""Fixtures of the core tests."""

import numpy as np
import pytest

from sma_nodes.core.dynamics.structure import Structure, chain_structure


@pytest.fixture
def rng():
    return np.random.default_rng(12345)


@pytest.fixture
def paper_structure() -> Structure:
    return chain_structure(1.0, 10.0, 0.0, 0.05, dofs=3)
