"""``plant_simulator``: the emulated structure, its sensors and its sim clock.

It wraps :class:`sma_nodes.core.dynamics.plant.PlantStepper`: each trial draws its
structure and noise from the same seeded streams as the offline campaign,
so a lockstep run reproduces the offline samples exactly.

- ``lockstep`` mode: sample k+1 is published as soon as the command for
  sample k arrives, as fast as DDS allows.
- ``realtime`` mode: a wall-clock 5 Hz rig; a command that misses its period
  is counted and the last one held.

Sim time on ``/clock`` advances with the first sample of a trial and every
``clock_every`` samples after it; every sample message carries its own exact
stamp, so a coarser clock only spares the loop a message per sample.
"""

import dataclasses
import sys
import time

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.msg import SetParametersResult
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger
from trajectory_msgs.msg import JointTrajectory

from sma_msgs_py import labels, topics
from sma_msgs_py.convert import (
    MessageError,
    SampleCodec,
    SampleKey,
    TrialInfo,
    acceleration_channels,
    acceleration_message,
    joint_channels,
    matrices_message,
    to_time,
    trial_message,
)

from ..core.experiment.trial_setup import POPULATIONS, make_plant, noise_levels
from ..core.support.errors import SmaError
from .common import (
    Diagnostics,
    Rejections,
    rig_of,
    rig_publisher,
    run_node,
    sample_subscription,
    steady_timer,
)
from .parameters import ConfigParameters, declare_own

__all__ = ["PlantSimulator", "main"]

MODES = ("lockstep", "realtime")


def _refusal(name: str, value) -> str | None:
    """Why the plant refuses ``value`` for its own parameter ``name``; None if it takes it."""
    if name == "mode" and value not in MODES:
        return f"mode must be one of {', '.join(MODES)}, got {value!r}"
    if name == "population" and value not in POPULATIONS:
        return f"population must be one of {', '.join(POPULATIONS)}, got {value!r}"
    if name == "trial_index" and not (isinstance(value, int) and value >= 0):
        return f"trial_index must be an integer >= 0, got {value!r}"
    if name == "clock_every" and not (isinstance(value, int) and value >= 1):
        return f"clock_every must be an integer >= 1, got {value!r}"
    if name in ("max_displacement", "max_force", "command_timeout_s") and not value > 0:
        return f"{name} must be positive, got {value!r}"
    return None


