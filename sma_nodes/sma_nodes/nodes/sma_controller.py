"""``sma_controller``: the digital SMA controller ``u = u_c - F y``.

It wraps :class:`sma_nodes.core.dynamics.controller.ControllerStepper`. For each trial
the plant announces, it seeds its excitation stream from the announcement's
(seed, population, index), exactly as the offline campaign does; then it
answers every sensor sample with the excitation and the command, once and
in order: a duplicated or out-of-order sample is refused and counted.

A loop that feeds back accelerometers (a layout loop whose gain is nonzero on an
acceleration channel) answers a sample once both its messages are in, the
displacements and velocities on ``SENSORS`` and the accelerations on
``ACCELERATIONS``, paired by their sample key in whichever order they arrive. Only
such a loop subscribes to the accelerations; every other answers the sensors alone.
"""

import sys

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.msg import SetParametersResult
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from trajectory_msgs.msg import JointTrajectory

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

from ..core.dynamics.controller import (
    FEEDBACK_MODES,
    LAYOUT_LOOPS,
    LOOPS,
    FeedbackLaw,
    feedback_outputs,
    feeds_back_accelerometers,
)
from ..core.dynamics.layout import Layout
from ..core.experiment.trial_setup import make_controller
from ..core.support.errors import SmaError, prefixed
from .common import Diagnostics, Rejections, rig_of, rig_publisher, run_node, sample_subscription
from .parameters import ConfigParameters, declare_own

__all__ = ["SmaController", "main"]

