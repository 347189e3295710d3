"""An example rig outside the package: a plant that keeps the plant contract and nothing more.

It is written against ``sma_msgs_py`` alone (the contract, its converters, topic names and QoS;
no ``sma_nodes`` import), as the author of a real rig or another simulator would write theirs
from ``docs/connecting_a_rig.md``. It emulates a 3-DOF chain of its own, with unequal masses and
springs (1, 1.5, 0.8 kg; 12, 9, 11 N/m, ground to tip), damping 0.05 K, collocated actuators, a
5 Hz zero-order hold discretised exactly, 0.5 % sensor and force noise, and it publishes no
ground truth, as a real rig has none.

Lockstep: it publishes sensor sample 0 when a trial starts and sample k+1 when the command for
sample k arrives. ``new_trial`` is refused until its sensor and announcement writers have
``readers`` readers matched and its command reader a writer, so that no announcement is lost to
discovery.

Run it (with the rig's venv and workspace on the path)::

    python examples/external_plant/external_plant.py --ros-args -p label:=design -p population:=design
"""

import dataclasses
import signal
import sys
import threading
import time

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
from scipy.linalg import expm, solve_discrete_lyapunov
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from sma_msgs_py import topics
from sma_msgs_py.contract import sample_period_ns
from sma_msgs_py.convert import (
    MessageError,
    SampleKey,
    TrialInfo,
    read_force,
    sensor_message,
    trial_message,
)

MASSES = (1.0, 1.5, 0.8)  # kg
SPRINGS = (12.0, 9.0, 11.0)  # N/m: ground-m1, m1-m2, m2-m3
DAMPING_BETA = 0.05  # D = 0.05 K
RATE_HZ = 5.0
NOISE = 0.005  # noise std as a fraction of the open-loop RMS (sensors) and of the excitation
EXCITATION_STD = 1.0  # N, what the project's controller excites with by default