class PlantSimulator(Node):
    """The emulated N-DOF chain with the noisy sensors and the actuators of its layout
    (``sensors.channels``, ``actuators.dofs``; default a displacement and a velocity sensor and an
    actuator on every mass), which every trial announcement declares."""

    #: rclpy's events executor roughly halves the per-message cost of the lockstep loop
    executor_class = EventsExecutor

    def __init__(self, **kwargs):
        kwargs.setdefault("namespace", topics.DEFAULT_RIG)  # -r __ns:=/rig2 puts it into rig2
        super().__init__("plant_simulator", **kwargs)
        self.settings = ConfigParameters(
            self,
            ("structure", "sensors", "actuators", "trial", "damage"),
            defaults={"damage.fraction": 0.0},
        )
        own = {
            "mode": ("lockstep", "lockstep (step on each command) or realtime (wall-clock rate)"),
            "population": (
                "healthy",
                f"random-stream key of the next trial: {', '.join(POPULATIONS)}",
            ),
            "trial_index": (
                0,
                "trial number within the population (random-stream key); advances after each trial",
            ),
            "label": (
                labels.population_label("open_loop", "healthy"),
                "population the identifier files the next trial under",
            ),
            "measurement_noise_std": (
                [0.0],
                "absolute sensor noise std per channel [z; z']; [0.0]: from sensors.*",
            ),
            "process_noise_std": (
                [0.0],
                "absolute force noise std per actuator; [0.0]: from sensors.*",
            ),
            "max_displacement": (100.0, "interlock: largest |z| in m before the trial is stopped"),
            "max_force": (
                1000.0,
                "interlock: largest commanded |u| in N before the trial is stopped",
            ),
            "command_timeout_s": (
                5.0,
                "wall time without commands (lockstep) or of missed deadlines in a row (realtime) "
                "before the trial is aborted",
            ),
            "clock_every": (
                50,
                "samples between /clock messages (1: every sample); sample stamps are exact regardless",
            ),
        }
        declare_own(self, own)
        self.add_on_set_parameters_callback(self._validate_own)
        # a bad params file or -p override fails at start-up with the reason a change gets
        checked = self._validate_own([self.get_parameter(name) for name in own])
        if not checked.successful:
            raise SmaError(checked.reason)
        self.rig_id = rig_of(self)

        self._sensor_pub = rig_publisher(self, JointState, topics.SENSORS, topics.STREAM_QOS)
        # a layout with accelerometers (sensors.channels is read-only): their readings of each
        # sample, just before its JointState; today's graph has no such topic
        self._acceleration_pub = (
            rig_publisher(self, JointTrajectory, topics.ACCELERATIONS, topics.STREAM_QOS)
            if self.settings.config.layout.has_acceleration
            else None
        )
        self._clock_pub = rig_publisher(self, Clock, topics.CLOCK, topics.CLOCK_QOS)
        self._trial_pub = rig_publisher(self, DiagnosticArray, topics.TRIAL, topics.EVENT_QOS)
        self._truth_pub = rig_publisher(self, Float64MultiArray, topics.TRUTH, topics.EVENT_QOS)
        commands = sample_subscription(self, JointState, topics.ACTUATOR, self._on_command)
        self.create_service(Trigger, topics.relative(topics.NEW_TRIAL), self._on_new_trial)

        self.now_ns = 0  # sim time, continuous across trials
        # trial ids continue from the wall clock, so a restarted plant never reuses one
        self.trial_id = time.time_ns() // 1_000_000 % 1_000_000_000_000
        self.info = None
        self.plant = None
        self._held = None
        self._pending = None  # realtime: the command received for the current sample
        self._timer = None
        self.rejected = Rejections(self.get_logger(), "actuator commands")
        self.trips = 0  # interlock trips and command timeouts
        self._last_sample_wall = time.monotonic()
        steady_timer(self, 0.2, self._watchdog)
        self.missed_deadlines = 0
        self._missed_in_a_row = 0
        self.diagnostics = Diagnostics(
            self,
            lambda: {
                **{f"rejected_{k}": v for k, v in self.rejected.counts.items()},
                "interlock_trips": self.trips,
                "missed_deadlines": self.missed_deadlines,
            },
            [commands],
            {
                "sensors": self._sensor_pub,
                "trial": self._trial_pub,
                "truth": self._truth_pub,
                # its readers: the identifier, and a controller whose loop feeds them back
                **({"accelerations": self._acceleration_pub} if self._acceleration_pub else {}),
            },
        )

    # --- parameters -------------------------------------------------------
    def _validate_own(self, parameters) -> SetParametersResult:
        for p in parameters:
            reason = _refusal(p.name, p.value)
            if reason is not None:
                return SetParametersResult(successful=False, reason=reason)
        return SetParametersResult(successful=True)

    def _noise(self, config):
        measurement, process = noise_levels(config, "open_loop", None)
        given_m = np.asarray(self.get_parameter("measurement_noise_std").value, float)
        given_p = np.asarray(self.get_parameter("process_noise_std").value, float)
        if np.any(given_m):
            measurement = given_m
        if np.any(given_p):
            process = given_p
        return measurement, process

    # --- trials -------------------------------------------------------------
    def _on_new_trial(self, request, response):
        if self.info is not None and self.info.state == "running":
            self._finish("aborted", "superseded by a new trial")
        config = self.settings.config
        population = self.get_parameter("population").value
        index = self.get_parameter("trial_index").value
        damage = (
            (config.damage.spring, config.damage.fraction) if config.damage.fraction > 0 else None
        )
        try:
            truth, self.plant = make_plant(
                config, population, index, *self._noise(config), damage=damage
            )
        except SmaError as exc:
            response.success, response.message = False, str(exc)
            return response
        self.trial_id += 1
        self.dt_ns = round(1e9 / config.sensors.rate_hz)
        layout = config.layout
        declared = not layout.is_every_mass  # today's layout is announced without its keys
        self.info = TrialInfo(
            rig=self.rig_id,
            trial=self.trial_id,
            population=population,
            index=index,
            seed=config.trial.seed,
            samples=config.trial.samples,
            rate_hz=config.sensors.rate_hz,
            label=self.get_parameter("label").value,
            state="running",
            dofs=config.structure.dofs,
            start_ns=self.now_ns,
            sensors=labels.channels_text(layout.channels) if declared else "",
            actuators=labels.actuators_text(layout.actuators) if declared else "",
        )
        self._held = np.zeros(self.plant.inputs)
        self._channels = layout.channels
        self._sensor_codec, self._force_codec = (
            SampleCodec(self.info.dofs, "sensor", layout.channels if declared else None),
            SampleCodec(self.info.dofs, "force", layout.actuators if declared else None),
        )
        self._joint = list(joint_channels(layout.channels))
        self._accelerometers = list(acceleration_channels(layout.channels))
        self._clock_every = self.get_parameter("clock_every").value
        self._trial_pub.publish(trial_message(self.info, self.now_ns))
        self._truth_pub.publish(
            matrices_message(
                labels.truth_label(self.trial_id), {"M": truth.M, "D": truth.D, "K": truth.K}
            )
        )
        self.set_parameters([Parameter("trial_index", value=index + 1)])
        self.get_logger().info(
            f"trial {self.trial_id} ({population}/{index}, label {self.info.label}) started: "
            f"{self.info.samples} samples, damage {damage}"
        )
        self._publish_sample()
        if self.get_parameter("mode").value == "realtime":
            self._timer = self.create_timer(self.dt_ns / 1e9, self._on_tick)
        response.success, response.message = True, str(self.trial_id)
        return response

    def _publish_sample(self):
        if self.plant.sample % self._clock_every == 0:
            self._clock_pub.publish(Clock(clock=to_time(self.now_ns)))
        key = SampleKey(self.rig_id, self.trial_id, self.plant.sample)
        measured = self.plant.measure()
        if self._accelerometers:
            self._acceleration_pub.publish(
                acceleration_message(
                    key, self.now_ns, measured[self._accelerometers], self.info.dofs, self._channels
                )
            )
            measured = measured[self._joint]
        self._sensor_pub.publish(self._sensor_codec.encode(key, self.now_ns, measured))
        self._last_sample_wall = time.monotonic()

    def _advance(self, force):
        limit = self.get_parameter("max_force").value
        if not np.all(np.abs(force) <= limit):
            return self._trip(
                f"interlock: commanded force {np.abs(force).max():.4g} N exceeds {limit} N"
            )
        self.plant.step(force)
        self.now_ns += self.dt_ns
        z = self.plant.state[: self.info.dofs]
        limit = self.get_parameter("max_displacement").value
        if not np.all(np.abs(z) <= limit):
            return self._trip(f"interlock: displacement {np.abs(z).max():.4g} m exceeds {limit} m")
        if self.plant.sample >= self.info.samples:
            self._finish("complete")
        else:
            self._publish_sample()

    def _trip(self, reason):
        """Safe state within the sample: no force, structure at rest, trial aborted, no sample published."""
        self.trips += 1
        self.plant.state[:] = 0.0
        self._held = np.zeros(self.plant.inputs)
        self._finish("aborted", reason)

    def _watchdog(self):
        running = self.info is not None and self.info.state == "running" and self._timer is None
        timeout = self.get_parameter("command_timeout_s").value
        if running and time.monotonic() - self._last_sample_wall > timeout:
            self._trip(
                f"no command for sample {self.plant.sample} within {timeout} s (controller lost?)"
            )

    def _finish(self, state, note=""):
        if self._timer is not None:
            self.destroy_timer(self._timer)
            self._timer = None
        self.info = dataclasses.replace(self.info, state=state, note=note)
        self._trial_pub.publish(trial_message(self.info, self.now_ns))
        text = f"trial {self.trial_id} {state} at sample {self.plant.sample}" + (
            f": {note}" if note else ""
        )
        # rclpy refuses two severities from one call site
        if state == "complete":
            self.get_logger().info(text)
        else:
            self.get_logger().warning(text)

    # --- commands -------------------------------------------------------------
    def _on_command(self, data):
        if self.info is None or self.info.state != "running":
            return self.rejected("no_trial", "no trial is running")
        try:
            sample = self._force_codec.decode(data)
        except MessageError as exc:
            return self.rejected(exc.kind, str(exc), self.trial_id)
        key = sample.key
        if key.rig != self.rig_id:
            return self.rejected(
                "foreign", f"command from rig {key.rig!r}, this is {self.rig_id!r}", self.trial_id
            )
        if key.trial != self.trial_id or key.index != self.plant.sample:
            return self.rejected(
                "stale",
                f"command for {key.encode()} while at {self.rig_id}/{self.trial_id}/{self.plant.sample}",
                self.trial_id,
            )
        self._held = sample.values
        if self._timer is None:
            self._advance(sample.values)
        else:
            self._pending = sample.values

    def _on_tick(self):
        if self._pending is None:
            self.missed_deadlines += 1
            self._missed_in_a_row += 1
            if self.missed_deadlines == 1 or self.missed_deadlines % 50 == 0:
                self.get_logger().warning(
                    f"{self.missed_deadlines} command deadline(s) missed; holding the last command"
                )
            periods = self.get_parameter("command_timeout_s").value * self.info.rate_hz
            if self._missed_in_a_row >= periods:
                return self._trip(
                    f"{self._missed_in_a_row} command deadlines missed in a row (controller lost?)"
                )
        else:
            self._missed_in_a_row = 0
        self._pending = None
        self._advance(self._held)


def main(args=None):
    return run_node(PlantSimulator, args)


if __name__ == "__main__":
    sys.exit(main())
