"""The plant refuses a bad ``clock_every`` (samples between /clock messages) and keeps its value."""

import pytest
from rclpy.parameter import Parameter

from sma_nodes.core.support.errors import SmaError
from sma_nodes.nodes.plant_simulator import PlantSimulator

DEFAULT = 50


@pytest.fixture
def plant(rclpy_context):
    node = PlantSimulator(context=rclpy_context)
    yield node
    node.destroy_node()


@pytest.mark.parametrize(
    "value, reason",
    [
        (0, "clock_every must be an integer >= 1, got 0"),
        (-1, "clock_every must be an integer >= 1, got -1"),
        (-50, "clock_every must be an integer >= 1, got -50"),
        # rclpy's own type check: the parameter was declared an integer
        (2.5, "Wrong parameter type, expected 'Type.INTEGER' got 'Type.DOUBLE'"),
        (50.0, "Wrong parameter type, expected 'Type.INTEGER' got 'Type.DOUBLE'"),
        ("50", "Wrong parameter type, expected 'Type.INTEGER' got 'Type.STRING'"),
        (True, "Wrong parameter type, expected 'Type.INTEGER' got 'Type.BOOL'"),
        ([5], "Wrong parameter type, expected 'Type.INTEGER' got 'Type.INTEGER_ARRAY'"),
    ],
)
def test_a_bad_clock_every_is_refused_with_its_reason_and_the_value_kept(plant, value, reason):
    (result,) = plant.set_parameters([Parameter("clock_every", value=value)])
    assert not result.successful
    assert result.reason == reason
    assert plant.get_parameter("clock_every").value == DEFAULT


@pytest.mark.parametrize("value", [1, 7, 10_000])
def test_a_positive_integer_clock_every_is_taken(plant, value):
    (result,) = plant.set_parameters([Parameter("clock_every", value=value)])
    assert result.successful, result.reason
    assert plant.get_parameter("clock_every").value == value


@pytest.mark.parametrize("value", [0, -1])
def test_a_bad_clock_every_at_start_up_fails_the_node_with_its_reason(rclpy_context, value):
    with pytest.raises(SmaError, match=f"clock_every must be an integer >= 1, got {value}"):
        node = PlantSimulator(
            context=rclpy_context, parameter_overrides=[Parameter("clock_every", value=value)]
        )
        node.destroy_node()
