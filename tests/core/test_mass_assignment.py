"""Mass assignment through the feedthrough-compensated accelerometer loop, against
independent computations: the controller's recursion stepped here, and the loop's
continuous equivalent by the matrix logarithm."""

import numpy as np
import pytest

from sma_nodes.core.control.layout_loops import compensated_loop, spectral_radius
from sma_nodes.core.control.mass_assignment import feedthrough_margin, mass_assignment
from sma_nodes.core.dynamics.layout import Layout
from sma_nodes.core.dynamics.structure import Structure
from sma_nodes.core.support.errors import DesignError

from .sampled_loops import effective_by_logm, moved_entries, sampled_plant

DT = 0.2
ACCELEROMETERS = tuple((d, "acceleration") for d in (1, 2, 3))
EVERY_MASS = Layout(3, ACCELEROMETERS, (1, 2, 3))
TIP = Layout(3, ACCELEROMETERS, (3,))


def with_layout(structure: Structure, layout: Layout) -> Structure:
    return Structure(structure.M, structure.D, structure.K, layout.input_matrix())


def acceleration_output(structure: Structure, layout: Layout):
    """``(Ca, Da)`` of the accelerometers: ``z'' = M^-1 (B u - K z - D z')`` at their DOFs."""
    Minv = np.linalg.inv(structure.M)
    rows = [dof - 1 for dof, _ in layout.channels]
    Ca = np.hstack([-Minv @ structure.K, -Minv @ structure.D])[rows]
    return Ca, (Minv @ structure.B)[rows]


def stepped_response(structure, layout, gain, feedthrough_estimate, excitation):
    """The displacements of the rig's loop stepped sample by sample, as the controller runs it:
    read ``a[k]`` before the hold update, then
    ``u[k] = (I + F3 Da_hat)^-1 (u_c - F3 (a[k] - Da_hat u[k-1]))``, then hold ``u[k]``."""
    Ad, Bd = sampled_plant(structure, DT)
    Ca, Da = acceleration_output(structure, layout)
    x, held = np.zeros(2 * structure.dofs), np.zeros(layout.inputs)
    solve = np.linalg.inv(np.eye(layout.inputs) + gain @ feedthrough_estimate)
    out = []
    for u_c in excitation:
        out.append(x[: structure.dofs].copy())
        a = Ca @ x + Da @ held
        u = solve @ (u_c - gain @ (a - feedthrough_estimate @ held))
        x, held = Ad @ x + Bd @ u, u
    return np.array(out)


@pytest.mark.parametrize("layout", [EVERY_MASS, TIP], ids=["every_mass", "tip"])
@pytest.mark.parametrize("error", [0.0, 0.05, -1.0])
def test_the_loop_is_the_controllers_recursion(paper_structure, rng, layout, error):
    model = with_layout(paper_structure, layout)
    gain = 0.7 * rng.standard_normal((layout.inputs, layout.outputs))
    excitation = rng.standard_normal((60, layout.inputs))
    _, Da = acceleration_output(model, layout)
    expected = stepped_response(model, layout, gain, (1 + error) * Da, excitation)
    loop = compensated_loop(model, DT, layout, gain, error)
    state, got = np.zeros(loop.A.shape[0]), []
    for u_c in excitation:
        got.append(loop.C @ state)
        state = loop.A @ state + loop.B @ u_c
    np.testing.assert_allclose(got, expected, atol=1e-12 * np.abs(expected).max())


def test_adding_mass_lands_within_3_percent_and_the_hold_adds_damping(paper_structure):
    """``M-bar = 2 M`` on every mass; the half-sample delay of the hold adds
    ``(dt / 2) F3 M^-1 K`` to the damping, i.e. ``D -> (1 + 2 f) D`` for ``beta = dt / 4``."""
    model = with_layout(paper_structure, EVERY_MASS)
    design = mass_assignment(model, DT, EVERY_MASS, 2.0)
    np.testing.assert_array_equal(design.gain, np.eye(3))
    assert np.abs(design.held_poles).max() < 1e-12  # exact compensation: the held force decouples
    # independently: the structural block alone, u = (I + F3 Da)^-1 (u_c - F3 Ca x)
    Ad, Bd = sampled_plant(model, DT)
    Ca, Da = acceleration_output(model, EVERY_MASS)
    solve = np.linalg.inv(np.eye(3) + design.gain @ Da)
    M, D, K, _ = effective_by_logm(Ad - Bd @ solve @ design.gain @ Ca, Bd @ solve, model.B, DT)
    for name, independent in (("M", M), ("D", D), ("K", K)):
        np.testing.assert_allclose(getattr(design.achieved, name), independent, atol=1e-8)
    assert design.relative_error("M") == pytest.approx(0.0250, abs=1e-4)
    assert design.relative_error("K") == pytest.approx(0.0074, abs=1e-4)
    first_order = paper_structure.D + DT / 2 * design.gain @ paper_structure.K
    np.testing.assert_allclose(D, first_order, atol=0.02 * np.abs(first_order).max())
    np.testing.assert_allclose(np.diag(D) / np.diag(paper_structure.D), 3.0, rtol=0.01)
    assert design.spectral_radius == pytest.approx(0.98521, abs=1e-5)
    assert design.margin == (-1.0, 1.0)  # no instability for |e| <= 1, the naive loop included


