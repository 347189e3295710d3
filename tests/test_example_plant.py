"""examples/external_plant: written against sma_msgs_py alone, with the structure it says it has."""

import ast

import numpy as np

from sma_nodes.core.dynamics.statespace import sampled_structure
from sma_nodes.core.dynamics.structure import Structure, chain_stiffness

from .graph.external import EXAMPLE, example_module


def test_the_example_imports_nothing_of_sma_nodes():
    imported = set()
    for node in ast.walk(ast.parse(EXAMPLE.read_text())):
        if isinstance(node, ast.Import):
            imported |= {alias.name for alias in node.names}
        elif isinstance(node, ast.ImportFrom):
            imported.add(node.module)
    assert not {name for name in imported if name.split(".")[0] == "sma_nodes"}
    assert {name for name in imported if name.startswith("sma_msgs_py")} == {
        "sma_msgs_py",
        "sma_msgs_py.contract",
        "sma_msgs_py.convert",
    }


def test_the_example_s_chain_and_its_sampling_are_the_core_s():
    example = example_module()
    M, D, K = example.structure()
    np.testing.assert_array_equal(M, np.diag([1.0, 1.5, 0.8]))
    np.testing.assert_array_equal(K, chain_stiffness([12.0, 9.0, 11.0]))
    np.testing.assert_array_equal(D, 0.05 * K)
    A, B = example.sampled(M, D, K, 0.2)
    core = sampled_structure(Structure(M=M, D=D, K=K, B=np.eye(3)), 0.2)
    np.testing.assert_allclose(A, core.A, rtol=0, atol=1e-14)
    np.testing.assert_allclose(B, core.B, rtol=0, atol=1e-14)
