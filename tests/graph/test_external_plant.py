"""The example rig (examples/external_plant: its own structure, no ground truth) with the project's
controller and identifier: open-loop design trials, the SMA gain designed from them by the
identifier, then full-state SMA trials. The identified M, D, K are checked against the example's
matrices, and in the closed loop against the sampled loop's exact effective matrices."""

import numpy as np
import pytest

from sma_msgs_py import topics
from sma_nodes.bag import open_bag
from sma_nodes.campaign.launcher import start_node, write_params_file
from sma_nodes.core.control.design import closed_loop, effective_structure
from sma_nodes.core.dynamics.statespace import sampled_structure
from sma_nodes.core.dynamics.structure import Structure
from sma_nodes.identifier.recorder import bag_name
from sma_nodes.identifier.store import ResultStore

from ..bag import read_with_mcap_ros2
from .external import domain_env, example_module, start_example_plant
from .harness import InProcessGraph, RigClient, wait_until
from .test_check_plant import PARAMS

pytestmark = pytest.mark.slow  # a ROS graph and four 2,000-sample trials

SAMPLES = 2000
TRIALS = 2  # per population
CAMPAIGN = "external"
#: K within 5 % (relative Frobenius) is what a rig needs (issue 24); M and D with room over the
#: errors seen in three runs (M below 0.6 %, D below 2.1 %)
LIMITS = {"M": 0.02, "D": 0.10, "K": 0.05}


def relative_errors(identified, true) -> dict:
    return {
        name: float(np.linalg.norm(identified[name] - true[name]) / np.linalg.norm(true[name]))
        for name in ("M", "D", "K")
    }


class ExternalRig:
    """The example plant, the project's controller and identifier, and a client, on one domain."""

    def __init__(self, tmp_path):
        self.tmp_path = tmp_path
        env = domain_env()
        self.logs = {
            name: open(tmp_path / f"{name}.log", "w")
            for name in ("external_plant", "sma_controller", "identifier")
        }
        self.results = tmp_path / "identifier"
        overrides = write_params_file(
            tmp_path / "overrides.yaml",
            {"trial.samples": SAMPLES},
            {
                "identifier": {
                    "results_dir": str(self.results),
                    "record_dir": str(tmp_path / "bags"),
                    "campaign": CAMPAIGN,
                }
            },
        )
        self.processes = [start_example_plant(env, self.logs["external_plant"], samples=SAMPLES)]
        self.processes += [
            start_node(name, (PARAMS, overrides), env=env, log=self.logs[name])
            for name in ("sma_controller", "identifier")
        ]
        self.graph = InProcessGraph(int(env["ROS_DOMAIN_ID"]))
        self.client = self.graph.add(RigClient, name="test_client")
        self.graph.start()

    def alive(self):
        for process in self.processes:
            assert process.alive(), process.exit_report()
        return True

    def run_trial(self, label, population, index) -> None:
        """One trial, once the plant accepts it (it refuses until its writers have matched)."""
        assert self.client.set_remote(
            "external_plant",
            alive=self.alive,
            label=label,
            population=population,
            trial_index=index,
        ).successful
        # the identifier records the commands too: the controller's writer must have matched it
        wait_until(
            lambda: (
                self.alive() and self.client.connected("sma_controller", commands=2, excitation=1)
            ),
            60,
            "the controller's writers to match the plant and the identifier",
        )
        wait_until(
            lambda: self.alive() and self.client.call(topics.NEW_TRIAL, alive=self.alive).success,
            60,
            "the plant to accept new_trial",
        )
        store = ResultStore(self.results)
        wait_until(
            lambda: self.alive() and index in store.done_indices(label),
            300,
            f"the identified {label} trial {index}",
        )

    def close(self):
        self.graph.close()
        codes = {p.name: p.stop() for p in self.processes}
        for log in self.logs.values():
            log.close()
        assert set(codes.values()) == {0}, codes


def test_the_example_rig_is_identified_in_open_loop_and_under_sma(tmp_path):
    example = example_module()
    M, D, K = example.structure()
    true = {"M": M, "D": D, "K": K}
    dt = 1.0 / example.RATE_HZ
    rig = ExternalRig(tmp_path)
    try:
        for index in range(TRIALS):
            rig.run_trial("design", "design", index)
        response = rig.client.call(topics.DESIGN_GAIN, alive=rig.alive)
        assert response.success, response.message
        # the controller takes the identifier's designed gain from its topic
        wait_until(
            lambda: (
                rig.client.set_remote(
                    "sma_controller", alive=rig.alive, mode="full_state", gain_source="topic"
                ).successful
            ),
            60,
            "the controller to take the designed full_state gain",
        )
        for index in range(TRIALS):
            rig.run_trial("full_state/healthy", "healthy", index)
    finally:
        rig.close()

    store = ResultStore(rig.results)
    stored = store.load_trials()
    gain = np.asarray(store.load_design("full_state")["gain"])
    plant = sampled_structure(Structure(M=M, D=D, K=K, B=np.eye(3)), dt)
    loop = effective_structure(closed_loop(plant, gain, "full_state"))
    expected = {
        "design": true,
        "full_state/healthy": {"M": loop.M, "D": loop.D, "K": loop.K},
    }
    errors = {}
    for label, matrices in expected.items():
        assert [info.index for info, _ in stored[label]] == list(range(TRIALS))
        for info, result in stored[label]:
            assert result.ok, result.note
            assert result.K_true is None  # the rig gave no truth, and none was made up
            errors[(label, info.index)] = relative_errors(
                {"M": result.M, "D": result.D, "K": result.K}, matrices
            )
    print("relative Frobenius errors, identified vs true:", errors)
    for (label, index), error in errors.items():
        for name, limit in LIMITS.items():
            assert error[name] < limit, (label, index, error)

    # every trial's bag reads back, whole, with an independent reader
    for label in expected:
        bag = open_bag(tmp_path / "bags" / bag_name(CAMPAIGN, label))
        assert [t.status for t in bag.trials] == ["ok"] * TRIALS
        for summary in bag.files:
            sensors = read_with_mcap_ros2(summary.path, topics=[topics.SENSORS])
            commands = read_with_mcap_ros2(summary.path, topics=[topics.ACTUATOR])
            assert len(sensors) == len(commands) == SAMPLES
