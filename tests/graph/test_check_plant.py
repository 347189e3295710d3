"""``sma-rig check-plant`` against the project's plant, the example rig, and plants that each break
one clause of the contract."""

import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from rclpy.qos import QoSProfile, ReliabilityPolicy

from sma_msgs_py import topics
from sma_msgs_py.contract import sample_period_ns
from sma_msgs_py.convert import trial_message
from sma_nodes.campaign.check_plant import CLAUSES
from sma_nodes.campaign.launcher import start_node, write_params_file

from .external import domain_env, example_module, start_example_plant
from .harness import InProcessGraph, RigClient, wait_until

pytestmark = pytest.mark.slow  # ROS graphs

PARAMS = (
    Path(__file__).resolve().parents[2] / "sma_nodes" / "sma_nodes" / "config" / "paper_params.yaml"
)
SAMPLES = 200
LINE = re.compile(r"(pass|FAIL)  ([^:]+): (.*)")


def check_plant(env, timeout_s=20) -> tuple[int, dict, str]:
    """``sma-rig check-plant`` on ``env``'s domain: its exit code, ``{clause: (passed, reason)}``
    and its whole output."""
    result = subprocess.run(
        [sys.executable, "-m", "sma_nodes.cli", "check-plant", "--timeout-s", str(timeout_s)],
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    clauses = {
        m[2]: (m[1] == "pass", m[3]) for m in map(LINE.fullmatch, result.stdout.splitlines()) if m
    }
    return result.returncode, clauses, result.stdout + result.stderr


def assert_passes(code, clauses, output):
    assert list(clauses) == list(CLAUSES), output
    assert code == 0 and all(passed for passed, _ in clauses.values()), output
    assert f"{SAMPLES} samples" in clauses["sample keys"][1], output


@pytest.mark.parametrize(
    "layout",
    [
        {},
        {
            "sensors.channels": "1:acceleration,2:acceleration,3:acceleration",
            "actuators.dofs": [3],
        },
    ],
    ids=["today's layout", "accelerometers, one actuator"],
)
def test_the_project_s_plant_keeps_the_contract(tmp_path, layout):
    env = domain_env()
    overrides = write_params_file(tmp_path / "overrides.yaml", {"trial.samples": SAMPLES, **layout})
    with open(tmp_path / "plant.log", "w") as log:
        plant = start_node("plant_simulator", (PARAMS, overrides), env=env, log=log)
        try:
            result = check_plant(env)
        finally:
            assert plant.stop() == 0, plant.exit_report()
    assert_passes(*result)


def test_the_example_rig_keeps_the_contract(tmp_path):
    env = domain_env()
    with open(tmp_path / "plant.log", "w") as log:
        plant = start_example_plant(env, log, readers=1, samples=SAMPLES)
        try:
            result = check_plant(env)
        finally:
            assert plant.stop() == 0, plant.exit_report()
    assert_passes(*result)


def test_without_a_plant_the_endpoints_fail_and_nothing_else_is_checked():
    code, clauses, output = check_plant(domain_env(), timeout_s=2)
    assert code == 1 and list(clauses) == list(CLAUSES), output
    assert clauses["endpoints"] == (
        False,
        "not found within 2 s: /rig/trial, /rig/sensors, /rig/actuator_command, "
        "service /rig/plant/new_trial",
    )
    assert {reason for passed, reason in list(clauses.values())[1:]} == {
        "not checked: the plant was not found"
    }


def test_with_the_rig_s_controller_running_it_stops_in_one_line(tmp_path):
    env = domain_env()
    overrides = write_params_file(tmp_path / "overrides.yaml", {"trial.samples": SAMPLES})
    with open(tmp_path / "nodes.log", "w") as log:
        nodes = [
            start_node(name, (PARAMS, overrides), env=env, log=log)
            for name in ("plant_simulator", "sma_controller")
        ]
        graph = InProcessGraph(int(env["ROS_DOMAIN_ID"]))
        try:
            client = graph.add(RigClient, name="test_client")
            graph.start()
            # the controller is up and has found the plant (its inputs matched)
            wait_until(lambda: client.connected("sma_controller"), 60, "the controller")
            code, clauses, output = check_plant(env)
        finally:
            graph.close()
            codes = [node.stop() for node in nodes]
    assert code == 2 and clauses == {}, output
    (line,) = output.strip().splitlines()
    assert re.fullmatch(
        r"sma-rig: error: (/rig/sma_controller|another node) writes /rig/actuator_command: "
        r"check-plant plays the controller, stop that one first",
        line,
    ), output
    assert codes == [0, 0]


# --- plants that each break one clause -------------------------------------------------------

example = example_module()


class NoNote(example.ExternalPlant):
    """Its announcements lack ``note``."""

    def announce(self):
        msg = trial_message(self.info, self.now_ns)
        msg.status[0].values = [kv for kv in msg.status[0].values if kv.key != "note"]
        self.announcements.publish(msg)


class UnorderedKeys(example.ExternalPlant):
    """Samples 3 and 4 swap their keys (and it takes their commands by those keys)."""

    def key(self):
        key = super().key()
        return type(key)(key.rig, key.trial, {3: 4, 4: 3}.get(key.index, key.index))


class WrongRate(example.ExternalPlant):
    """Announces 5 Hz, stamps its samples at 10 Hz."""

    def period_ns(self):
        return sample_period_ns(10.0)


class FreeRunning(example.ExternalPlant):
    """Steps on a 100 Hz wall-clock timer instead of waiting for commands."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.create_timer(0.01, self.tick)

    def on_command(self, msg):
        pass

    def tick(self):
        if self.info is not None and self.info.state == "running":
            self.advance(np.zeros(self.dofs))


class BestEffortCommands(example.ExternalPlant):
    """Reads the commands best-effort."""

    command_qos = QoSProfile(depth=5000, reliability=ReliabilityPolicy.BEST_EFFORT)


@pytest.mark.parametrize(
    "plant, clause, reason",
    [
        (NoNote, "announcement", "running: field 'note' is missing"),
        (
            UnorderedKeys,
            "sample keys",
            r"sample 3 in arrival order has key rig/\d+/4, expected rig/\d+/3",
        ),
        (
            WrongRate,
            "rate",
            "sample 1 is stamped 100000000 ns after sample 0; at rate_hz 5 the step is 200000000 ns",
        ),
        (
            FreeRunning,
            "lockstep",
            r"a second sample came [\d.]+ s after the first while its command was held back",
        ),
        (
            BestEffortCommands,
            "qos",
            f"{topics.ACTUATOR} asks for best_effort/volatile, the contract says reliable/volatile",
        ),
    ],
    ids=lambda value: value.__name__ if isinstance(value, type) else None,
)
def test_a_plant_that_breaks_one_clause_fails_that_clause_alone_with_its_reason(
    plant, clause, reason
):
    env = domain_env()
    graph = InProcessGraph(int(env["ROS_DOMAIN_ID"]))
    try:
        graph.add(plant, parameters={"readers": 1, "samples": SAMPLES})
        graph.start()
        code, clauses, output = check_plant(env)
    finally:
        graph.close()
    assert list(clauses) == list(CLAUSES), output
    assert code == 1, output
    assert [name for name, (passed, _) in clauses.items() if not passed] == [clause], output
    assert re.search(reason, clauses[clause][1]), output
