"""ROS parameters that mirror the campaign configuration's keys.

A node declares the config sections it needs as parameters named
``<section>.<key>`` (so one params YAML serves the nodes and the offline
campaign) with descriptors taken from the schema, and validates every change
through :func:`sma_nodes.core.config.config_from_dict`: a bad value is refused
with the schema's reason and the old value stays.
"""

import dataclasses
import math

from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    SetParametersResult,
)

from ..core.config import CampaignConfig, config_from_dict
from ..core.errors import ConfigError

__all__ = ["ConfigParameters"]

_INT_LIMIT = 2**62


def _ros_default(value):
    """ROS has no null and no tuples: null becomes 0.0 (for ``force_limit``: none), tuples lists."""
    if value is None:
        return 0.0
    return list(value) if isinstance(value, tuple) else value


def _descriptor(field, read_only: bool, default) -> ParameterDescriptor:
    descriptor = ParameterDescriptor(description=field.metadata["doc"], read_only=read_only)
    bounds = getattr(field.metadata["check"], "bounds", None)
    if bounds is None:
        # numbers or lists (mass, stiffness) and optional numbers take any type; the schema checks them
        descriptor.dynamic_typing = not isinstance(default, str)
    elif field.metadata["check"].integer:
        low, high = bounds
        descriptor.integer_range = [
            IntegerRange(
                from_value=-_INT_LIMIT if low is None else low,
                to_value=_INT_LIMIT if high is None else high,
                step=0,
            )
        ]
    else:
        low, high = bounds
        descriptor.floating_point_range = [
            FloatingPointRange(
                from_value=-math.inf if low is None else float(low),
                to_value=math.inf if high is None else float(high),
                step=0.0,
            )
        ]
    return descriptor


def _config_value(key, value):
    if key == "control.force_limit":
        return None if value == 0.0 else value
    if isinstance(value, (list, tuple)) or type(value).__name__ == "array":
        return list(value)
    return value


class ConfigParameters:
    """Declares config sections as parameters of ``node`` and validates changes.

    Parameters
    ----------
    node : rclpy.node.Node
    sections : sequence of str
        Config sections to declare, e.g. ``("structure", "sensors")``.
    read_only : set of str
        Parameter names that cannot change after start-up.
    defaults : dict, optional
        Defaults that differ from the schema's, by parameter name.
    """

    def __init__(self, node, sections, read_only=(), defaults=None):
        self._node = node
        self.names = []
        defaults = defaults or {}
        template = CampaignConfig()
        for section in sections:
            for f in dataclasses.fields(getattr(template, section)):
                name = f"{section}.{f.name}"
                default = _ros_default(
                    defaults.get(name, getattr(getattr(template, section), f.name))
                )
                node.declare_parameter(name, default, _descriptor(f, name in read_only, default))
                self.names.append(name)
        self._build({})  # a bad params file fails at start-up with the schema's reason
        node.add_on_set_parameters_callback(self._validate)

    def _build(self, changes: dict) -> CampaignConfig:
        data = {}
        for name in self.names:
            value = changes.get(name, self._node.get_parameter(name).value)
            section, key = name.split(".", 1)
            data.setdefault(section, {})[key] = _config_value(name, value)
        return config_from_dict(data, source=f"node {self._node.get_name()}")

    def _validate(self, parameters) -> SetParametersResult:
        changes = {p.name: p.value for p in parameters if p.name in self.names}
        if not changes:
            return SetParametersResult(successful=True)
        try:
            self._build(changes)
        except ConfigError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    @property
    def config(self) -> CampaignConfig:
        """The validated configuration of the current parameter values."""
        return self._build({})