GAIN_SOURCES = ("parameter", "topic")
_EARLY_BACKLOG = 100
#: The two messages of a sample on a layout with accelerometers.
_SENSORS, _ACCELERATIONS = "sensors", "accelerations"
_PARTNER = {_SENSORS: _ACCELERATIONS, _ACCELERATIONS: _SENSORS}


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
            "mode": ("open_loop", f"feedback loop: {', '.join(LOOPS)}"),
            "gain": (
                [0.0],
                "F, row-major: N x 2N (full_state) or N x N (position); in a layout loop r x q "
                "on the layout's q channels (actuators.dofs x sensors.channels, in order), or "
                "r x (q + r) compensated, [F, -F Da_hat], its last r columns on the last "
                "command; ignored in open_loop",
            ),
            "gain_source": (
                "parameter",
                "parameter (the gain parameter) or topic (the identifier's designed gain)",
            ),
        }
        declare_own(self, own)
        self.rig_id = rig_of(self)
        self.dofs = self.settings.config.structure.dofs
        # the rig's layout (read-only parameters): what a layout loop's gain is shaped for
        self.rig_layout = self.settings.config.layout
        self._use_layout(self.rig_layout)
        self._designed = None
        self.gain = self._checked_gain(
            self.get_parameter("mode").value, self.get_parameter("gain").value
        )
        self.add_on_set_parameters_callback(self._validate_own)
        self._acceleration_input = None  # the subscription, while a loop feeds them back

        self._excitation_pub = rig_publisher(self, JointState, topics.EXCITATION, topics.STREAM_QOS)
        self._command_pub = rig_publisher(self, JointState, topics.ACTUATOR, topics.STREAM_QOS)
        self._active_gain_pub = rig_publisher(
            self, Float64MultiArray, topics.ACTIVE_GAIN, topics.LATCHED_QOS
        )
        inputs = [
            self.create_subscription(
                DiagnosticArray, topics.relative(topics.TRIAL), self._on_trial, topics.EVENT_QOS
            ),
            sample_subscription(self, JointState, topics.SENSORS, self._on_sensor),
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
        # a trial that feeds back accelerometers: index -> {stream: sample} of the samples
        # one of whose two messages is in; None: the sensors alone answer
        self._halves = None
        self._early = []  # (stream, sample) of a trial whose announcement has not arrived yet
        self._started = set()  # ids of the trials announced here
        self.rejected = Rejections(self.get_logger(), "messages")
        self.diagnostics = Diagnostics(
            self,
            lambda: {f"rejected_{k}": v for k, v in self.rejected.counts.items()},
            inputs,
            {"excitation": self._excitation_pub, "commands": self._command_pub},
        )
        self._follow_accelerometers(self.get_parameter("mode").value, self.gain)
        self._publish_active_gain()

    # --- gain ---------------------------------------------------------------
    def _checked_gain(self, mode, values):
        """The gain matrix of ``values`` for ``mode`` on the rig's layout; None in open loop."""
        if mode not in LOOPS:
            raise SmaError(f"mode must be one of {', '.join(LOOPS)}, got {mode!r}")
        if mode == "open_loop":
            return None
        F = np.asarray(values, dtype=float)
        if mode in FEEDBACK_MODES:
            shapes = [(self.dofs, feedback_outputs(mode, self.dofs).shape[0])]
        else:
            r, q = self.rig_layout.inputs, self.rig_layout.outputs
            shapes = [(r, q), (r, q + r)]
        fitting = [shape for shape in shapes if shape[0] * shape[1] == F.size]
        if not fitting or not np.all(np.isfinite(F)):
            needed = " or ".join(f"{a * b} finite values ({a} x {b})" for a, b in shapes)
            raise SmaError(f"a {mode} gain needs {needed}, got {F.size}")
        F = F.reshape(fitting[0])
        if mode in LAYOUT_LOOPS:  # a compensated gain whose loop has no solution u[k]
            FeedbackLaw(mode, F, self.rig_layout.inputs, self.rig_layout.outputs)
        return F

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
            self._follow_accelerometers(mode, candidate)
            self._publish_active_gain(mode)
        return SetParametersResult(successful=True)

    def _follow_accelerometers(self, mode, gain):
        """Subscribe to the accelerations once a loop feeds them back: before its first trial,
        so the plant's writer matches it in time. Unsubscribed at the next trial that does not."""
        if self._acceleration_input is not None or not feeds_back_accelerometers(
            mode, gain, self.rig_layout.channels
        ):
            return
        self._acceleration_input = sample_subscription(
            self, JointTrajectory, topics.ACCELERATIONS, self._on_accelerations
        )
        self.diagnostics.inputs.append(self._acceleration_input)
        self.get_logger().info(f"{mode} feeds back accelerometers: reading {topics.ACCELERATIONS}")

    def _stop_reading_accelerations(self):
        self.diagnostics.inputs.remove(self._acceleration_input)
        self.destroy_subscription(self._acceleration_input)
        self._acceleration_input = None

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
        self._acceleration_codec = SampleCodec(self.dofs, "acceleration", layout.channels)
        # a loop that does not feed the accelerometers back (open loop, a zero column) reads
        # none of their readings: the sensor vector gets zeros there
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
            if self.trial is not None and info.trial == self.trial.trial:
                self._drop_unpaired(f"trial {info.trial} ended ({info.state})")
            return  # the end of a trial: nothing to answer any more
        if info.dofs != self.dofs:
            return self.rejected(
                "dofs",
                f"trial {info.trial} has {info.dofs} DOF, this controller {self.dofs}",
                info.trial,
            )
        layout = Layout(info.dofs, info.channels, info.actuator_dofs)
        mode = self.get_parameter("mode").value
        if self.trial is not None:
            self._drop_unpaired(f"trial {info.trial} started")
        self.trial = info
        self._started.add(info.trial)
        self._answered = None
        self._use_layout(layout)
        pairing = feeds_back_accelerometers(mode, self.gain, layout.channels)
        if self._acceleration_input is not None and not pairing:
            self._stop_reading_accelerations()
        self._halves = {} if pairing else None
        try:
            self.stepper = self._stepper(info, layout, mode, pairing)
        except SmaError as exc:
            self.stepper = None
            self.rejected("layout", f"trial {info.trial} refused: {exc}", info.trial)
        waiting, self._early = self._early, []
        for stream, sample in waiting:
            if sample.key.trial == info.trial:
                self._take(stream, sample)
            else:
                self._unanswered(stream, sample, f"trial {info.trial} started")

    def _stepper(self, info, layout, mode, pairing):
        """The trial's controller stepper, seeded from its announcement, on its layout.

        Raises
        ------
        SmaError
            One line: the loop cannot run on the announced layout.
        """
        if mode in ("full_state", "position") and not layout.is_every_mass:
            raise SmaError(
                f"it has the layout {layout.describe()}: {mode} feeds back a displacement and "
                f"a velocity on every mass; run this layout open_loop or {' or '.join(LAYOUT_LOOPS)}"
            )
        if pairing and self._acceleration_input is None:
            raise SmaError(
                f"its layout {layout.describe()} has accelerometers the {mode} gain feeds back, "
                "and the rig's sensors.channels, which this controller reads, none"
            )
        declared = not layout.is_every_mass
        config = self.settings.config.replace(
            trial={"seed": info.seed},
            sensors={"channels": [list(c) for c in layout.channels] if declared else None},
            actuators={"dofs": list(layout.actuators) if declared else None},
        )
        with prefixed(f"on its layout {layout.describe()}, "):
            return make_controller(config, mode, self.gain, info.population, info.index)

    def _unanswered(self, stream, sample, why):
        self.rejected(
            "unannounced",
            f"{stream} of sample {sample.key.encode()} of a trial never announced here, "
            f"dropped: {why}",
            sample.key.trial,
        )

    def _on_sensor(self, data):
        self._on_message(_SENSORS, self._sensor_codec, data)

    def _on_accelerations(self, data):
        self._on_message(_ACCELERATIONS, self._acceleration_codec, data)

    def _on_message(self, stream, codec, data):
        """The serialized message ``data`` of ``stream``, read with ``codec``; one it cannot
        read is rejected."""
        try:
            sample = codec.decode(data)
        except MessageError as exc:
            return self.rejected(exc.kind, str(exc))
        self._on_sample(stream, sample)

    def _on_sample(self, stream, sample):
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
                    *self._early.pop(0), f"{_EARLY_BACKLOG} messages already wait for their trial"
                )
            self._early.append((stream, sample))
            return
        self._take(stream, sample)

    def _take(self, stream, sample):
        """One of a sample's messages, of the trial in progress: answered, or kept for its partner."""
        if self.stepper is None:
            return self.rejected(
                "layout",
                f"{stream} of sample {sample.key.encode()} of trial {sample.key.trial}, refused "
                "for its layout",
                sample.key.trial,
            )
        if self._out_of_turn(stream, sample):
            return
        if self._halves is None:
            if stream == _ACCELERATIONS:
                return self.rejected(
                    "unread",
                    f"accelerations of sample {sample.key.encode()}: its loop feeds back none",
                    sample.key.trial,
                )
            return self._respond(sample, self._accelerometers)
        halves = self._halves.setdefault(sample.key.index, {})
        if stream in halves:
            return self.rejected(
                "duplicate",
                f"{stream} of sample {sample.key.encode()} came twice, kept the first",
                sample.key.trial,
            )
        halves[stream] = sample
        if len(halves) == 2:
            del self._halves[sample.key.index]
            self._drop_unpaired(f"sample {sample.key.index} was answered", sample.key.index)
            self._respond(halves[_SENSORS], halves[_ACCELERATIONS].values)

    def _out_of_turn(self, stream, sample) -> bool:
        """Refuse a message of a sample answered already, or older than it: each sample is
        answered once, in order (a second answer would draw the excitation stream twice)."""
        if self._answered is None:
            return False
        index, stamp = self._answered
        if sample.key.index == index:
            self.rejected(
                "duplicate",
                f"{stream} of sample {sample.key.encode()}, which was already answered",
                sample.key.trial,
            )
            return True
        if sample.key.index < index or sample.stamp_ns <= stamp:
            self.rejected(
                "out_of_order",
                f"{stream} of sample {sample.key.encode()} (stamp {sample.stamp_ns} ns) after "
                f"sample {index} (stamp {stamp} ns)",
                sample.key.trial,
            )
            return True
        return False

    def _drop_unpaired(self, why, before=None):
        """Count the kept messages (of samples before ``before``; None: all) whose partner never
        came: they will never be answered."""
        if not self._halves:
            return
        for index in sorted(i for i in self._halves if before is None or i < before):
            ((stream, sample),) = self._halves.pop(index).items()
            self.rejected(
                "unpaired",
                f"{stream} of sample {sample.key.encode()} came without its {_PARTNER[stream]}, "
                f"never answered: {why}",
                sample.key.trial,
            )

    def _respond(self, sample, accelerations):
        self._answered = (sample.key.index, sample.stamp_ns)
        measured = sample.values
        if accelerations.size:
            measured = merge_channels(self.layout.channels, measured, accelerations)
        u_c, u = self.stepper.command(measured)
        # the command first: the plant waits for it, only the identifier for the excitation
        self._command_pub.publish(self._force_codec.encode(sample.key, sample.stamp_ns, u))
        self._excitation_pub.publish(self._force_codec.encode(sample.key, sample.stamp_ns, u_c))


def main(args=None):
    return run_node(SmaController, args)


if __name__ == "__main__":
    sys.exit(main())
