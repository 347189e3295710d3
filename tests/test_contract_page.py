"""docs/connecting_a_rig.md against the contract in sma_msgs_py: the page cannot drift from the code."""

import dataclasses
import re
from pathlib import Path

import pytest

from sma_msgs_py import contract, topics
from sma_msgs_py.convert import MessageError, TrialInfo, read_trial, trial_message
from sma_nodes.identifier.lifecycle import EARLY_LIMIT
from sma_nodes.nodes import sma_controller
from sma_nodes.nodes.identifier_node import Identifier
from sma_nodes.nodes.plant_simulator import PlantSimulator

PAGE = Path(__file__).resolve().parent.parent / "docs" / "connecting_a_rig.md"
INFO = TrialInfo("rig", 7, "design", 0, 2004, 100, 5.0, "design", "running", 3, 0, "")


def table(heading: str) -> list[list[str]]:
    """The rows (cells, without backticks) of the first table under ``## heading``."""
    text = PAGE.read_text()
    start = text.index(f"## {heading}\n")
    rows = []
    for line in text[start:].splitlines()[1:]:
        if line.startswith("## "):
            break
        if line.startswith("|"):
            cells = re.split(r"(?<!\\)\|", line.strip().strip("|"))
            rows.append([cell.strip().replace("`", "") for cell in cells])
        elif rows:
            break
    return [row for row in rows[2:]]  # the header and its rule


def test_the_page_lists_every_announcement_key_with_its_type_and_unit_and_no_other():
    rows = table("The trial announcement")
    page = [(key, kind, unit) for key, kind, unit, _ in rows]
    code = [(f.name, f.type.__name__, f.unit) for f in contract.TRIAL_FIELDS]
    assert page == code


def test_the_nodes_require_exactly_the_contract_s_announcement_keys():
    assert [f.name for f in dataclasses.fields(TrialInfo)] == [
        f.name for f in contract.TRIAL_FIELDS
    ]
    message = trial_message(INFO, 0)
    assert read_trial(message) == INFO
    # today's layout is announced without the layout's keys, as before they existed
    required = [f for f in contract.TRIAL_FIELDS if f.required]
    assert [kv.key for kv in message.status[0].values] == [f.name for f in required]
    assert [f.name for f in contract.TRIAL_FIELDS if not f.required] == ["sensors", "actuators"]
    for index, f in enumerate(required):
        message = trial_message(INFO, 0)
        del message.status[0].values[index]
        with pytest.raises(MessageError, match=f"'{f.name}' is missing"):
            read_trial(message)


@pytest.mark.parametrize(
    "key, value, reason",
    [
        ("trial", "x", "not of type int"),
        ("rate_hz", "fast", "not of type float"),
        ("population", "spare", "not one of design, healthy, damaged"),
        ("state", "paused", "not one of running, complete, aborted"),
        ("samples", "0", "below 1"),
    ],
)
def test_a_malformed_announcement_value_is_refused_with_the_key_and_why(key, value, reason):
    message = trial_message(INFO, 0)
    for kv in message.status[0].values:
        if kv.key == key:
            kv.value = value
    with pytest.raises(MessageError, match=f"'{key}' is '{value}', {reason}"):
        read_trial(message)


def test_the_page_lists_every_sample_field_with_its_stream_type_and_unit():
    page = [(field, on, kind, unit) for field, on, kind, unit, _ in table("Sample messages")]
    code = [(f.name, "every sample", f.type.__name__, f.unit) for f in contract.SAMPLE_HEADER]
    code += [
        (f.name, stream.topic, f.type.__name__, f.unit)
        for stream in contract.SAMPLE_STREAMS
        for f in stream.arrays
    ]
    code += [
        (f.name, topics.ACCELERATIONS, f.type.__name__, f.unit)
        for f in contract.ACCELERATION_STREAM
    ]
    assert page == code


