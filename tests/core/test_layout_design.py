"""SMA design for any layout against the exact sampled loop, computed independently here."""

import numpy as np
import pytest

from sma_nodes.core.control.design import design_gain
from sma_nodes.core.control.layout_design import assignable_statement, design_layout_gain
from sma_nodes.core.control.layout_loops import layout_loop
from sma_nodes.core.dynamics.controller import LAYOUT_LOOPS
from sma_nodes.core.dynamics.layout import Layout
from sma_nodes.core.dynamics.statespace import sampled_structure
from sma_nodes.core.dynamics.structure import Structure
from sma_nodes.core.support.errors import DesignError

from .sampled_loops import effective_by_logm, moved_entries, sampled_plant

DT = 0.2
EVERY_KIND = (
    (1, "displacement"), (2, "displacement"), (3, "displacement"),
    (1, "velocity"), (2, "velocity"), (3, "velocity"),
)  # fmt: skip
TIP_ACTUATOR = Layout(3, EVERY_KIND, (3,))
MIXED = Layout(
    3, ((1, "displacement"), (2, "acceleration"), (3, "displacement"), (3, "velocity")), (1, 3)
)


def with_layout(structure: Structure, layout: Layout) -> Structure:
    return Structure(structure.M, structure.D, structure.K, layout.input_matrix())


def exact_loop_structure(structure: Structure, layout: Layout, gain: np.ndarray):
    """Effective M, D, K of ``u = u_c - F y`` through a 5 Hz hold, by the matrix logarithm.

    Independent of the design's route (modal form, CBSI): see :mod:`.sampled_loops`.
    """
    n = structure.dofs
    Ad, Bd = sampled_plant(structure, DT)
    H = np.zeros((len(layout.channels), 2 * n))
    for row, (dof, kind) in enumerate(layout.channels):
        if kind != "acceleration":
            H[row, dof - 1 + (n if kind == "velocity" else 0)] = 1.0
    M, D, K, residual = effective_by_logm(Ad - Bd @ gain @ H, Bd, structure.B, DT)
    exact_loop_structure.residual = residual
    return M, D, K


def assert_spillover_is_independent(model, design, independent, assigned):
    """The design's spillover report lists exactly the entries the independent loop moves."""
    expected = moved_entries(model, independent)
    reported = {(name, i, j) for name, i, j, *_ in design.spillover.moves}
    assert reported == expected
    for name, i, j, _before, after, assigned_here in design.spillover.moves:
        assert after == pytest.approx(independent[name][i, j], abs=1e-7)
        assert assigned_here == ((name, i, j) in assigned)


@pytest.mark.parametrize(
    "loop, mode",
    [
        ("full_state", "full_state"),
        ("position", "position"),
        ("every_channel", "full_state"),
        ("displacement_channels", "position"),
    ],
)
def test_todays_layout_keeps_todays_gains_bit_for_bit(paper_structure, loop, mode):
    ours = design_layout_gain(paper_structure, DT, Layout.every_mass(3), loop, 0.05)
    today = design_gain(paper_structure, DT, mode, 0.05).gain
    fed_back = today.shape[1]
    np.testing.assert_array_equal(ours.gain[:, :fed_back], today)
    # the layout loops' gain is on the whole sensor vector [z; z']: zero on what is not fed back
    assert ours.gain.shape == (3, 6) if loop in LAYOUT_LOOPS else ours.gain.shape == today.shape
    assert not ours.gain[:, fed_back:].any()
    assert ours.assignment_error() < 1e-9
    # every K entry is assigned (and D with velocity feedback); the hold moves M
    assigned = {"K"} | ({"D"} if mode == "full_state" else set())
    for move in ours.spillover.moves:
        assert move.assigned == (move.matrix in assigned), move
    assert ours.spillover.largest("M") > 0.05


