"""``identifier``: assembles trials, identifies them, reports damage, designs gains.

Samples are filed by their sample key, never by arrival order. A trial is
identified (OKID, robust ERA, CBSI, in :func:`sma_nodes.core.experiment.results.evaluate_trial`)
once the plant has announced it complete and every sample is in, on a
worker thread so the 5 Hz data keeps flowing. Each result joins the
population its announcement names; when the reference and the present
populations both hold two trials, a damage report is published. A ground
truth on ``TRUTH`` is optional (a real rig has none): a trial is identified
with the checked truth that came by its completion, or without one.

With ``record_dir`` set, every rig topic is recorded by a
:class:`sma_nodes.identifier.recorder.TrialRecorder`: one bag per population, one file per trial.
"""

import sys
import threading
import time
from concurrent.futures import ThreadPoolExecutor

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.serialization import deserialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, String
from std_srvs.srv import Trigger
from trajectory_msgs.msg import JointTrajectory

from sma_msgs_py import labels, topics
from sma_msgs_py.convert import (
    ElementReport,
    damage_report_message,
    matrices_message,
    record_message,
)

from ..core.experiment.results import (
    average_model,
    comparable,
    compare_populations,
    design_summary,
    population_summary,
)
from ..core.statistics.detection import (
    DEFAULT_SIGNIFICANCE,
    element_name,
    element_verdicts,
    has_truth,
    signed_t,
)
from ..core.support.errors import SmaError
from ..identifier.assembly import TrialBook
from ..identifier.design import design_from_trials
from ..identifier.recorder import TrialRecorder
from ..identifier.store import ResultStore
from .common import Diagnostics, Rejections, rig_of, rig_publisher, run_node, steady_timer
from .parameters import ConfigParameters, declare_own

__all__ = ["Identifier", "main"]