def structure() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The true ``(M, D, K)`` of the chain."""
    k = np.asarray(SPRINGS)
    K = np.diag(k + np.append(k[1:], 0.0))
    K -= np.diag(k[1:], 1) + np.diag(k[1:], -1)
    return np.diag(MASSES), DAMPING_BETA * K, K


def sampled(M, D, K, dt) -> tuple[np.ndarray, np.ndarray]:
    """The exact zero-order-hold ``(A, B)`` of ``M z'' + D z' + K z = u``, state ``[z; z']``."""
    n = K.shape[0]
    Minv = np.linalg.inv(M)
    Ac = np.block([[np.zeros((n, n)), np.eye(n)], [-Minv @ K, -Minv @ D]])
    Bc = np.vstack([np.zeros((n, n)), Minv])
    augmented = np.zeros((3 * n, 3 * n))
    augmented[: 2 * n, : 2 * n], augmented[: 2 * n, 2 * n :] = Ac, Bc
    Phi = expm(augmented * dt)
    return Phi[: 2 * n, : 2 * n], Phi[: 2 * n, 2 * n :]


class ExternalPlant(Node):
    """The chain, stepped once per command."""

    #: as the contract asks: a lost command would stall the loop
    command_qos = topics.STREAM_QOS

    def __init__(self, **kwargs):
        kwargs.setdefault("namespace", topics.DEFAULT_RIG)  # -r __ns:=/rig2 puts it into rig2
        super().__init__("external_plant", **kwargs)
        self.declare_parameter("samples", 2000)
        self.declare_parameter("seed", 2004)
        self.declare_parameter("population", "design")
        self.declare_parameter("trial_index", 0)
        self.declare_parameter("label", "design")
        self.declare_parameter("readers", 2)  # the controller and the identifier
        self.rig = self.get_namespace().strip("/")
        self.dofs = len(MASSES)
        self.A, self.B = sampled(*structure(), 1.0 / RATE_HZ)
        # open-loop stationary covariance under the excitation: the sensor noise reference
        covariance = solve_discrete_lyapunov(self.A, EXCITATION_STD**2 * self.B @ self.B.T)
        self.measurement_std = NOISE * np.sqrt(np.diag(covariance))
        self.process_std = NOISE * EXCITATION_STD
        self.sensors = self.create_publisher(
            JointState, topics.relative(topics.SENSORS), topics.STREAM_QOS
        )
        self.announcements = self.create_publisher(
            DiagnosticArray, topics.relative(topics.TRIAL), topics.EVENT_QOS
        )
        self.commands = self.create_subscription(
            JointState, topics.relative(topics.ACTUATOR), self.on_command, self.command_qos
        )
        self.create_service(Trigger, topics.relative(topics.NEW_TRIAL), self.on_new_trial)
        self.trial_id = (
            time.time_ns() // 1_000_000
        )  # never reused: it continues from the wall clock
        self.now_ns = 0  # sim time, continuous across trials
        self.info = None
        self.sample = 0
        self.state = np.zeros(2 * self.dofs)
        self.ignored = 0

    def matched(self) -> str:
        """Empty if every endpoint has its peers, else what is still missing."""
        wanted = self.get_parameter("readers").value
        missing = [
            f"{name} has {count} of {wanted} readers"
            for name, count in (
                ("sensors", self.sensors.get_subscription_count()),
                ("trial", self.announcements.get_subscription_count()),
            )
            if count < wanted
        ]
        if self.commands.get_publisher_count() < 1:
            missing.append("actuator_command has no writer")
        return "; ".join(missing)

    def on_new_trial(self, request, response):
        missing = self.matched()
        if missing:
            response.success, response.message = False, f"not connected yet: {missing}"
            return response
        if self.info is not None and self.info.state == "running":
            self.finish("aborted", "superseded by a new trial")
        index = self.get_parameter("trial_index").value
        self.trial_id += 1
        self.info = TrialInfo(
            rig=self.rig,
            trial=self.trial_id,
            population=self.get_parameter("population").value,
            index=index,
            seed=self.get_parameter("seed").value,
            samples=self.get_parameter("samples").value,
            rate_hz=RATE_HZ,
            label=self.get_parameter("label").value,
            state="running",
            dofs=self.dofs,
            start_ns=self.now_ns,
        )
        self.rng = np.random.default_rng((self.info.seed, self.trial_id))
        self.state = np.zeros(2 * self.dofs)
        self.sample = 0
        self.announce()
        self.set_parameters([rclpy.parameter.Parameter("trial_index", value=index + 1)])
        self.publish_sample()
        response.success, response.message = True, str(self.trial_id)
        return response

    def announce(self):
        self.announcements.publish(trial_message(self.info, self.now_ns))

    def key(self) -> SampleKey:
        """The key of the current sample."""
        return SampleKey(self.rig, self.trial_id, self.sample)

    def period_ns(self) -> int:
        return sample_period_ns(RATE_HZ)

    def publish_sample(self):
        measured = self.state + self.rng.normal(0.0, self.measurement_std)
        self.sensors.publish(sensor_message(self.key(), self.now_ns, measured))

    def on_command(self, msg):
        try:
            command = read_force(msg, self.dofs)
        except MessageError as exc:
            return self.ignore(f"malformed command: {exc}")
        running = self.info is not None and self.info.state == "running"
        if not running or command.key != self.key():
            return self.ignore(f"command {command.key.encode()} is not for the current sample")
        self.advance(command.values)

    def advance(self, force):
        """One sample period under ``force`` (plus force noise); the next sample, or the end."""
        force = force + self.rng.normal(0.0, self.process_std, self.dofs)
        self.state = self.A @ self.state + self.B @ force
        self.now_ns += self.period_ns()
        self.sample += 1
        if self.sample < self.info.samples:
            self.publish_sample()
        else:
            self.finish("complete")

    def ignore(self, reason):
        self.ignored += 1
        if self.ignored == 1:
            self.get_logger().warning(f"ignoring commands ({reason})")

    def finish(self, state, note=""):
        self.info = dataclasses.replace(self.info, state=state, note=note)
        self.announce()
        self.get_logger().info(f"trial {self.trial_id} {state} at sample {self.sample}")


def main(args=None) -> int:
    # rclpy's own SIGINT handler would invalidate the context under a publishing callback
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    stop = threading.Event()
    for number in (signal.SIGINT, signal.SIGTERM):
        signal.signal(number, lambda *_: stop.set())
    node = ExternalPlant()
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    try:
        while rclpy.ok() and not stop.is_set():
            executor.spin_once(timeout_sec=0.1)
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
