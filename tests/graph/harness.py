"""Launch-free drivers for the rig's node graph in tests.

:class:`InProcessGraph` runs nodes on one executor in a background thread,
in a context of its own on a domain of its own. :class:`Probe` is a node
that records what it receives, and calls services and sets parameters of
other nodes (in or out of process) through their real ROS interfaces.
"""

import itertools
import os
import threading
import time

import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rcl_interfaces.srv import SetParametersAtomically
from std_srvs.srv import Trigger

_domains = itertools.count()


def fresh_domain() -> int:
    """A domain id for one test: the session's base plus a counter (ids stay below 233)."""
    return (int(os.environ.get("ROS_DOMAIN_ID", "1")) + next(_domains)) % 200 + 1


def wait_until(predicate, timeout=30.0, what="condition"):
    """Poll ``predicate`` until it is true; fail with ``what`` after ``timeout`` seconds."""
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            raise TimeoutError(f"timed out after {timeout} s waiting for {what}")
        time.sleep(0.005)


class Probe(Node):
    """Records messages of the given topics and drives other nodes' interfaces."""

    def __init__(self, context, subscriptions=()):
        super().__init__("test_probe", context=context)
        self.received = {}
        for msg_type, topic, qos in subscriptions:
            self.received[topic] = []
            self.create_subscription(msg_type, topic, lambda msg, t=topic: self.received[t].append((time.monotonic(), msg)), qos)

    def call(self, service, srv_type=Trigger, request=None, timeout=30.0):
        client = self.create_client(srv_type, service)
        if not client.wait_for_service(timeout_sec=timeout):
            raise TimeoutError(f"service {service} did not appear")
        future = client.call_async(request or srv_type.Request())
        wait_until(future.done, timeout, f"a response from {service}")
        self.destroy_client(client)
        return future.result()

    def set_remote(self, node_name, timeout=30.0, **values):
        """Set parameters of another node together, through its ``set_parameters_atomically`` service.

        Returns the ``SetParametersResult`` (successful, reason).
        """
        request = SetParametersAtomically.Request(parameters=[Parameter(k, value=v).to_parameter_msg() for k, v in values.items()])
        return self.call(f"/{node_name}/set_parameters_atomically", SetParametersAtomically, request, timeout).result


class InProcessGraph:
    """Nodes on one single-threaded executor spinning in a background thread."""

    def __init__(self, domain_id=None):
        self.domain_id = fresh_domain() if domain_id is None else domain_id
        self.context = Context()
        rclpy.init(context=self.context, domain_id=self.domain_id)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.nodes = []
        self._thread = None

    def add(self, node_class, parameters=None, **kwargs):
        overrides = [Parameter(k, value=v) for k, v in (parameters or {}).items()]
        node = node_class(context=self.context, parameter_overrides=overrides, **kwargs) if overrides else node_class(context=self.context, **kwargs)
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
