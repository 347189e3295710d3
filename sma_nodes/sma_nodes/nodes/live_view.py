"""``live_view``: every rig on the domain, live in Foxglove (or Lichtblick), over its WebSocket protocol.

    ros2 run sma_nodes live_view --ros-args -p port:=8765
    sma-rig view

Open ``ws://localhost:8765`` in the Foxglove app and import the layout
``docs/foxglove/sma_rig.json`` (one rig, ``/rig``; ``sma-rig campaign --view`` writes
the layout of its own rigs, :mod:`sma_nodes.nodes.live_view_layout`). Every rig topic of every rig (``/rig/...``,
``/rig1/...``, a ``bag_replay``'s) and ``/diagnostics`` is a channel under its
ROS name, with its ROS schema (``ros2msg``) and its CDR bytes unchanged; the
``clock`` topic is the server's time.

- A ROS topic is subscribed to only while some viewer is subscribed to its
  channel (the time topic always): an idle viewer costs the rig nothing.
- Sample streams are taken best-effort, so a frozen viewer cannot hold back
  the rig, and thinned by sample index to at most ``max_rate_hz`` per stream
  (every k-th sample, k a power of two; a 5 Hz realtime rig loses none).
- The state a late viewer must see (:data:`sma_msgs_py.topics.VIEWER_KEPT`:
  gains, identified structure, damage report, trial announcement) is kept and
  sent again when a viewer subscribes. The protocol's server logs to every
  viewer of a channel, so the viewers already watching get it again too, with
  its original time.
- The parameters of every node are the viewer's, named ``<node>.<parameter>``
  (``/rig/plant_simulator.trial.samples``); a refused set comes back as a
  status message with the node's reason.
- The rig's trial and design triggers and ``bag_replay``'s controls are
  services of the viewer.
- Publishing from the viewer into ROS is off unless ``client_publish`` is true.

The protocol has no authentication: the server binds to 127.0.0.1 unless
``address`` says otherwise, and then warns once.
"""

import struct
import sys
import threading
import time
from array import array
from collections import deque
from dataclasses import dataclass, field

import foxglove
from foxglove import (
    MessageSchema,
    Parameter,
    ParameterType,
    Schema,
    Service,
    ServiceSchema,
    StatusLevel,
)
from foxglove.websocket import Capability
from rclpy.experimental import EventsExecutor
from rclpy.serialization import deserialize_message, serialize_message

from sma_msgs_py import topics
from sma_msgs_py.convert import sample_key

from ..bag.reader import message_class
from ..bag.schema import message_type, service_definitions
from ..core.support.decimate import Decimation
from ..core.support.errors import SmaError
from .common import run_node, steady_timer
from .live_view_layout import SHIPPED
from .parameters import declare_own
from .rig_client import RigClient

__all__ = ["LiveView", "main"]

_LOOPBACK = ("127.0.0.1", "localhost", "::1")
_DISCOVERY_PERIOD_S = 1.0
_SYNC_PERIOD_S = 0.05
_REMOTE_TIMEOUT_S = 5.0
_PARAMETERS = {
    "address": ("127.0.0.1", "address the WebSocket server binds to (no authentication!)"),
    "port": (8765, "WebSocket port; 0: any free one"),
    "max_rate_hz": (
        50.0,
        "most samples per second forwarded per sample stream (every k-th index); 0: all",
    ),
    "clock": (topics.CLOCK, "sim-time topic that is the server's time (/rig1/clock, ...)"),
    "client_publish": (False, "let viewers publish into ROS"),
}


@dataclass
class _Served:
    """One ROS topic served as a channel."""

    channel: foxglove.Channel
    type_name: str
    decimation: Decimation | None  # sample streams only
    kept: deque | None  # state for late viewers
    viewers: set = field(default_factory=set)  # client ids subscribed
    subscription: object = None