def test_one_actuator_assigns_K33_exactly_and_reports_every_entry_that_moves(paper_structure):
    model = with_layout(paper_structure, TIP_ACTUATOR)
    design = design_layout_gain(model, DT, TIP_ACTUATOR, "displacement_channels", 0.8)
    M, D, K = exact_loop_structure(model, TIP_ACTUATOR, design.gain)
    assert exact_loop_structure.residual < 1e-12  # one actuator: the solve is square
    assert K[2, 2] == pytest.approx(8.0, abs=1e-8)
    assert design.assignment_error() < 1e-9
    # the gain acts on z3 alone: actuator 1, channel z3
    assert np.count_nonzero(design.gain) == 1 and design.gain[0, 2] != 0
    assert_spillover_is_independent(model, design, {"M": M, "D": D, "K": K}, [("K", 2, 2)])
    # the hold's spillover: M33 about 0.986, D33 from 0.50 to about 0.69, K22 by -0.008 N/m
    assert M[2, 2] == pytest.approx(0.98596, abs=1e-5)
    assert D[2, 2] == pytest.approx(0.69370, abs=1e-5)
    assert design.spillover.largest("K") == pytest.approx(abs(K[1, 1] - 20.0), rel=1e-6)
    assert design.spillover.largest("K") == pytest.approx(0.00825, abs=1e-5)
    assert design.spillover.largest("K", assigned=True) == pytest.approx(2.0, abs=1e-8)


def test_the_continuous_rule_misses_the_sampled_loop_that_the_design_hits(paper_structure):
    """F = K-bar - K (the paper's Eq. 18 read in continuous time) lands off target at 5 Hz."""
    model = with_layout(paper_structure, TIP_ACTUATOR)
    continuous = np.zeros((1, 6))
    continuous[0, 2] = 8.0 - 10.0
    _, _, K = exact_loop_structure(model, TIP_ACTUATOR, continuous)
    assert K[2, 2] == pytest.approx(7.99588, abs=1e-5)
    design = design_layout_gain(model, DT, TIP_ACTUATOR, "displacement_channels", 0.8)
    assert design.gain[0, 2] == pytest.approx(-1.99589, abs=1e-5)


def test_velocity_feedback_holds_D33_where_the_hold_would_move_it(paper_structure):
    model = with_layout(paper_structure, TIP_ACTUATOR)
    design = design_layout_gain(model, DT, TIP_ACTUATOR, "every_channel", 0.8)
    M, D, K = exact_loop_structure(model, TIP_ACTUATOR, design.gain)
    assert K[2, 2] == pytest.approx(8.0, abs=1e-8)
    assert D[2, 2] == pytest.approx(np.sqrt(0.8) * 0.5, abs=1e-8)
    assert np.count_nonzero(design.gain) == 2 and design.gain[0, 5] != 0
    assert_spillover_is_independent(
        model, design, {"M": M, "D": D, "K": K}, [("K", 2, 2), ("D", 2, 2)]
    )


def test_an_unreachable_stiffness_is_refused_in_one_line(paper_structure):
    model = with_layout(paper_structure, TIP_ACTUATOR)
    with pytest.raises(DesignError, match=r"^K-bar target K33 = 0.5 is unreachable.*K33 > 6.667$"):
        design_layout_gain(model, DT, TIP_ACTUATOR, "displacement_channels", 0.05)


def test_the_nearest_reachable_stiffness_keeps_the_stated_margin(paper_structure):
    model = with_layout(paper_structure, TIP_ACTUATOR)
    design = design_layout_gain(
        model, DT, TIP_ACTUATOR, "displacement_channels", 0.05, nearest=True, margin=0.2
    )
    # Schur bound 20/3, open-loop complement 10 - 20/3: the nearest K33 is 20/3 + 0.2 * 10/3
    assert design.targets["K"][0, 0] == pytest.approx(20 / 3 + 0.2 * 10 / 3, rel=1e-12)
    _, _, K = exact_loop_structure(model, TIP_ACTUATOR, design.gain)
    assert K[2, 2] == pytest.approx(22 / 3, abs=1e-8)
    assert "least-squares nearest K33" in design.choice
    assert np.linalg.eigvalsh(0.5 * (K + K.T)).min() > 0


