"""Known systems the core is checked against."""

import numpy as np

from sma_nodes.core.dynamics.statespace import DiscreteModel
from sma_nodes.core.dynamics.structure import Structure, chain_structure


def random_stable_system(rng, states=6, inputs=3, outputs=3, dt=0.2) -> DiscreteModel:
    """A random stable discrete MIMO system with lightly damped complex poles."""
    radius = rng.uniform(0.8, 0.97, states // 2)
    angle = rng.uniform(0.2, 2.5, states // 2)
    blocks = [
        r * np.array([[np.cos(a), np.sin(a)], [-np.sin(a), np.cos(a)]])
        for r, a in zip(radius, angle)
    ]
    A_modal = np.zeros((states, states))
    for i, block in enumerate(blocks):
        A_modal[2 * i : 2 * i + 2, 2 * i : 2 * i + 2] = block
    T = rng.standard_normal((states, states))
    A = T @ A_modal @ np.linalg.inv(T)
    return DiscreteModel(
        A=A,
        B=rng.standard_normal((states, inputs)),
        C=rng.standard_normal((outputs, states)),
        D=np.zeros((outputs, inputs)),
        dt=dt,
    )


def random_chain(rng, dofs) -> Structure:
    """A chain with random masses and springs, modes well below 2.5 Hz."""
    return chain_structure(
        rng.uniform(0.5, 2.0, dofs),
        rng.uniform(2.0, 20.0, dofs),
        rng.uniform(0, 0.05),
        rng.uniform(0.005, 0.05),
    )


def simulate(model: DiscreteModel, u) -> np.ndarray:
    """Noise-free response from rest, computed directly from the matrices."""
    x = np.zeros(model.A.shape[0])
    y = np.empty((u.shape[0], model.C.shape[0]))
    for k, uk in enumerate(u):
        y[k] = model.C @ x + model.D @ uk
        x = model.A @ x + model.B @ uk
    return y