class _Listener:
    """The server's callbacks (on its threads), handed to the node."""

    def __init__(self, view: "LiveView"):
        self._view = view

    def on_subscribe(self, client, channel):
        self._view.viewer_subscribed(client.id, channel.id)

    def on_unsubscribe(self, client, channel):
        self._view.viewer_unsubscribed(client.id, channel.id)

    def on_get_parameters(self, client, param_names, request_id=None):
        return self._view.get_viewer_parameters(param_names)

    def on_set_parameters(self, client, parameters, request_id=None):
        return self._view.set_viewer_parameters(parameters)

    def on_client_advertise(self, client, channel):
        self._view.viewer_advertised(client.id, channel)

    def on_client_unadvertise(self, client, client_channel_id):
        self._view.viewer_unadvertised(client.id, client_channel_id)

    def on_message_data(self, client, client_channel_id, data):
        self._view.viewer_published(client.id, client_channel_id, data)


def _viewer_parameter(name: str, value) -> Parameter:
    """A ROS parameter value as the viewer's parameter (floats keep their type)."""
    if value is None:
        return Parameter(name)
    if isinstance(value, (array, tuple)):
        value = list(value)
    if isinstance(value, float):
        return Parameter(name, value=value, type=ParameterType.Float64)
    if isinstance(value, list) and value and all(isinstance(v, float) for v in value):
        return Parameter(name, value=value, type=ParameterType.Float64Array)
    return Parameter(name, value=value)


def _ros_value(parameter: Parameter):
    """The viewer's parameter value as ROS gets it (a whole float stays a float)."""
    value = parameter.get_value()
    if parameter.type == ParameterType.Float64:
        return float(value)
    if parameter.type == ParameterType.Float64Array:
        return [float(v) for v in value]
    return value


def _split_parameter(name: str) -> tuple:
    """``/rig/plant_simulator.trial.samples`` -> ``('/rig/plant_simulator', 'trial.samples')``."""
    node, dot, parameter = name.partition(".")
    if not dot or not node.startswith("/") or not parameter:
        raise ValueError(
            f"parameter {name!r} is not <node>.<parameter> (/rig/plant_simulator.mode)"
        )
    return node, parameter