def test_a_mixed_layout_assigns_its_collocated_blocks(paper_structure):
    model = with_layout(paper_structure, MIXED)
    design = design_layout_gain(model, DT, MIXED, "every_channel", 0.8)
    M, D, K = exact_loop_structure(model, MIXED, design.gain)
    # every entry of the block, K31 as well as K13 (the loop is not exactly symmetric)
    for i, j in [(0, 0), (0, 2), (2, 0), (2, 2)]:
        assert K[i, j] == pytest.approx(0.8 * paper_structure.K[i, j], abs=1e-8)
    assert design.assignment_error() < 1e-9
    assert D[2, 2] == pytest.approx(np.sqrt(0.8) * paper_structure.D[2, 2], abs=1e-8)
    assert_spillover_is_independent(
        model,
        design,
        {"M": M, "D": D, "K": K},
        [("K", 0, 0), ("K", 0, 2), ("K", 2, 0), ("K", 2, 2), ("D", 2, 2)],
    )
    # nothing feeds back the accelerometer
    assert np.all(design.gain[:, 1] == 0)
    assert design.spectral_radius < 1


def test_a_layout_that_assigns_nothing_is_refused(paper_structure):
    apart = Layout(3, ((1, "displacement"), (2, "displacement"), (1, "velocity")), (3,))
    model = with_layout(paper_structure, apart)
    for loop in LAYOUT_LOOPS:
        with pytest.raises(DesignError, match="assigns nothing: no actuator is collocated"):
            design_layout_gain(model, DT, apart, loop, 0.5)


def compensated_loop_structure(structure: Structure, layout: Layout, gain: np.ndarray):
    """Effective M, D, K of the exactly compensated loop, by the matrix logarithm.

    With ``Da_hat = Da`` the command is ``u = (I + F Da)^-1 (u_c - F C x)`` (``C`` the
    continuous output matrix of every channel, ``a = Ca x + Da u``): a loop of order 2N.
    """
    n = structure.dofs
    Minv = np.linalg.inv(structure.M)
    C = np.zeros((len(layout.channels), 2 * n))
    Da = np.zeros((len(layout.channels), layout.inputs))
    for row, (dof, kind) in enumerate(layout.channels):
        if kind == "acceleration":
            C[row] = np.hstack([-Minv @ structure.K, -Minv @ structure.D])[dof - 1]
            Da[row] = (Minv @ structure.B)[dof - 1]
        else:
            C[row, dof - 1 + (n if kind == "velocity" else 0)] = 1.0
    Ad, Bd = sampled_plant(structure, DT)
    solve = np.linalg.inv(np.eye(layout.inputs) + gain @ Da)
    M, D, K, _ = effective_by_logm(Ad - Bd @ solve @ gain @ C, Bd @ solve, structure.B, DT)
    return M, D, K


EVERY_KIND_AT_THE_TIP = Layout(
    3,
    ((1, "displacement"), (2, "displacement"), (3, "displacement"), (3, "velocity"),
     (3, "acceleration")),
    (3,),
)  # fmt: skip


def test_every_channel_holds_mass_damping_and_stiffness_at_the_tip(paper_structure):
    """M33, D33 and K33 all on target in the exact sampled loop, where without the
    accelerometer's gain the hold moves M33 to 1.013."""
    layout = EVERY_KIND_AT_THE_TIP
    model = with_layout(paper_structure, layout)
    design = design_layout_gain(model, DT, layout, "every_channel", 0.8)
    M, D, K = compensated_loop_structure(model, layout, design.gain)
    assert M[2, 2] == pytest.approx(1.0, abs=1e-8)
    assert D[2, 2] == pytest.approx(np.sqrt(0.8) * 0.5, abs=1e-8)
    assert K[2, 2] == pytest.approx(8.0, abs=1e-8)
    assert np.count_nonzero(design.gain) == 3 and design.gain[0, 4] != 0
    assert_spillover_is_independent(
        model, design, {"M": M, "D": D, "K": K}, [("K", 2, 2), ("D", 2, 2), ("M", 2, 2)]
    )
    assert design.spillover.largest("K") == pytest.approx(0.0117, abs=1e-4)
    without = design_layout_gain(
        with_layout(paper_structure, TIP_ACTUATOR), DT, TIP_ACTUATOR, "every_channel", 0.8
    )
    assert without.achieved.M[2, 2] == pytest.approx(1.0130, abs=1e-4)


def test_adding_mass_at_the_tip_with_damping_held_is_unstable(paper_structure):
    """One actuator holds D33 but not D32, which the mass gain and the hold move."""
    model = with_layout(paper_structure, EVERY_KIND_AT_THE_TIP)
    with pytest.raises(DesignError, match=r"^the every_channel loop is unstable: .* 1\.0219 >= 1$"):
        design_layout_gain(model, DT, EVERY_KIND_AT_THE_TIP, "every_channel", 0.8, mass_factor=2)


