"""Driving the rig's node graph from Python, launch-free.

:class:`InProcessGraph` runs nodes on one executor in a background thread,
in a context of its own (optionally on a domain of its own). :class:`RigClient`
is a node that calls the rig's services and sets other nodes' parameters
through their real ROS interfaces, whether they run in this process or not.
"""

import threading
import time

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.srv import (
    DescribeParameters,
    GetParameters,
    ListParameters,
    SetParametersAtomically,
)
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter, parameter_value_to_python
from std_srvs.srv import Trigger

from sma_msgs_py import topics

from .common import init_rclpy

__all__ = ["wait_until", "RigClient", "InProcessGraph"]


def wait_until(predicate, timeout=30.0, what="condition"):
    """Poll ``predicate`` until it is true; raise TimeoutError naming ``what`` after ``timeout`` s."""
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            raise TimeoutError(f"timed out after {timeout} s waiting for {what}")
        time.sleep(0.005)


class RigClient(Node):
    """Calls services and sets parameters of the rig's nodes; must be spun by an executor.

    Node names are those of rig ``rig`` unless qualified (see :meth:`qualified`).
    It also keeps every node's last ``/diagnostics`` heartbeat in :attr:`heard`
    (qualified node name -> (monotonic time, key-values)), whichever rig it is of.
    """

    def __init__(self, context, name="rig_client", rig=topics.DEFAULT_RIG):
        super().__init__(name, context=context)
        self.rig = topics.check_rig_id(rig)
        self.heard = {}
        self._instances = {}  # node name -> {instance: (first heard, last heard)}
        self.create_subscription(DiagnosticArray, "/diagnostics", self._on_diagnostics, 10)

    def qualified(self, node_name: str) -> str:
        """``node_name`` as the heartbeats name it: in this client's rig (``plant_simulator`` ->
        ``rig2/plant_simulator``) unless it names its rig (``rig1/identifier``) or is absolute
        (``/bag_replay``, a node outside every rig)."""
        if node_name.startswith("/"):
            return node_name[1:]
        return node_name if "/" in node_name else f"{self.rig}/{node_name}"

    def call(self, service, srv_type=Trigger, request=None, timeout=30.0, alive=None):
        """Call ``service`` and return its response.

        ``alive()``, if given, is polled while waiting and may raise: a server
        killed after taking the request never answers, and the caller should
        hear about that rather than wait out ``timeout``.
        """
        alive = alive or (lambda: True)
        client = self.create_client(srv_type, service)
        try:
            wait_until(
                lambda: alive() and client.service_is_ready(),
                timeout,
                f"service {service} to appear",
            )
            future = client.call_async(request or srv_type.Request())
            wait_until(lambda: alive() and future.done(), timeout, f"a response from {service}")
            return future.result()
        finally:
            self.destroy_client(client)

    def set_remote(self, node_name, timeout=30.0, alive=None, **values):
        """Set parameters of another node together, through its ``set_parameters_atomically`` service.

        Returns the ``SetParametersResult`` (successful, reason).
        """
        request = SetParametersAtomically.Request(
            parameters=[Parameter(k, value=v).to_parameter_msg() for k, v in values.items()]
        )
        return self.call(
            f"/{self.qualified(node_name)}/set_parameters_atomically",
            SetParametersAtomically,
            request,
            timeout,
            alive,
        ).result

    def get_remote(self, node_name, timeout=30.0, alive=None) -> dict:
        """Every parameter of another node: ``{name: value}``."""
        listed = self.call(
            f"/{self.qualified(node_name)}/list_parameters",
            ListParameters,
            ListParameters.Request(),
            timeout,
            alive,
        )
        names = list(listed.result.names)
        values = self.call(
            f"/{self.qualified(node_name)}/get_parameters",
            GetParameters,
            GetParameters.Request(names=names),
            timeout,
            alive,
        )
        return {name: parameter_value_to_python(value) for name, value in zip(names, values.values)}

    def read_only_remote(self, node_name, names, timeout=30.0, alive=None) -> dict:
        """``{name: read_only}`` of another node's parameters ``names``."""
        if not names:
            return {}
        response = self.call(
            f"/{self.qualified(node_name)}/describe_parameters",
            DescribeParameters,
            DescribeParameters.Request(names=list(names)),
            timeout,
            alive,
        )
        return {d.name: d.read_only for d in response.descriptors}

    def _on_diagnostics(self, msg):
        for status in msg.status:
            now = time.monotonic()
            self.heard[status.name] = (now, {kv.key: kv.value for kv in status.values})
            instances = self._instances.setdefault(status.name, {})
            first, _ = instances.get(status.hardware_id, (now, now))
            instances[status.hardware_id] = (first, now)

    def duplicates(self, node_name, overlap=2.5) -> list:
        """Instances (``host:pid``) of ``node_name`` that have been speaking at the same time for ``overlap`` s.

        A restarted node is no duplicate: the dead instance fell silent before the new one spoke.
        """
        spans = sorted(
            self._instances.get(self.qualified(node_name), {}).items(), key=lambda item: item[1]
        )
        for (a, (_, last_a)), (b, (first_b, _)) in zip(spans, spans[1:]):
            if last_a - first_b >= overlap:
                return [a, b]
        return []

    def connected(self, node_name, since=0.0, **readers) -> bool:
        """Whether ``node_name``'s last heartbeat (newer than ``since``) has every input matched
        and at least the given number of readers at its writers (``sensors=2``, ...).

        Writer-side matching is what a publisher's next message depends on, and
        it lags what graph counts seen from here show.
        """
        heard, values = self.heard.get(self.qualified(node_name), (0.0, {}))
        if heard <= since or values.get("unmatched_inputs") != "0":
            return False
        return all(
            int(values.get(f"readers_{output}", 0)) >= count for output, count in readers.items()
        )

    def wait_connected(self, wanted: dict, timeout=60.0, alive=lambda: True) -> None:
        """Wait until :meth:`connected` holds for every ``{node name: {output: readers}}``.

        ``alive()`` is polled too: it may raise to stop waiting for a dead node.
        """
        for name, readers in wanted.items():
            wait_until(
                lambda name=name, readers=readers: alive() and self.connected(name, **readers),
                timeout,
                f"{name} to connect (its /diagnostics heartbeat)",
            )


class InProcessGraph:
    """Nodes on one single-threaded executor spinning in a background thread."""

    def __init__(self, domain_id=None):
        self.context = Context()
        init_rclpy(context=self.context, domain_id=domain_id)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.nodes = []
        self._thread = None

    def add(self, node_class, parameters=None, **kwargs):
        overrides = [Parameter(k, value=v) for k, v in (parameters or {}).items()]
        node = (
            node_class(context=self.context, parameter_overrides=overrides, **kwargs)
            if overrides
            else node_class(context=self.context, **kwargs)
        )
        self.nodes.append(node)
        self.executor.add_node(node)
        return node

    def start(self):
        self._thread = threading.Thread(target=self.executor.spin, daemon=True)
        self._thread.start()

    def close(self):
        # executor shutdown, join the thread, destroy the nodes, then the context
        self.executor.shutdown()
        if self._thread is not None:
            self._thread.join(timeout=10)
        for node in self.nodes:
            node.destroy_node()
        rclpy.try_shutdown(context=self.context)