class LiveView(RigClient):
    """A Foxglove WebSocket server that mirrors the rigs' topics, parameters and services."""

    #: rclpy's events executor roughly halves the cost of each message taken from a rig
    executor_class = EventsExecutor

    def __init__(self, **kwargs):
        super().__init__(kwargs.pop("context", None), "live_view")
        declare_own(self, _PARAMETERS, read_only=True)
        value = {name: self.get_parameter(name).value for name in _PARAMETERS}
        if not 0 <= value["port"] <= 65535 or value["max_rate_hz"] < 0:
            raise SmaError(
                f"port must be 0..65535 and max_rate_hz >= 0, got {value['port']} "
                f"and {value['max_rate_hz']}"
            )
        self.max_rate_hz = float(value["max_rate_hz"])
        self.time_topic = value["clock"]
        self._lock = threading.Lock()
        self._served = {}  # ROS topic -> _Served
        self._by_channel = {}  # channel id -> _Served
        self._offered_services = set()
        self._advertised = {}  # (client id, client channel id) -> publisher
        self.server_time_ns = None
        capabilities = [
            Capability.Parameters,
            Capability.Services,
            Capability.Time,
        ] + ([Capability.ClientPublish] if value["client_publish"] else [])
        try:
            self.server = foxglove.start_server(
                name="sma_rig live_view",
                host=value["address"],
                port=value["port"],
                capabilities=capabilities,
                supported_encodings=["cdr"],
                server_listener=_Listener(self),
            )
        except Exception as exc:  # the SDK raises its own error for a port in use, a bad address
            raise SmaError(
                f"cannot serve on {value['address']}:{value['port']}: {exc} "
                "(another live_view? set -p port:=N)"
            ) from None
        self.port = self.server.port
        if value["address"] not in _LOOPBACK:
            self.get_logger().warning(
                f"serving on {value['address']}:{self.port}: the Foxglove WebSocket protocol has no "
                "authentication, so anyone who reaches this port reads every rig topic, sets "
                "parameters and calls services; bind to 127.0.0.1 and tunnel (ssh -L) instead"
            )
        host = "localhost" if value["address"] in _LOOPBACK else value["address"]
        self.get_logger().info(
            f"Foxglove live view on ws://{host}:{self.port}; import the layout {SHIPPED} "
            "(one rig; a campaign's --view writes the one of its rigs)"
        )
        # subscriptions change on the executor thread (the events executor has no guard conditions)
        self._changed = threading.Event()
        steady_timer(self, _SYNC_PERIOD_S, self._sync_if_changed)
        steady_timer(self, _DISCOVERY_PERIOD_S, self._discover)
        self._discover()

    # -- discovery and subscriptions (executor thread) --

    def _discover(self):
        for name, types in self.get_topic_names_and_types():
            if name not in self._served and len(types) == 1 and topics.viewer_topic(name, types[0]):
                self._serve(name, types[0])
        for name, types in self.get_service_names_and_types():
            if (
                name not in self._offered_services
                and len(types) == 1
                and topics.viewer_service(name, types[0])
            ):
                self._offer_service(name, types[0])

    def _serve(self, name: str, type_name: str):
        channel = foxglove.Channel(
            name,
            message_encoding="cdr",
            schema=Schema(
                name=type_name,
                encoding="ros2msg",
                data=message_type(type_name).definition.encode(),
            ),
        )
        default = topics.default_name(name)
        served = _Served(
            channel,
            type_name,
            Decimation(self.max_rate_hz) if default in topics.SAMPLE_TOPICS else None,
            deque(maxlen=topics.VIEWER_KEPT[default]) if default in topics.VIEWER_KEPT else None,
        )
        with self._lock:
            self._served[name] = served
            self._by_channel[channel.id()] = served
        self._sync_subscriptions()

    def _sync_if_changed(self):
        if self._changed.is_set():
            self._changed.clear()
            self._sync_subscriptions()

    def _sync_subscriptions(self):
        """Subscribe to the topics some viewer watches (and the time topic); drop the others."""
        with self._lock:
            wanted = {
                name: served
                for name, served in self._served.items()
                if served.viewers or name == self.time_topic
            }
            for name, served in self._served.items():
                if name not in wanted and served.subscription is not None:
                    self.destroy_subscription(served.subscription)
                    served.subscription = None
                    if served.kept is not None:
                        served.kept.clear()  # DDS hands the history over again on the next subscription
            for name, served in wanted.items():
                if served.subscription is None:
                    served.subscription = self.create_subscription(
                        message_class(served.type_name),
                        name,
                        lambda data, s=served, t=name: self._forward(s, t, data),
                        topics.viewer_qos(name),
                        raw=True,
                    )

    def _forward(self, served: _Served, topic: str, data: bytes):
        if topic == self.time_topic:
            sec, nanosec = struct.unpack_from("<iI", data, 4)
            self.server_time_ns = sec * 1_000_000_000 + nanosec
            self.server.broadcast_time(self.server_time_ns)
            if not served.viewers:
                return
        if served.decimation is not None:
            key = sample_key(data)
            if key is not None and not served.decimation.keeps(key.index, time.monotonic()):
                return
        log_time = self.server_time_ns if self.server_time_ns is not None else time.time_ns()
        if served.kept is not None:
            with self._lock:
                served.kept.append((data, log_time))
        served.channel.log(data, log_time=log_time)

    # -- viewers (server threads) --

    def viewer_subscribed(self, client_id: int, channel_id: int):
        def add(served: _Served) -> list:
            served.viewers.add(client_id)
            return list(served.kept or ())

        served, kept = self._change_viewers(channel_id, add)
        for data, log_time in kept or ():
            served.channel.log(data, log_time=log_time)

    def viewer_unsubscribed(self, client_id: int, channel_id: int):
        self._change_viewers(channel_id, lambda served: served.viewers.discard(client_id))

    def _change_viewers(self, channel_id: int, change) -> tuple:
        """``change(served)`` of the channel's served topic under the lock, then the topics follow.

        Returns the served topic and what ``change`` returned; ``(None, None)`` for a channel
        that is not served.
        """
        with self._lock:
            served = self._by_channel.get(channel_id)
            if served is None:
                return None, None
            result = change(served)
        self._changed.set()
        return served, result

    def _rig_nodes(self) -> list:
        """Fully qualified names of the nodes whose parameters a viewer sees (all but this one)."""
        own = self.get_fully_qualified_name()
        names = [
            f"{namespace.rstrip('/')}/{name}"
            for name, namespace in self.get_node_names_and_namespaces()
            if not name.startswith("_")
        ]
        return sorted(set(names) - {own})

    def get_viewer_parameters(self, names) -> list:
        """The viewer's parameters ``names`` (all of every node if empty)."""
        wanted = {}
        for name in names:
            try:
                node, parameter = _split_parameter(name)
            except ValueError:
                continue
            wanted.setdefault(node, set()).add(parameter)
        out = []
        for node in sorted(wanted) if names else self._rig_nodes():
            try:
                values = self.get_remote(node, timeout=_REMOTE_TIMEOUT_S)
            except TimeoutError as exc:
                self.get_logger().warning(f"parameters of {node}: {exc}")
                continue
            out += [
                _viewer_parameter(f"{node}.{parameter}", value)
                for parameter, value in sorted(values.items())
                if not names or parameter in wanted[node]
            ]
        return out

    def set_viewer_parameters(self, parameters) -> list:
        """Set the viewer's parameters, node by node; a refusal becomes a status with its reason."""
        by_node = {}
        for p in parameters:
            try:
                node, parameter = _split_parameter(p.name)
            except ValueError as exc:
                self.server.publish_status(str(exc), StatusLevel.Error)
                continue
            by_node.setdefault(node, {})[parameter] = _ros_value(p)
        for node, values in by_node.items():
            try:
                result = self.set_remote(node, timeout=_REMOTE_TIMEOUT_S, **values)
            except TimeoutError as exc:
                self.server.publish_status(f"{node}: {exc}", StatusLevel.Error)
                continue
            if not result.successful:
                self.server.publish_status(
                    f"{node} refused {', '.join(values)}: {result.reason}", StatusLevel.Warning
                )
        return self.get_viewer_parameters([p.name for p in parameters])

    def _offer_service(self, name: str, type_name: str):
        srv_class = message_class(type_name)
        request, response = service_definitions(type_name)

        def schema(text, half):
            return MessageSchema(
                encoding="cdr",
                schema=Schema(name=f"{type_name}_{half}", encoding="ros2msg", data=text.encode()),
            )

        def handler(call) -> bytes:
            reply = self.call(
                name,
                srv_class,
                deserialize_message(call.payload, srv_class.Request),
                timeout=_REMOTE_TIMEOUT_S,
            )
            return serialize_message(reply)

        self.server.add_services(
            [
                Service(
                    name,
                    schema=ServiceSchema(
                        type_name,
                        request=schema(request, "Request"),
                        response=schema(response, "Response"),
                    ),
                    handler=handler,
                )
            ]
        )
        self._offered_services.add(name)

    def viewer_advertised(self, client_id: int, channel):
        try:
            if channel.encoding != "cdr":
                raise SmaError(f"encoding {channel.encoding!r}, not cdr")
            publisher = self.create_publisher(message_class(channel.schema_name), channel.topic, 10)
        except SmaError as exc:  # a type not installed (BagError) too
            self.server.publish_status(
                f"cannot publish on {channel.topic}: {exc}", StatusLevel.Error
            )
            return
        with self._lock:
            self._advertised[(client_id, channel.id)] = publisher

    def viewer_unadvertised(self, client_id: int, client_channel_id: int):
        with self._lock:
            publisher = self._advertised.pop((client_id, client_channel_id), None)
        if publisher is not None:
            self.destroy_publisher(publisher)

    def viewer_published(self, client_id: int, client_channel_id: int, data: bytes):
        with self._lock:
            publisher = self._advertised.get((client_id, client_channel_id))
        if publisher is not None:
            publisher.publish(bytes(data))  # serialized CDR goes out as it is

    def destroy_node(self):
        self.server.stop()
        return super().destroy_node()


def main(args=None):
    return run_node(LiveView, args)


if __name__ == "__main__":
    sys.exit(main())