EVERY_KIND_EVERYWHERE = Layout(
    3,
    tuple((d, kind) for kind in ("displacement", "velocity", "acceleration") for d in (1, 2, 3)),
    (1, 2, 3),
)


@pytest.mark.parametrize("mass_factor", [2.0, 0.5])
def test_every_kind_on_every_mass_assigns_all_three_matrices(paper_structure, mass_factor):
    layout = EVERY_KIND_EVERYWHERE
    model = with_layout(paper_structure, layout)
    design = design_layout_gain(model, DT, layout, "every_channel", 0.8, mass_factor=mass_factor)
    M, D, K = compensated_loop_structure(model, layout, design.gain)
    np.testing.assert_allclose(M, mass_factor * paper_structure.M, atol=1e-8)
    np.testing.assert_allclose(D, np.sqrt(0.8) * paper_structure.D, atol=1e-8)
    np.testing.assert_allclose(K, 0.8 * paper_structure.K, atol=1e-8)
    assert all(move.assigned for move in design.spillover.moves)
    assert design.spectral_radius < 1


def test_a_mass_factor_must_be_positive_and_assignable(paper_structure):
    model = with_layout(paper_structure, EVERY_KIND_AT_THE_TIP)
    with pytest.raises(DesignError, match="mass factor must be positive, got 0"):
        design_layout_gain(model, DT, EVERY_KIND_AT_THE_TIP, "every_channel", 0.8, mass_factor=0)
    for layout, loop in [
        (EVERY_KIND_AT_THE_TIP, "displacement_channels"),
        (TIP_ACTUATOR, "every_channel"),
        (Layout.every_mass(3), "full_state"),
    ]:
        with pytest.raises(DesignError, match=r"^a mass factor \(2\) needs the every_channel loop"):
            design_layout_gain(
                with_layout(paper_structure, layout), DT, layout, loop, 0.8, mass_factor=2
            )


def test_todays_mode_names_are_refused_on_another_layout(paper_structure):
    model = with_layout(paper_structure, TIP_ACTUATOR)
    with pytest.raises(DesignError, match="must be one of every_channel, displacement_channels"):
        design_layout_gain(model, DT, TIP_ACTUATOR, "full_state", 0.8)


def test_the_displacement_and_velocity_loop_refuses_an_acceleration_gain(paper_structure):
    model = with_layout(paper_structure, MIXED)
    gain = np.zeros((2, 4))
    gain[0, 1] = 0.1  # the accelerometer at DOF 2
    with pytest.raises(DesignError, match="feedthrough-compensated"):
        layout_loop(sampled_structure(model, DT), gain, MIXED)


def test_the_layout_statement_gives_the_assignable_entries_and_bounds(paper_structure):
    assert assignable_statement(TIP_ACTUATOR, with_layout(paper_structure, TIP_ACTUATOR)) == [
        "K-bar: 1 of 6 symmetric entries assignable, K33 > 6.67 N/m for a positive-definite loop",
        "D-bar: 1 of 6 symmetric entries assignable, D33 > 0.333 N s/m for a positive-definite "
        "loop",
        "M-bar: 0 of 6 symmetric entries assignable (no actuator collocated with an acceleration "
        "sensor)",
    ]
    # DOF 1 and 3 collocated, DOF 2 not: the Schur bound is 10^2 / 20 on every entry
    assert assignable_statement(MIXED, with_layout(paper_structure, MIXED)) == [
        "K-bar: 3 of 6 symmetric entries assignable (K11, K13, K33), a positive-definite loop "
        "while their block minus [5 5; 5 5] N/m is positive definite",
        "D-bar: 1 of 6 symmetric entries assignable, D33 > 0.333 N s/m for a positive-definite "
        "loop",
        "M-bar: 0 of 6 symmetric entries assignable (no actuator collocated with an acceleration "
        "sensor)",
    ]
    assert assignable_statement(Layout.every_mass(3), paper_structure)[0] == (
        "K-bar: 6 of 6 symmetric entries assignable; the assigned matrix must stay positive definite"
    )
