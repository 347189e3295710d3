"""The colcon-installed executables as separate processes, talking over DDS."""

import os
from pathlib import Path

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from std_msgs.msg import Float64MultiArray

from sma_msgs_py import topics
from sma_msgs_py.convert import read_damage_report, read_force, read_matrices, read_sensor
from sma_nodes.campaign.launcher import dead_report, start_node, write_params_file
from sma_nodes.core.experiment.config import CampaignConfig
from sma_nodes.core.experiment.offline_campaign import run_population_trial
from sma_nodes.core.experiment.trial_setup import noise_levels

from ..agreement import assert_matrix_close
from .harness import SAMPLE_STREAMS, InProcessGraph, Probe, fresh_domain, wait_until

pytestmark = pytest.mark.slow  # multi-node ROS graph

PARAMS = (
    Path(__file__).resolve().parents[2] / "sma_nodes" / "sma_nodes" / "config" / "paper_params.yaml"
)
NODES = ("plant_simulator", "sma_controller", "identifier")


class Rig:
    """The three node processes plus an in-process probe on one private domain."""

    def __init__(self, tmp_path, env_of=None, **parameters):
        """``env_of``: extra environment variables of some nodes, by node name."""
        self.domain = fresh_domain()
        env = {
            **os.environ,
            "ROS_DOMAIN_ID": str(self.domain),
            "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST",
        }
        env_of = env_of or {}
        self.logs = {name: open(tmp_path / f"{name}.log", "w") for name in NODES}
        common = parameters.pop("common", {})
        # its path is in every node's command line: how the test finds leftover processes
        self.overrides = write_params_file(tmp_path / "overrides.yaml", common, parameters)
        self.processes = {
            name: start_node(
                name,
                (PARAMS, self.overrides),
                env={**env, **env_of.get(name, {})},
                log=self.logs[name],
            )
            for name in NODES
        }
        self.graph = InProcessGraph(self.domain)
        self.codes = None
        try:
            self._connect()
        except BaseException:
            self.close()
            raise

    def _connect(self):
        self.probe = self.graph.add(
            Probe,
            subscriptions=SAMPLE_STREAMS
            + [
                (Float64MultiArray, topics.IDENTIFIED, topics.REPORT_QOS),
                (DiagnosticArray, topics.DAMAGE_REPORT, topics.REPORT_QOS),
            ],
        )
        self.graph.start()
        # connected as the nodes' own writers see it (the probe counts as a reader), not after a fixed time
        wanted = {
            "plant_simulator": {"sensors": 3},
            "sma_controller": {"excitation": 2, "commands": 2},
            "identifier": {},
        }
        self.probe.wait_connected(wanted, 30, self._all_alive)
        # and as the probe's readers see it: a writer can match a reader before the reader matches it
        wait_until(
            lambda: self.probe.matched(topics.SAMPLE_TOPICS),
            30,
            "the probe's sample readers to match",
        )
        wait_until(
            lambda: self.probe.count_publishers(topics.DAMAGE_REPORT) >= 1,
            30,
            "the identifier's report writer",
        )

    def run(self, count, **plant):
        if plant:
            result = self.probe.set_remote("plant_simulator", **plant)
            assert result.successful, result.reason
        for _ in range(count):
            before = len(self.probe.received[topics.IDENTIFIED])
            response = self.probe.call(topics.NEW_TRIAL)
            assert response.success, response.message
            wait_until(
                lambda before=before: len(self.probe.received[topics.IDENTIFIED]) > before,
                120,
                "the trial to be identified",
            )

    def _all_alive(self):
        dead = dead_report(self.processes.values())
        if dead is not None:
            raise RuntimeError(dead)
        return True

    def report(self, present_label, n_present):
        """The damage report once it covers ``n_present`` trials of the present population."""

        def latest():
            for _, msg in reversed(self.probe.received[topics.DAMAGE_REPORT]):
                if msg.status and msg.status[0].hardware_id.endswith(present_label):
                    elements = read_damage_report(msg)
                    if elements[0].n_present == n_present:
                        return elements
            return None

        wait_until(
            lambda: latest() is not None,
            30,
            f"a damage report with {n_present} {present_label} trials",
        )
        return latest()

    def identified(self, label):
        out = []
        for _, msg in self.probe.received[topics.IDENTIFIED]:
            name, matrices = read_matrices(msg)
            if name.endswith("/" + label):
                out.append(matrices)
        return out

    def close(self):
        if self.graph is None:
            return self.codes
        self.codes = {name: p.stop() for name, p in self.processes.items()}
        self.graph.close()
        self.graph = None
        for log in self.logs.values():
            log.close()
        return self.codes


@pytest.fixture
def make_rig(tmp_path):
    rigs = []

    def make(**parameters):
        rigs.append(Rig(tmp_path, **parameters))
        return rigs[-1]

    yield make
    for rig in rigs:
        rig.close()


SAMPLES = 1500


