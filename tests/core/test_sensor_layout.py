"""The sensor and actuator layout of the config: defaults, matrices, and refusals."""

import dataclasses

import numpy as np
import pytest
import yaml

from sma_nodes.core.dynamics.layout import Layout, identifiability, output_equation
from sma_nodes.core.dynamics.statespace import continuous_state_space
from sma_nodes.core.experiment.config import CampaignConfig, config_from_dict
from sma_nodes.core.support.errors import ConfigError

ACCELEROMETERS = [[1, "acceleration"], [2, "acceleration"], [3, "acceleration"]]


def test_the_default_layout_is_todays():
    layout = CampaignConfig().layout
    assert layout == Layout.every_mass(3) and layout.is_every_mass
    assert layout.channels == (
        (1, "displacement"),
        (2, "displacement"),
        (3, "displacement"),
        (1, "velocity"),
        (2, "velocity"),
        (3, "velocity"),
    )
    assert layout.actuators == (1, 2, 3)
    Hd, Hv, Ha = layout.influence()
    np.testing.assert_array_equal(np.vstack([Hd.T, Hv.T]), np.eye(6))  # y = [z; z']
    np.testing.assert_array_equal(Ha, np.zeros((6, 3)))
    np.testing.assert_array_equal(layout.input_matrix(), np.eye(3))
    assert layout.identified_channels == (0, 1, 2)  # the displacements, as ever
    assert layout.markov_delay == 0


def test_a_layout_from_the_config_gives_eq2_and_b():
    config = config_from_dict(
        {
            "sensors": {"channels": [[2, "displacement"], [3, "velocity"], [1, "acceleration"]]},
            "actuators": {"dofs": [3, 1]},
        }
    )
    layout = config.layout
    Hd, Hv, Ha = layout.influence()
    np.testing.assert_array_equal(Hd, [[0, 1, 0], [0, 0, 0], [0, 0, 0]])
    np.testing.assert_array_equal(Hv, [[0, 0, 0], [0, 0, 1], [0, 0, 0]])
    np.testing.assert_array_equal(Ha, [[0, 0, 0], [0, 0, 0], [1, 0, 0]])
    np.testing.assert_array_equal(layout.input_matrix(), [[0, 1], [0, 0], [1, 0]])
    assert (layout.outputs, layout.inputs, layout.markov_delay) == (3, 2, 1)
    np.testing.assert_array_equal(layout.identified_orders(), [0, 1, 2])


def test_a_layout_survives_the_yaml_round_trip():
    config = config_from_dict({"sensors": {"channels": ACCELEROMETERS}, "actuators": {"dofs": [3]}})
    again = config_from_dict(yaml.safe_load(yaml.safe_dump(config.to_dict())))
    assert again == config and again.layout.actuators == (3,)


@pytest.mark.parametrize(
    "data, message",
    [
        (
            {"sensors": {"channels": [[4, "acceleration"]]}},
            r"cfg.yaml: sensors.channels: DOF 4 is out of range 1..3 in \[4, 'acceleration'\]",
        ),
        (
            {"sensors": {"channels": [[1, "strain"]]}},
            r"cfg.yaml: sensors.channels: unknown kind 'strain' in \[1, 'strain'\]",
        ),
        (
            {"sensors": {"channels": [[1, "velocity"], [2, "velocity"], [1, "velocity"]]}},
            r"cfg.yaml: sensors.channels: channel \[1, 'velocity'\] appears twice",
        ),
        (
            {"sensors": {"channels": [1, 2]}},
            r"cfg.yaml: sensors.channels: expected a list of \[dof, kind\] pairs, got \[1, 2\]",
        ),
        ({"sensors": {"channels": []}}, r"cfg.yaml: sensors.channels: no sensor channel"),
        ({"actuators": {"dofs": []}}, r"cfg.yaml: actuators.dofs: no actuator"),
        (
            {"actuators": {"dofs": [0, 1]}},
            r"cfg.yaml: actuators.dofs: DOF 0 is out of range 1..3 in \[0, 1\]",
        ),
        ({"actuators": {"dofs": [2, 2]}}, r"cfg.yaml: actuators.dofs: an actuator appears twice"),
        ({"actuators": {"dofs": 3}}, r"cfg.yaml: actuators.dofs: expected a list of DOFs, got 3"),
    ],
)
def test_a_bad_layout_is_refused_naming_the_key_and_the_value(data, message):
    with pytest.raises(ConfigError, match=message):
        config_from_dict(data, source="cfg.yaml")


def test_the_output_equation_reads_each_kind_of_the_state_and_its_derivative(paper_structure, rng):
    layout = Layout(3, ((3, "displacement"), (1, "velocity"), (2, "acceleration")), (2, 3))
    structure = dataclasses.replace(paper_structure, B=layout.input_matrix())
    C, D = output_equation(structure, layout)
    A, B = continuous_state_space(structure)
    x, u = rng.standard_normal(6), rng.standard_normal(2)
    derivative = A @ x + B @ u  # [z'; z'']
    np.testing.assert_allclose(C @ x + D @ u, [x[2], x[3], derivative[4]], rtol=1e-13, atol=1e-13)


def test_a_layout_too_small_for_the_validation_orders_is_refused():
    with pytest.raises(
        ConfigError,
        match=r"cfg.yaml: identification.validation_orders: 16 exceeds the highest order "
        r"observer order 10 can identify with 1 outputs \(10\)",
    ):
        config_from_dict({"sensors": {"channels": [[3, "acceleration"]]}}, source="cfg.yaml")


@pytest.mark.parametrize(
    "channels, actuators, level, reason",
    [
        (None, None, "full", "every DOF of 3 is sensed; an actuator on every DOF"),
        (
            ((1, "velocity"), (2, "velocity"), (3, "acceleration")),
            (1,),
            "full",
            "every DOF of 3 is sensed; 1 actuator(s) for 3 DOF (at DOF 1, collocated with "
            "sensors): the symmetry of M and K closes the solve; accelerometers read before the "
            "hold update (Hankel from the 2nd Markov parameter)",
        ),
        (
            ((1, "displacement"), (2, "velocity"), (2, "acceleration")),
            (1, 2, 3),
            "modal",
            "DOF 3 carries no sensor: the mode shapes are known at DOF 1, 2 only",
        ),
        (
            ((2, "acceleration"), (3, "acceleration")),
            (3,),
            "nothing",
            "16 exceeds the highest order observer order 6 can identify with 2 outputs (12)",
        ),
    ],
)
def test_the_identifiability_statement_says_what_and_why(channels, actuators, level, reason):
    layout = Layout.from_config(3, channels, actuators)
    verdict = identifiability(layout, observer_order=6, validation_order=16)
    assert (verdict.level, verdict.reason) == (level, reason)
