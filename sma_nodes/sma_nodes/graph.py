"""Driving the rig's node graph from Python, launch-free.

:class:`InProcessGraph` runs nodes on one executor in a background thread,
in a context of its own (optionally on a domain of its own). :class:`RigClient`
is a node that calls the rig's services and sets other nodes' parameters
through their real ROS interfaces, whether they run in this process or not.
"""

import threading
import time

import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rcl_interfaces.srv import SetParametersAtomically
from std_srvs.srv import Trigger

__all__ = ["wait_until", "RigClient", "InProcessGraph"]


def wait_until(predicate, timeout=30.0, what="condition"):
    """Poll ``predicate`` until it is true; raise TimeoutError naming ``what`` after ``timeout`` s."""
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            raise TimeoutError(f"timed out after {timeout} s waiting for {what}")
        time.sleep(0.005)


class RigClient(Node):
    """Calls services and sets parameters of the rig's nodes; must be spun by an executor."""

    def __init__(self, context, name="rig_client"):
        super().__init__(name, context=context)

    def call(self, service, srv_type=Trigger, request=None, timeout=30.0):
        client = self.create_client(srv_type, service)
        try:
            if not client.wait_for_service(timeout_sec=timeout):
                raise TimeoutError(f"service {service} did not appear")
            future = client.call_async(request or srv_type.Request())
            wait_until(future.done, timeout, f"a response from {service}")
            return future.result()
        finally:
            self.destroy_client(client)

    def set_remote(self, node_name, timeout=30.0, **values):
        """Set parameters of another node together, through its ``set_parameters_atomically`` service.

        Returns the ``SetParametersResult`` (successful, reason).
        """
        request = SetParametersAtomically.Request(parameters=[Parameter(k, value=v).to_parameter_msg() for k, v in values.items()])
        return self.call(f"/{node_name}/set_parameters_atomically", SetParametersAtomically, request, timeout).result


class InProcessGraph:
    """Nodes on one single-threaded executor spinning in a background thread."""

    def __init__(self, domain_id=None):
        self.context = Context()
        if domain_id is None:
            rclpy.init(context=self.context)
        else:
            rclpy.init(context=self.context, domain_id=domain_id)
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