def test_processes_reproduce_the_offline_core_and_report_injected_damage(make_rig):
    rig = make_rig(
        common={"trial.samples": SAMPLES, "trial.seed": 5, "structure.scatter": "fixed"},
        identifier={"present_population": "open_loop/present"},
    )
    rig.run(3, label="open_loop/healthy", population="healthy", trial_index=0)
    rig.run(3, label="open_loop/present", population="damaged", trial_index=0)
    undamaged = rig.report("open_loop/present", 3)
    assert [e.verdict for e in undamaged] == ["unchanged"] * 3, [(e.T, e.p) for e in undamaged]

    assert rig.probe.set_remote("identifier", present_population="open_loop/damaged").successful
    rig.run(
        3,
        label="open_loop/damaged",
        population="damaged",
        trial_index=3,
        **{"damage.fraction": 0.05},
    )
    damaged = rig.report("open_loop/damaged", 3)
    assert [e.verdict for e in damaged] == ["unchanged", "detected", "detected"], [
        (e.T, e.p) for e in damaged
    ]
    assert damaged[2].mean_present < damaged[2].mean_healthy - 0.4  # 5 % of k3 = 0.5 N/m

    # the identifier process found what the offline core finds for the same seeds
    config = CampaignConfig().replace(
        trial={"samples": SAMPLES, "seed": 5}, structure={"scatter": "fixed"}
    )
    noise = noise_levels(config, "open_loop", None)
    for i, graph in enumerate(rig.identified("open_loop/healthy")):
        offline = run_population_trial(
            config, "open_loop", None, "healthy", i, noise, simulation="stepper"
        )
        for name in ("M", "D", "K"):
            assert_matrix_close(graph[name], getattr(offline, name), f"trial {i} {name}")

    # sim time: stamps 0.2 s apart within each trial
    sensors = [read_sensor(m, 3) for _, m in rig.probe.received[topics.SENSORS]]
    first = [s.stamp_ns for s in sensors if s.key.trial == sensors[0].key.trial]
    assert len(first) == SAMPLES
    np.testing.assert_array_equal(np.diff(first), 200_000_000)


def test_the_control_law_holds_on_the_messages_actually_received(make_rig):
    F = -0.5 * np.array([[20.0, -10.0, 0.0], [-10.0, 20.0, -10.0], [0.0, -10.0, 10.0]])
    rig = make_rig(
        common={"trial.samples": 400},
        sma_controller={"mode": "position", "gain": F.ravel().tolist()},
    )
    rig.run(1, label="position/healthy")
    # the probe may still be reading the trial when the identifier has identified it
    wait_until(
        lambda: all(len(rig.probe.received[t]) >= 400 for t in topics.SAMPLE_TOPICS),
        30,
        "the probe to receive the trial",
    )
    y = {
        s.key.index: s.values
        for s in (read_sensor(m, 3) for _, m in rig.probe.received[topics.SENSORS])
    }
    u_c = {
        s.key.index: s.values
        for s in (read_force(m, 3) for _, m in rig.probe.received[topics.EXCITATION])
    }
    u = {
        s.key.index: s.values
        for s in (read_force(m, 3) for _, m in rig.probe.received[topics.ACTUATOR])
    }
    assert len(y) == len(u_c) == len(u) == 400
    for k in range(400):
        np.testing.assert_allclose(u[k], u_c[k] - F @ y[k][:3], rtol=0, atol=1e-12)


def test_realtime_mode_publishes_at_5_hz_wall_clock(make_rig):
    rig = make_rig(common={"trial.samples": 200}, plant_simulator={"mode": "realtime"})
    response = rig.probe.call(topics.NEW_TRIAL)
    assert response.success
    wait_until(lambda: len(rig.probe.received[topics.SENSORS]) >= 16, 30, "16 realtime samples")
    arrivals = np.array([t for t, _ in rig.probe.received[topics.SENSORS][:16]])
    # The timer keeps its schedule, so a sample delayed by a busy machine does not delay the
    # next: 15 periods span 3 s, less the first arrival's delay (lockstep would take
    # milliseconds, 1 Hz 15 s).
    span = arrivals[-1] - arrivals[0]
    assert 2.5 < span < 3.5, np.diff(arrivals)
    stamps = [read_sensor(m, 3).stamp_ns for _, m in rig.probe.received[topics.SENSORS][:16]]
    np.testing.assert_array_equal(np.diff(stamps), 200_000_000)


def test_sigint_shuts_every_node_down_cleanly(make_rig):
    rig = make_rig(common={"trial.samples": 300})
    rig.run(1, label="open_loop/healthy")
    codes = rig.close()
    assert codes == {name: 0 for name in NODES}, codes
    leftovers = []
    for entry in Path("/proc").iterdir():
        try:
            if (
                entry.name.isdigit()
                and str(rig.overrides).encode() in (entry / "cmdline").read_bytes()
            ):
                leftovers.append(entry.name)
        except OSError:
            pass
    assert not leftovers
    for log in rig.logs.values():
        text = Path(log.name).read_text()
        assert "Traceback" not in text, text
