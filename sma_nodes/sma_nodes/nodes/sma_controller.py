"""``sma_controller``: the digital SMA controller ``u = u_c - F y``.

It wraps :class:`sma_nodes.core.dynamics.controller.ControllerStepper`. For each trial
the plant announces, it seeds its excitation stream from the announcement's
(seed, population, index), exactly as the offline campaign does; then it
answers every sensor sample with the excitation and the command, once and
in order: a duplicated or out-of-order sample is refused and counted.
"""

import sys

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.msg import SetParametersResult
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from sma_msgs_py import labels, topics
from sma_msgs_py.convert import (
    MessageError,
    SampleCodec,
    acceleration_channels,
    matrices_message,
    merge_channels,
    read_matrices,
    read_trial,
)

from ..core.dynamics.controller import FEEDBACK_MODES, feedback_outputs
from ..core.dynamics.layout import Layout
from ..core.experiment.trial_setup import make_controller
from ..core.support.errors import SmaError
from .common import Diagnostics, Rejections, rig_of, rig_publisher, run_node
from .parameters import ConfigParameters, declare_own

__all__ = ["SmaController", "main"]

GAIN_SOURCES = ("parameter", "topic")
_EARLY_BACKLOG = 100


class SmaController(Node):
    """Excitation generator and output-feedback law of the rig."""

    #: rclpy's events executor roughly halves the per-message cost of the lockstep loop
    executor_class = EventsExecutor

    def __init__(self, **kwargs):
        kwargs.setdefault("namespace", topics.DEFAULT_RIG)  # -r __ns:=/rig2 puts it into rig2
        super().__init__("sma_controller", **kwargs)
        # the layout a sample that comes before its announcement is read with (the announcement's
        # then rules): the rig's, as the campaign's config gives it
        self.settings = ConfigParameters(
            self, ("structure", "trial", "control", "sensors.channels", "actuators.dofs")
        )
        own = {
            "mode": ("open_loop", f"feedback mode: {', '.join(FEEDBACK_MODES)}"),
            "gain": (
                [0.0],
                "F, row-major, N x 2N (full_state) or N x N (position); ignored in open_loop",
            ),
            "gain_source": (
                "parameter",
                "parameter (the gain parameter) or topic (the identifier's designed gain)",
            ),
        }
        declare_own(self, own)
        self.rig_id = rig_of(self)
        self.dofs = self.settings.config.structure.dofs
        self._use_layout(self.settings.config.layout)
        self._designed = None
        self.gain = self._checked_gain(
            self.get_parameter("mode").value, self.get_parameter("gain").value
        )
        self.add_on_set_parameters_callback(self._validate_own)

        self._excitation_pub = rig_publisher(self, JointState, topics.EXCITATION, topics.STREAM_QOS)
        self._command_pub = rig_publisher(self, JointState, topics.ACTUATOR, topics.STREAM_QOS)
        self._active_gain_pub = rig_publisher(
            self, Float64MultiArray, topics.ACTIVE_GAIN, topics.LATCHED_QOS
        )
        inputs = [
            self.create_subscription(
                DiagnosticArray, topics.relative(topics.TRIAL), self._on_trial, topics.EVENT_QOS
            ),
            # taken serialized and read by the sample codec: no message objects per sample
            self.create_subscription(
                JointState,
                topics.relative(topics.SENSORS),
                self._on_sensor,
                topics.STREAM_QOS,
                raw=True,
            ),
        ]
        self.create_subscription(
            Float64MultiArray,
            topics.relative(topics.DESIGNED_GAIN),
            self._on_designed_gain,
            topics.LATCHED_QOS,
        )

        self.trial = None
        self.stepper = None
        self._answered = None  # (index, stamp) of the last sample of this trial answered
        self._early = []  # samples of a trial whose announcement has not arrived yet
        self._started = set()  # ids of the trials announced here
        self.rejected = Rejections(self.get_logger(), "messages")
        self.diagnostics = Diagnostics(
            self,
            lambda: {f"rejected_{k}": v for k, v in self.rejected.counts.items()},
            inputs,
            {"excitation": self._excitation_pub, "commands": self._command_pub},
        )
        self._publish_active_gain()

    # --- gain ---------------------------------------------------------------
    def _checked_gain(self, mode, values):
        if mode not in FEEDBACK_MODES:
            raise SmaError(f"mode must be one of {', '.join(FEEDBACK_MODES)}, got {mode!r}")
        if mode == "open_loop":
            return None
        shape = (self.dofs, feedback_outputs(mode, self.dofs).shape[0])
        F = np.asarray(values, dtype=float)
        if F.size != shape[0] * shape[1] or not np.all(np.isfinite(F)):
            raise SmaError(
                f"a {mode} gain needs {shape[0] * shape[1]} finite values ({shape[0]} x {shape[1]}), got {F.size}"
            )
        return F.reshape(shape)

    def _validate_own(self, parameters) -> SetParametersResult:
        values = {p.name: p.value for p in parameters}
        if "gain_source" in values and values["gain_source"] not in GAIN_SOURCES:
            return SetParametersResult(
                successful=False, reason=f"gain_source must be one of {', '.join(GAIN_SOURCES)}"
            )
        if {"mode", "gain", "gain_source"} & set(values):
            mode = values.get("mode", self.get_parameter("mode").value)
            source = values.get("gain_source", self.get_parameter("gain_source").value)
            gain = values.get("gain", self.get_parameter("gain").value)
            try:
                candidate = self._checked_gain(
                    mode, self._designed_for(mode) if source == "topic" else gain
                )
            except SmaError as exc:
                return SetParametersResult(successful=False, reason=str(exc))
            self.gain = candidate
            self.get_logger().info(f"mode {mode}, gain from {source}")
            self._publish_active_gain(mode)
        return SetParametersResult(successful=True)

    @property
    def designed_mode(self):
        """The feedback mode of the last designed gain received on ``DESIGNED_GAIN``; None before one."""
        return None if self._designed is None else self._designed[0]

    def _designed_for(self, mode):
        if mode == "open_loop":
            return None
        if self._designed is None or self._designed[0] != mode:
            raise SmaError(f"no designed {mode} gain has been received on {topics.DESIGNED_GAIN}")
        return self._designed[1]

    def _on_designed_gain(self, msg):
        try:
            label, matrices = read_matrices(msg)
        except MessageError as exc:
            return self.rejected("gain", f"a malformed designed gain: {exc}")
        self._designed = (labels.gain_mode(label), matrices["F"])
        self.get_logger().info(f"received a designed {self._designed[0]} gain")

    def _publish_active_gain(self, mode=None):
        mode = mode or self.get_parameter("mode").value
        F = np.zeros((self.dofs, self.dofs)) if self.gain is None else self.gain
        self._active_gain_pub.publish(matrices_message(labels.gain_label(mode), {"F": F}))

    # --- loop ------------------------------------------------------------------
    def _use_layout(self, layout):
        """Read and write the samples of ``layout`` from now on."""
        declared = not layout.is_every_mass
        self.layout = layout
        self._sensor_codec, self._force_codec = (
            SampleCodec(self.dofs, "sensor", layout.channels if declared else None),
            SampleCodec(self.dofs, "force", layout.actuators if declared else None),
        )
        # open loop on a layout with accelerometers: the command reads no sensor, and this node
        # does not subscribe to their readings; the sensor vector gets zeros there
        self._accelerometers = np.zeros(len(acceleration_channels(layout.channels)))

    def _on_trial(self, msg):
        try:
            info = read_trial(msg)
        except MessageError as exc:
            return self.rejected(exc.kind, str(exc))
        if info.rig != self.rig_id:
            return self.rejected(
                "foreign", f"trial announcement of rig {info.rig!r}, this is {self.rig_id!r}"
            )
        if info.state != "running":
            return  # the end of a trial: nothing to answer any more
        if info.dofs != self.dofs:
            return self.rejected(
                "dofs",
                f"trial {info.trial} has {info.dofs} DOF, this controller {self.dofs}",
                info.trial,
            )
        layout = Layout(info.dofs, info.channels, info.actuator_dofs)
        mode = self.get_parameter("mode").value
        self.trial = info
        self._started.add(info.trial)
        self._answered = None
        self._use_layout(layout)
        if mode != "open_loop" and not layout.is_every_mass:
            self.stepper = None
            self.rejected(
                "layout",
                f"trial {info.trial} has the layout {layout.describe()}: {mode} feeds back a "
                "displacement and a velocity on every mass; run this layout open_loop",
                info.trial,
            )
        else:
            declared = not layout.is_every_mass
            config = self.settings.config.replace(
                trial={"seed": info.seed},
                sensors={"channels": [list(c) for c in layout.channels] if declared else None},
                actuators={"dofs": list(layout.actuators) if declared else None},
            )
            self.stepper = make_controller(config, mode, self.gain, info.population, info.index)
        waiting, self._early = self._early, []
        for sample in waiting:
            if sample.key.trial == info.trial:
                self._respond(sample)
            else:
                self._unanswered(sample, f"trial {info.trial} started")

    def _unanswered(self, sample, why):
        self.rejected(
            "unannounced",
            f"sample {sample.key.encode()} of a trial never announced here, dropped: {why}",
            sample.key.trial,
        )

    def _on_sensor(self, data):
        try:
            sample = self._sensor_codec.decode(data)
        except MessageError as exc:
            return self.rejected(exc.kind, str(exc))
        if sample.key.rig != self.rig_id:
            return self.rejected(
                "foreign", f"sample of rig {sample.key.rig!r}, this is {self.rig_id!r}"
            )
        if sample.key.trial in self._started and sample.key.trial != self.trial.trial:
            return self.rejected(
                "late",
                f"sample {sample.key.encode()} came after trial {self.trial.trial} started",
                sample.key.trial,
            )
        if self.trial is None or sample.key.trial != self.trial.trial:
            # its announcement is still on its way; keep a bounded backlog
            if len(self._early) >= _EARLY_BACKLOG:
                self._unanswered(
                    self._early.pop(0), f"{_EARLY_BACKLOG} samples already wait for their trial"
                )
            self._early.append(sample)
            return
        self._respond(sample)

    def _respond(self, sample):
        if self.stepper is None:
            return self.rejected(
                "layout",
                f"sample {sample.key.encode()} of trial {sample.key.trial}, refused for its layout",
                sample.key.trial,
            )
        # each sample is answered once, in order: a second answer would draw the excitation stream twice
        if self._answered is not None:
            index, stamp = self._answered
            if sample.key.index == index:
                return self.rejected(
                    "duplicate",
                    f"sample {sample.key.encode()} was already answered",
                    sample.key.trial,
                )
            if sample.key.index < index or sample.stamp_ns <= stamp:
                return self.rejected(
                    "out_of_order",
                    f"sample {sample.key.encode()} (stamp {sample.stamp_ns} ns) after sample "
                    f"{index} (stamp {stamp} ns)",
                    sample.key.trial,
                )
        self._answered = (sample.key.index, sample.stamp_ns)
        measured = sample.values
        if self._accelerometers.size:
            measured = merge_channels(self.layout.channels, measured, self._accelerometers)
        u_c, u = self.stepper.command(measured)
        # the command first: the plant waits for it, only the identifier for the excitation
        self._command_pub.publish(self._force_codec.encode(sample.key, sample.stamp_ns, u))
        self._excitation_pub.publish(self._force_codec.encode(sample.key, sample.stamp_ns, u_c))


def main(args=None):
    return run_node(SmaController, args)


if __name__ == "__main__":
    sys.exit(main())
