"""A node's ROS parameters: its own, and those that mirror the campaign configuration's keys.

A node declares its own parameters (its topics, files, modes) with :func:`declare_own`, and
the config sections it needs as parameters named ``<section>.<key>`` (so one params YAML
serves the nodes and the offline campaign) with descriptors taken from the schema, and validates every change
through :func:`sma_nodes.core.experiment.config.config_from_dict`: a bad value is refused
with the schema's reason and the old value stays.
"""

import math
from collections.abc import Collection, Mapping
from typing import Any

from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    SetParametersResult,
)
from rclpy.exceptions import ParameterException

from sma_msgs_py import labels

from ..core.experiment.config import CampaignConfig, config_from_dict
from ..core.experiment.keys import ConfigKey, config_keys, nested_keys
from ..core.support.errors import ConfigError, SmaError, prefixed

__all__ = ["CHANNELS", "ConfigParameters", "declare_own", "ros_value", "config_value"]

_INT_LIMIT = 2**62
#: ROS has no null: an optional key with no value (``control.force_limit``: no limit) is this.
_ROS_NONE = 0.0


#: The config key whose value is a list of pairs, which ROS cannot hold: its parameter is the text
#: a trial announcement gives the channels (``1:acceleration,3:displacement``); null is 0.0 as
#: for every optional key (or empty text).
CHANNELS = "sensors.channels"


def ros_value(value, name: str = ""):
    """A config value as a ROS parameter value: null is 0.0, tuples are lists, and a value of
    ``name`` :data:`CHANNELS` is text (:func:`sma_msgs_py.labels.channels_text`)."""
    if name == CHANNELS and value is not None:
        return labels.channels_text(value)
    if value is None:
        return _ROS_NONE
    return list(value) if isinstance(value, tuple) else value


def config_value(key: ConfigKey, value):
    """A ROS parameter value of ``key`` back as the config value (:func:`ros_value` undone)."""
    if key.name == CHANNELS.split(".")[1] and isinstance(value, str):
        with prefixed(f"{CHANNELS}: ", ValueError, ConfigError):
            return [list(c) for c in labels.parse_channels(value, None)] or None
    if key.default is None and value == _ROS_NONE:
        return None
    if isinstance(value, (list, tuple)) or type(value).__name__ == "array":
        return list(value)
    return value


def declare_own(
    node,
    parameters: Mapping[str, tuple[Any, str]],
    read_only: bool | Collection[str] = False,
    dynamic_typing: Collection[str] = (),
) -> None:
    """Declares ``node``'s own parameters, each with its doc as the description.

    Parameters
    ----------
    node : rclpy.node.Node
    parameters : mapping
        ``{name: (default, doc)}``.
    read_only : bool or collection of str
        True: every one is read-only; or the names of the read-only ones.
    dynamic_typing : collection of str
        Names that take any type (numbers given as int or float).

    Raises
    ------
    SmaError
        If an override (params file, ``-p``) has the wrong type.
    """
    for name, (default, doc) in parameters.items():
        descriptor = ParameterDescriptor(
            description=doc,
            read_only=read_only if isinstance(read_only, bool) else name in read_only,
            dynamic_typing=name in dynamic_typing,
        )
        with prefixed(f"parameter {name}: ", ParameterException, SmaError):
            node.declare_parameter(name, default, descriptor)


def _descriptor(key: ConfigKey, default) -> ParameterDescriptor:
    descriptor = ParameterDescriptor(description=key.doc, read_only=key.read_only)
    number = key.number
    if number is None:
        # numbers or lists (mass, stiffness) and optional numbers take any type; the schema checks them
        descriptor.dynamic_typing = not isinstance(default, str)
    elif number.integer:
        descriptor.integer_range = [
            IntegerRange(
                from_value=-_INT_LIMIT if number.low is None else number.low,
                to_value=_INT_LIMIT if number.high is None else number.high,
                step=0,
            )
        ]
    else:
        descriptor.floating_point_range = [
            FloatingPointRange(
                from_value=-math.inf if number.low is None else float(number.low),
                to_value=math.inf if number.high is None else float(number.high),
                step=0.0,
            )
        ]
    return descriptor


class ConfigParameters:
    """Declares config sections as parameters of ``node`` and validates changes.

    Parameters
    ----------
    node : rclpy.node.Node
    sections : sequence of str
        Config sections to declare, e.g. ``("structure", "sensors")``, or single keys
        (``"sensors.channels"``).
    defaults : dict, optional
        Defaults that differ from the schema's, by parameter name.
    """

    def __init__(self, node, sections, defaults=None):
        self._node = node
        self._keys = {}  # parameter name -> ConfigKey
        defaults = defaults or {}
        template = CampaignConfig()
        for item in sections:
            section, _, only = item.partition(".")
            values = getattr(template, section)
            for key in config_keys(values):
                name = f"{section}.{key.name}"
                if only and key.name != only:
                    continue
                default = ros_value(defaults.get(name, getattr(values, key.name)), name)
                node.declare_parameter(name, default, _descriptor(key, default))
                self._keys[name] = key
        self.names = list(self._keys)
        self._build({})  # a bad params file fails at start-up with the schema's reason
        node.add_on_set_parameters_callback(self._validate)

    def _build(self, changes: dict) -> CampaignConfig:
        values = {
            name: config_value(key, changes.get(name, self._node.get_parameter(name).value))
            for name, key in self._keys.items()
        }
        return config_from_dict(nested_keys(values), source=f"node {self._node.get_name()}")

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
