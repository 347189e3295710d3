import numpy as np
import pytest

from sma_nodes.core.control.design import (
    check_loop,
    closed_loop,
    design_gain,
    effective_structure,
)
from sma_nodes.core.dynamics.statespace import sampled_structure
from sma_nodes.core.support.errors import DesignError


@pytest.mark.parametrize("mode", ["full_state", "position"])
def test_sampled_loop_has_the_assigned_stiffness(paper_structure, mode):
    design = design_gain(paper_structure, 0.2, mode, 0.05)
    achieved = effective_structure(
        closed_loop(sampled_structure(paper_structure, 0.2), design.gain, mode)
    )
    target = 0.05 * paper_structure.K
    # within 1 % of every nonzero element, and of the largest for the zero ones
    assert np.all(
        np.abs(achieved.K - target)
        <= 0.01 * np.maximum(np.abs(target), np.abs(target).max() * 1e-6)
    )
    assert design.stiffness_error() < 1e-9
    assert design.spectral_radius < 1
    if mode == "full_state":
        np.testing.assert_allclose(achieved.D, np.sqrt(0.05) * paper_structure.D, atol=1e-9)


def test_the_continuous_design_misses_at_5_hz(paper_structure):
    naive = np.hstack([(0.05 - 1) * paper_structure.K, (np.sqrt(0.05) - 1) * paper_structure.D])
    achieved = effective_structure(
        closed_loop(sampled_structure(paper_structure, 0.2), naive, "full_state")
    )
    target_D = np.sqrt(0.05) * paper_structure.D
    # the hold acts like a half-sample delay: several times the damping target
    assert np.trace(achieved.D) > 5 * np.trace(target_D)
    assert np.abs(achieved.K - 0.05 * paper_structure.K).max() > 0.01 * 0.05 * 20


def test_position_design_leaves_the_damping_to_the_loop(paper_structure):
    design = design_gain(paper_structure, 0.2, "position", 0.05)
    assert design.gain.shape == (3, 3) and design.target_D is None
    # the digital loop adds damping (about 2.7 x open loop, see the physics notes)
    assert 2.0 < np.trace(design.achieved.D) / np.trace(paper_structure.D) < 3.5


def test_a_destabilising_gain_is_refused(paper_structure):
    plant = sampled_structure(paper_structure, 0.2)
    with pytest.raises(DesignError, match="not positive definite|unstable"):
        check_loop(closed_loop(plant, -1.1 * paper_structure.K, "position"), "position")


def test_a_gain_that_overshoots_the_sampled_loop_is_refused(paper_structure):
    plant = sampled_structure(paper_structure, 0.2)
    with pytest.raises(DesignError, match="unstable"):
        check_loop(closed_loop(plant, 8.0 * np.eye(3), "position"), "position")


@pytest.mark.parametrize(
    "mode, fraction, message",
    [
        ("open_loop", 0.05, "full_state' or 'position"),
        ("position", 0.0, r"\(0, 1\]"),
        ("position", 1.5, r"\(0, 1\]"),
    ],
)
def test_bad_design_requests_are_refused(paper_structure, mode, fraction, message):
    with pytest.raises(DesignError, match=message):
        design_gain(paper_structure, 0.2, mode, fraction)