def test_the_page_lists_the_plant_s_endpoints_with_their_types_roles_and_qos():
    rows = table("What the plant writes, reads and serves")
    page = [(name, kind, role, required) for name, kind, role, required, _, _ in rows]
    code = [
        (e.name, e.type, e.role, "yes" if e.required else "no") for e in contract.PLANT_ENDPOINTS
    ]
    assert page == code
    for (*_, qos, _), endpoint in zip(rows, contract.PLANT_ENDPOINTS):
        if endpoint.qos is None:
            assert qos == "-"
            continue
        words = [p.name.lower().replace("_", " ") for p in (endpoint.qos.reliability,)]
        if endpoint.qos.durability.name != "SYSTEM_DEFAULT":
            words.append(endpoint.qos.durability.name.lower().replace("_", " "))
        words.append(f"keep last {endpoint.qos.depth}")
        assert qos == ", ".join(words), endpoint.name


def test_every_rig_name_the_page_gives_is_one_the_code_knows():
    known = set(topics.TOPIC_TYPES) | {topics.RESULT_RECORDS, topics.NEW_TRIAL, topics.DESIGN_GAIN}
    named = set(re.findall(r"`(/rig/[a-z_/]+|/clock)`", PAGE.read_text()))
    assert named - known == set()
    plant = {e.name for e in contract.PLANT_ENDPOINTS}
    assert plant <= named


def test_the_emulator_s_own_parameters_have_the_defaults_the_page_gives(rclpy_context):
    plant = PlantSimulator(context=rclpy_context)
    try:
        rows = table("The emulator's own parameters")
        assert {name: str(plant.get_parameter(name).value) for name, _, _ in rows} == {
            name: default for name, default, _ in rows
        }
    finally:
        plant.destroy_node()


def test_the_limits_on_the_page_are_the_code_s(rclpy_context):
    page = {where: default for _, default, where, _ in table("Limits")}
    identifier = Identifier(context=rclpy_context)
    try:
        grace = identifier.get_parameter("gap_grace_s").value
    finally:
        identifier.destroy_node()
    code = {
        "STREAM_QOS depth": topics.STREAM_QOS.depth,
        "EVENT_QOS depth": topics.EVENT_QOS.depth,
        "sma_controller": sma_controller._EARLY_BACKLOG,
        "EARLY_LIMIT": EARLY_LIMIT,
        "identifier gap_grace_s": grace,
    }
    assert {where: page[where] for where in code} == {k: str(v) for k, v in code.items()}


def test_a_plant_declares_its_layout_in_the_announcement():
    info = dataclasses.replace(
        INFO, sensors="1:acceleration,2:acceleration,3:acceleration", actuators="3"
    )
    message = trial_message(info, 0)
    assert {kv.key: kv.value for kv in message.status[0].values}["actuators"] == "3"
    read = read_trial(message)
    assert read == info
    assert read.channels == ((1, "acceleration"), (2, "acceleration"), (3, "acceleration"))
    assert read.actuator_dofs == (3,)
    # no layout declared: today's
    assert read_trial(trial_message(INFO, 0)).channels == tuple(
        [(d, "displacement") for d in (1, 2, 3)] + [(d, "velocity") for d in (1, 2, 3)]
    )
    assert read_trial(trial_message(INFO, 0)).actuator_dofs == (1, 2, 3)


@pytest.mark.parametrize(
    "key, value, reason",
    [
        ("sensors", "4:acceleration", "out of range 1..3"),
        ("sensors", "1:strain", "not <dof>:<kind>"),
        ("sensors", "1:velocity,1:velocity", "appears twice"),
        ("actuators", "0", "out of range 1..3"),
        ("actuators", "2,2", "appears twice"),
        ("actuators", "x", "not an integer"),
    ],
)
def test_a_malformed_layout_is_refused_with_the_key(key, value, reason):
    message = trial_message(dataclasses.replace(INFO, **{key: value}), 0)
    with pytest.raises(MessageError, match=f"'{key}' is '{value}': .*{reason}") as raised:
        read_trial(message)
    assert raised.value.kind == "layout"