def test_a_five_percent_feedthrough_error_keeps_the_loop_stable(paper_structure):
    model = with_layout(paper_structure, EVERY_MASS)
    gain = 0.5 * np.eye(3)  # M-bar = 1.5 M
    radii = [
        spectral_radius(compensated_loop(model, DT, EVERY_MASS, gain, e)) for e in (-0.05, 0.05)
    ]
    assert radii == pytest.approx([0.98708, 0.98664], abs=1e-5)
    design = mass_assignment(model, DT, EVERY_MASS, 1.5, feedthrough_error=0.05)
    assert np.abs(design.held_poles).max() == pytest.approx(0.0187, abs=1e-4)
    assert design.relative_error("M") < 0.02


def test_the_naive_loop_has_negative_real_poles_and_no_continuous_equivalent(paper_structure):
    model = with_layout(paper_structure, EVERY_MASS)
    poles = np.linalg.eigvals(compensated_loop(model, DT, EVERY_MASS, np.eye(3), -1.0).A)
    negative_real = poles[(np.abs(poles.imag) < 1e-9) & (poles.real < 0)]
    assert negative_real.size == 3 and np.all(np.abs(negative_real + 1) < 0.2)  # near -f
    with pytest.raises(DesignError, match="no second-order equivalent.*real and non-positive"):
        mass_assignment(model, DT, EVERY_MASS, 2.0, feedthrough_error=-1.0)


def test_removing_mass_is_marginal_and_removing_more_is_unstable(paper_structure):
    model = with_layout(paper_structure, EVERY_MASS)
    half = mass_assignment(model, DT, EVERY_MASS, 0.5)
    assert half.spectral_radius == pytest.approx(0.99994, abs=1e-5)
    low, high = half.margin
    # underestimating Da by 0.2 % already destabilises it
    assert -0.003 < low < 0 and high == pytest.approx(0.398, abs=1e-3)
    assert spectral_radius(compensated_loop(model, DT, EVERY_MASS, half.gain, low - 1e-3)) >= 1
    with pytest.raises(DesignError, match=r"unstable even with the exact feedthrough.*1\.3094"):
        mass_assignment(model, DT, EVERY_MASS, 0.2)


def test_one_actuator_assigns_M33_and_reports_the_damping_it_moves(paper_structure):
    model = with_layout(paper_structure, TIP)
    design = mass_assignment(model, DT, TIP, 2.0)
    assert np.count_nonzero(design.gain) == 1 and design.gain[0, 2] == 1.0
    Ad, Bd = sampled_plant(model, DT)
    Ca, Da = acceleration_output(model, TIP)
    solve = np.linalg.inv(np.eye(1) + design.gain @ Da)
    M, D, K, residual = effective_by_logm(
        Ad - Bd @ solve @ design.gain @ Ca, Bd @ solve, model.B, DT
    )
    assert residual < 1e-10
    assert M[2, 2] == pytest.approx(1.9797, abs=1e-4)
    independent = {"M": M, "D": D, "K": K}
    expected = moved_entries(model, independent)
    assert {(m.matrix, m.row, m.column) for m in design.spillover.moves} == expected
    for move in design.spillover.moves:
        assert move.closed_loop == pytest.approx(
            independent[move.matrix][move.row, move.column], abs=1e-7
        )
        assert move.assigned == ((move.matrix, move.row, move.column) == ("M", 2, 2))
    # first order: the hold adds (dt / 2) K[3, :] to row 3 of D only, so D is not symmetric
    assert D[2, 1] == pytest.approx(-0.5 - DT / 2 * 10, abs=0.05)
    assert D[2, 2] == pytest.approx(0.5 + DT / 2 * 10, abs=0.05)
    assert D[1, 2] == pytest.approx(-0.5, abs=0.05)


def test_an_unassignable_or_unreachable_mass_is_refused(paper_structure):
    displacements = Layout(3, ((1, "displacement"), (2, "displacement"), (3, "displacement")), (3,))
    with pytest.raises(DesignError, match="collocated with an accelerometer"):
        mass_assignment(with_layout(paper_structure, displacements), DT, displacements, 2.0)
    with pytest.raises(
        DesignError, match=r"^M-bar target -0.5 x M on M33 is not positive definite"
    ):
        mass_assignment(with_layout(paper_structure, TIP), DT, TIP, -0.5)
    with pytest.raises(DesignError, match="needs an acceleration channel"):
        compensated_loop(
            with_layout(paper_structure, displacements), DT, displacements, np.zeros((1, 3))
        )


def test_the_feedthrough_margin_ends_where_the_loop_turns_unstable(paper_structure):
    model = with_layout(paper_structure, TIP)
    gain = np.zeros((1, 3))
    gain[0, 2] = -0.5  # M33 from 1 to 0.5

    def radius(error):
        return spectral_radius(compensated_loop(model, DT, TIP, gain, error))

    low, high = feedthrough_margin(model, DT, TIP, gain)
    assert low == -1.0 and radius(-1.0) < 1  # even the naive loop is stable here
    assert high == pytest.approx(0.4712, abs=1e-3)
    assert radius(high) < 1 <= radius(high + 2e-4)
    with pytest.raises(DesignError, match="unstable even with the exact feedthrough"):
        feedthrough_margin(model, DT, TIP, 4 * gain)