class Identifier(Node):
    """OKID-ERA-CBSI identification of every trial, populations and damage statistics."""

    #: its wait set (five inputs, timers, a service) costs the single-threaded executor most of the node's CPU
    executor_class = EventsExecutor

    def __init__(self, **kwargs):
        kwargs.setdefault("namespace", topics.DEFAULT_RIG)  # -r __ns:=/rig2 puts it into rig2
        super().__init__("identifier", **kwargs)
        # the layout is the announcement's; the config's reads a sample that comes before it
        self.settings = ConfigParameters(
            self,
            ("identification", "control", "structure.dofs", "sensors.channels", "actuators.dofs"),
        )
        own = {
            "reference_population": (
                labels.population_label("open_loop", "healthy"),
                "label of the healthy population of the damage test",
            ),
            "present_population": (
                labels.population_label("open_loop", "damaged"),
                "label of the present population of the damage test",
            ),
            "design_population": (
                "design",
                "label of the healthy open-loop trials the gain is designed from",
            ),
            "design_mode": (
                "full_state",
                "gain the design service computes: full_state or position (today's layout), "
                "every_channel or displacement_channels (the layout of the design trials)",
            ),
            "significance": (
                DEFAULT_SIGNIFICANCE,
                "p below which an element is reported as detected (T > 0) or increased (T < 0)",
            ),
            "record_dir": (
                "",
                "directory of the bags to record (one per population); empty: no recording",
            ),
            "campaign": ("campaign", "campaign name, the first part of every bag's name"),
            "results_dir": (
                "",
                "directory of per-trial results, reloaded at start-up; empty: memory only",
            ),
            "gap_grace_s": (
                2.0,
                "wall time after a trial's completion before missing samples count as a gap",
            ),
            "sample_reliability": (
                "reliable",
                "QoS reliability of the sample subscriptions: reliable, or best_effort on a lossy link",
            ),
        }
        declare_own(self, own, read_only={"sample_reliability"})
        self.rig_id = rig_of(self)
        reliability = self.get_parameter("sample_reliability").value
        if reliability not in topics.SAMPLE_QOS:
            raise SmaError(
                f"sample_reliability must be one of {', '.join(topics.SAMPLE_QOS)}, got {reliability!r}"
            )
        sample_qos = topics.SAMPLE_QOS[reliability]

        self._identified_pub = rig_publisher(
            self, Float64MultiArray, topics.IDENTIFIED, topics.REPORT_QOS
        )
        self._report_pub = rig_publisher(
            self, DiagnosticArray, topics.DAMAGE_REPORT, topics.REPORT_QOS
        )
        self._designed_pub = rig_publisher(
            self, Float64MultiArray, topics.DESIGNED_GAIN, topics.LATCHED_QOS
        )
        subscriptions = (
            (DiagnosticArray, topics.TRIAL, self._on_trial, topics.EVENT_QOS),
            (JointState, topics.SENSORS, lambda m: self._on_sample("measured", m), sample_qos),
            (
                JointTrajectory,
                topics.ACCELERATIONS,
                lambda m: self._on_sample("accelerations", m),
                sample_qos,
            ),
            (JointState, topics.EXCITATION, lambda m: self._on_sample("excitation", m), sample_qos),
            (Float64MultiArray, topics.TRUTH, self._on_truth, topics.EVENT_QOS),
            (Float64MultiArray, topics.ACTIVE_GAIN, self._on_active_gain, topics.LATCHED_QOS),
        )
        record_dir = self.get_parameter("record_dir").value
        self.recorder = (
            TrialRecorder(
                record_dir, self.get_parameter("campaign").value, self.rig_id, self.get_logger()
            )
            if record_dir
            else None
        )
        recording = self.recorder is not None
        # recording: these too, recorded but never decoded (inputs, so the heartbeat says when
        # they match)
        recorded_only = (
            (JointState, topics.ACTUATOR, None, sample_qos),
            (Clock, topics.CLOCK, None, topics.CLOCK_QOS),
            (Float64MultiArray, topics.DESIGNED_GAIN, None, topics.LATCHED_QOS),
        )

        # taken serialized: the trial book reads sample bytes (no message object per sample), and
        # a recorder records what DDS delivered, decoded once for the trial book
        subscribed = {
            topic: self.create_subscription(
                msg_type,
                topics.relative(topic),
                self._recording(msg_type, topic, callback) if recording else callback,
                qos,
                raw=recording or topic in topics.SAMPLE_TOPICS,
            )
            for msg_type, topic, callback, qos in subscriptions
            + (recorded_only if recording else ())
        }
        # the truth is optional: a rig without one has every input the heartbeat counts matched
        self._truth_input = subscribed.pop(topics.TRUTH)
        # and so are accelerometers: a layout without them has no writer of their readings
        subscribed.pop(topics.ACCELERATIONS)
        inputs = list(subscribed.values())
        self.create_service(
            Trigger,
            topics.relative(topics.DESIGN_GAIN),
            self._on_design_gain,
            callback_group=MutuallyExclusiveCallbackGroup(),
        )

        self.rejected = Rejections(self.get_logger(), "messages")
        self.book = TrialBook(self.rig_id, self.rejected, self.settings.config.layout)
        self._discarded_reported = 0
        self._unannounced_reported = 0
        self._lock = threading.Lock()  # guards populations (worker thread vs service)
        results_dir = self.get_parameter("results_dir").value
        self._records_pub = rig_publisher(self, String, topics.RESULT_RECORDS, topics.RECORDS_QOS)
        self._records_published = 0
        self._records_lock = threading.Lock()
        self.store = (
            ResultStore(results_dir, on_record=self._publish_record) if results_dir else None
        )
        for name, document in self.store.records() if self.store is not None else ():
            self._publish_record(
                name, document
            )  # a driver that mirrors them gets the reloaded ones too
        # label -> list of (TrialInfo, TrialResult); what an earlier run of this node identified counts too
        self.populations = self.store.load_trials() if self.store is not None else {}
        if self.populations:
            self.get_logger().info(
                f"reloaded {sum(map(len, self.populations.values()))} identified trials from {results_dir}"
            )
        self._worker = ThreadPoolExecutor(max_workers=1, thread_name_prefix="identify")
        self.pending = []  # futures of identifications in progress
        self.design = None
        self.diagnostics = Diagnostics(
            self,
            lambda: {
                **{f"rejected_{k}": v for k, v in self.rejected.counts.items()},
                "discarded_trials": len(self.book.discarded),
                "unannounced_trials": len(self.book.unannounced),
            },
            inputs,
            state=lambda: {
                "records": self._records_published,
                "truth_writers": self._truth_input.get_publisher_count(),
            },
        )
        steady_timer(self, 0.5, self._expire_gaps)

    def _publish_record(self, name, document):
        """Any thread: a stored record, for drivers that keep a copy of the results."""
        with self._records_lock:
            self._records_pub.publish(record_message(name, document))
            self._records_published += 1

    def _recording(self, msg_type, topic, callback):
        keyed = topic in topics.SAMPLE_TOPICS or topic == topics.ACCELERATIONS

        def receive(data):
            self.recorder.record(
                topic, data, time.time_ns(), labels.key_of_cdr(data) if keyed else None
            )
            if callback is not None:
                callback(
                    data if keyed else deserialize_message(data, msg_type)
                )  # the trial book reads sample bytes

        return receive

    # --- inputs -------------------------------------------------------------
    def _on_trial(self, msg):
        self._submit(self.book.on_trial(msg))
        self._report_discarded()

    def _on_truth(self, msg):
        self._submit(self.book.on_truth(msg))

    def _on_active_gain(self, msg):
        self.book.on_gain(msg)

    def _on_sample(self, stream, msg):
        self._submit(self.book.on_sample(stream, msg))

    def _expire_gaps(self):
        grace = self.get_parameter("gap_grace_s").value
        self.book.expire(grace)
        if self.recorder is not None:
            self.recorder.expire(grace)
        self._report_discarded()

    def _report_discarded(self):
        while len(self.book.discarded) > self._discarded_reported:
            info, reason = self.book.discarded[self._discarded_reported]
            self._discarded_reported += 1
            self.get_logger().warning(
                f"trial {info.trial} ({info.label}/{info.index}) will not be identified: {reason}"
            )
            if self.recorder is not None:
                self.recorder.discard_trial(info.trial, reason)
            if self.store is not None:
                self.store.save_invalid(info, reason)
        while len(self.book.unannounced) > self._unannounced_reported:
            trial_id, reason = self.book.unannounced[self._unannounced_reported]
            self._unannounced_reported += 1
            self.get_logger().warning(f"trial {trial_id} will not be identified: {reason}")
            if self.store is not None:
                self.store.save_unannounced(self.rig_id, trial_id, reason)

    # --- identification -------------------------------------------------------
    def _submit(self, ready):
        for trial in ready:
            self.get_logger().info(
                f"trial {trial.info.trial} ({trial.info.label}) complete: identifying"
            )
            future = self._worker.submit(trial.evaluate, self.settings.config)
            future.add_done_callback(lambda f, info=trial.info: self._on_identified(info, f))
            self.pending.append(future)

    def _publish(self, publisher, topic, msg):
        publisher.publish(msg)
        if self.recorder is not None:
            self.recorder.record(topic, msg, time.time_ns())

    def _on_identified(self, info, future):
        """Runs on the worker thread: publishing is thread-safe in rclpy."""
        result = future.result()
        with self._lock:
            entries = self.populations.setdefault(info.label, [])
            entries[:] = [e for e in entries if e[0].index != info.index] + [(info, result)]
        if result.ok:
            message = matrices_message(
                labels.identified_label(info.trial, info.label),
                {"M": result.M, "D": result.D, "K": result.K},
            )
            self._publish(self._identified_pub, topics.IDENTIFIED, message)
        text = f"trial {info.trial} ({info.label}) identified: quality {result.quality}" + (
            f" ({result.note})" if result.note else ""
        )
        # rclpy refuses two severities from one call site
        if result.ok:
            self.get_logger().info(text)
        else:
            self.get_logger().error(text)
        self._publish_report()
        if self.recorder is not None:
            self.recorder.finish_trial(info.trial)
        if self.store is not None:
            self.store.save_trial(
                info, result
            )  # last: a stored result means the bag file is closed too

    def summary(self, label) -> dict:
        """The population's ``results.json`` summary (identified and true K diagonals, fallbacks)."""
        with self._lock:
            results = [r for _, r in self.populations.get(label, [])]
        return population_summary(results)

    def _publish_report(self):
        reference, present = (
            self.get_parameter("reference_population").value,
            self.get_parameter("present_population").value,
        )
        healthy, damaged = self.summary(reference), self.summary(present)
        if not comparable(healthy, damaged):
            return
        stats = compare_populations(healthy, damaged)
        h, d = np.asarray(healthy["K_diag"]), np.asarray(damaged["K_diag"])
        # a null T (no spread) is infinite, signed by the means' difference, as the campaign reads it
        verdicts = element_verdicts(
            stats["p"], signed_t(stats["T"], h, d), self.get_parameter("significance").value
        )
        nan = float("nan")
        elements = []
        for i in range(h.shape[1]):
            T, p = stats["T"][i], stats["p"][i]
            elements.append(
                ElementReport(
                    name=element_name(i),
                    mean_healthy=float(h[:, i].mean()),
                    std_healthy=float(h[:, i].std(ddof=1)),
                    n_healthy=h.shape[0],
                    mean_present=float(d[:, i].mean()),
                    std_present=float(d[:, i].std(ddof=1)),
                    n_present=d.shape[0],
                    T=nan if T is None else T,
                    T_true=(
                        None
                        if not has_truth(healthy, damaged)
                        else nan
                        if stats["T_true"][i] is None
                        else stats["T_true"][i]
                    ),
                    p=nan if p is None else p,
                    verdict=verdicts[i],
                )
            )
        self._publish(
            self._report_pub,
            topics.DAMAGE_REPORT,
            damage_report_message(
                self.get_clock().now().nanoseconds, elements, f"{reference} vs {present}"
            ),
        )

    # --- design -----------------------------------------------------------------
    def _on_design_gain(self, request, response):
        label, mode = (
            self.get_parameter("design_population").value,
            self.get_parameter("design_mode").value,
        )
        with self._lock:
            entries = [(i, r) for i, r in self.populations.get(label, []) if r.ok]
        model = average_model([r for _, r in entries])
        if model is None:
            response.success, response.message = (
                False,
                f"population {label!r} has no identified trial to design from",
            )
            return response
        first = min(entries, key=lambda e: e[0].index)[0]
        try:
            design = design_from_trials(model, first, mode, self.settings.config.control)
        except SmaError as exc:
            response.success, response.message = False, f"design refused: {exc}"
            return response
        self.design = design
        if self.store is not None:
            self.store.save_design(mode, design, len(entries))
        self._publish(
            self._designed_pub,
            topics.DESIGNED_GAIN,
            matrices_message(labels.gain_label(mode), {"F": design.controller_gain}),
        )
        response.success = True
        response.message = f"{mode} gain from {len(entries)} trials: {design_summary(design)}"
        self.get_logger().info(response.message)
        return response

    def destroy_node(self):
        self._worker.shutdown(wait=True)
        if self.recorder is not None:
            self.recorder.close()
        return super().destroy_node()


def main(args=None):
    return run_node(Identifier, args)


if __name__ == "__main__":
    sys.exit(main())
