"""The campaign configuration: its YAML schema, defaults and validation.

Every key is checked; an unknown key, a wrong type or a value out of range
raises :class:`ConfigError` naming the file, the key and the problem. The sections are
declared and checked with :mod:`.keys`.
"""

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..dynamics.controller import LOOPS
from ..dynamics.layout import Identifiability, Layout, identifiability
from ..identification.cbsi import CBSI_METHODS
from ..identification.era import ERA_METHODS
from ..identification.identify import IdentificationSettings
from ..identification.okid import minimum_samples
from ..support.errors import ConfigError, prefixed
from .keys import Number, check_section, checked_fields, choice, config_key, optional, read_yaml

__all__ = [
    "StructureConfig",
    "SensorConfig",
    "ActuatorConfig",
    "TrialConfig",
    "DamageConfig",
    "ControlConfig",
    "IdentificationConfig",
    "CampaignConfig",
    "load_config",
    "config_from_dict",
    "NOISE_REFERENCES",
]

#: ``open_loop_signal`` (default): each sensor's noise std is the fraction
#: times that channel's RMS in the healthy open loop, in every loop: a fixed
#: sensor noise floor, as a real sensor has. ``loop_signal``: the fraction
#: times the RMS in the loop being run, so the noise grows with the larger
#: closed-loop motion.
NOISE_REFERENCES = ("open_loop_signal", "loop_signal")


def _positive_or_list(value):
    items = value if isinstance(value, list) else [value]
    for item in items:
        Number(0, low_open=True)(item)
    return value


def _cases(value):
    if not isinstance(value, list) or not value:
        raise ValueError(f"expected a non-empty list of cases, got {value!r}")
    for item in value:
        choice(LOOPS)(item)
    if len(set(value)) != len(value):
        raise ValueError(f"cases repeat: {value}")
    return tuple(value)


def _flag(value):
    if not isinstance(value, bool):
        raise ValueError(f"expected true or false, got {value!r}")
    return value


def _orders(value):
    if not isinstance(value, list) or len(value) != 2:
        raise ValueError(f"expected two model orders [low, high], got {value!r}")
    for item in value:
        Number(1, integer=True)(item)
    if value[0] >= value[1]:
        raise ValueError(f"orders must increase, got {value}")
    return tuple(value)


def _pairs(value):
    """``sensors.channels``: [dof, kind] pairs; the DOFs and kinds are checked with the layout."""
    if not isinstance(value, list) or not all(
        isinstance(item, (list, tuple)) and len(item) == 2 for item in value
    ):
        raise ValueError(f"expected a list of [dof, kind] pairs, got {value!r}")
    return tuple(tuple(item) for item in value)


def _dof_list(value):
    if not isinstance(value, list):
        raise ValueError(f"expected a list of DOFs, got {value!r}")
    return tuple(value)


def _layout_key(check: Callable, doc: str) -> Any:
    """A key of the sensor and actuator layout: null by default (today's layout), checked by
    ``check`` otherwise, and fixed while a node runs."""
    return config_key(None, optional(check), doc, read_only=True)


@dataclass(frozen=True)
class StructureConfig:
    dofs: int = config_key(3, Number(1, integer=True), "number of masses", read_only=True)
    mass: float = config_key(1.0, _positive_or_list, "mass of each DOF in kg (a number or a list)")
    stiffness: float = config_key(
        10.0, _positive_or_list, "nominal spring constants in N/m (a number or a list)"
    )
    damping_alpha: float = config_key(0.0, Number(0), "D = alpha M + beta K")
    damping_beta: float = config_key(0.05, Number(0), "D = alpha M + beta K")
    stiffness_std: float = config_key(
        0.1, Number(0), "per-trial normal scatter of every spring in N/m"
    )
    scatter: str = config_key(
        "per_trial",
        choice(("per_trial", "fixed")),
        "per_trial draws, fixed uses the nominal structure",
    )


@dataclass(frozen=True)
class SensorConfig:
    rate_hz: float = config_key(5.0, Number(0, low_open=True), "sample rate of the digital loop")
    process_noise: float = config_key(
        0.005, Number(0), "force noise std as a fraction of the excitation RMS"
    )
    measurement_noise: float = config_key(
        0.005, Number(0), "sensor noise std as a fraction of the signal RMS"
    )
    noise_reference: str = config_key(
        "open_loop_signal",
        choice(NOISE_REFERENCES),
        "which signal RMS the noise fractions refer to",
    )
    channels: tuple = _layout_key(
        _pairs,
        "[dof, kind] of each sensor channel, kind displacement, velocity or acceleration "
        "(null: displacement and velocity on every mass)",
    )


@dataclass(frozen=True)
class ActuatorConfig:
    dofs: tuple = _layout_key(_dof_list, "the DOFs that carry an actuator (null: every mass)")


@dataclass(frozen=True)
class TrialConfig:
    samples: int = config_key(10000, Number(1, integer=True), "samples per trial")
    trials: int = config_key(20, Number(2, integer=True), "trials per population")
    seed: int = config_key(2004, Number(0, integer=True), "root seed of every random stream")
    excitation_std: float = config_key(
        1.0, Number(0, low_open=True), "std of the white excitation u_c in N"
    )


@dataclass(frozen=True)
class DamageConfig:
    spring: int = config_key(
        3, Number(1, integer=True), "damaged spring, 1-based (spring 1 is grounded)"
    )
    fraction: float = config_key(0.01, Number(0, 1, high_open=True), "fractional stiffness loss")


@dataclass(frozen=True)
class ControlConfig:
    target_stiffness_fraction: float = config_key(
        0.05, Number(0, 1, low_open=True), "gamma in Kbar = gamma K"
    )
    cases: tuple = config_key(
        ("open_loop", "full_state", "position"), _cases, "feedback cases to run"
    )
    target_mass_factor: float = config_key(
        1.0,
        Number(0, low_open=True),
        "M-bar = factor M on the block of accelerometers at actuators (every_channel; 1 elsewhere)",
    )
    nearest_target: bool = config_key(
        False,
        _flag,
        "design the nearest reachable target where the layout cannot reach it (else refuse)",
    )
    force_limit: float = config_key(
        None, optional(Number(0, low_open=True)), "actuator saturation in N (null: none)"
    )


#: The core's identification defaults, the identification section's too (one home).
_CORE = IdentificationSettings()


@dataclass(frozen=True)
class IdentificationConfig:
    """The identification's keys; their defaults are the core's :class:`IdentificationSettings`."""

    observer_order: int = config_key(
        _CORE.observer_order, Number(1, integer=True), "OKID observer order p"
    )
    hankel_rows: int = config_key(_CORE.era.rows, Number(1, integer=True), "ERA block rows")
    hankel_cols: int = config_key(_CORE.era.cols, Number(1, integer=True), "ERA block columns")
    validation_orders: tuple = config_key(
        _CORE.era.validation_orders, _orders, "the two higher ERA orders compared"
    )
    era_method: str = config_key(
        _CORE.era.method,
        choice(ERA_METHODS),
        "minimal (validated) or extracted (paper's literal step)",
    )
    eigenvalue_tolerance: float = config_key(
        _CORE.era.eigenvalue_tolerance,
        Number(0, low_open=True),
        "mode matching: relative eigenvalue distance",
    )
    mac_threshold: float = config_key(
        _CORE.era.mac_threshold, Number(0, 1), "mode matching: smallest input/output MAC"
    )
    residue_tolerance: float = config_key(
        _CORE.era.residue_tolerance,
        Number(0, low_open=True),
        "mode matching: relative residue size",
    )
    cbsi: str = config_key(
        _CORE.cbsi,
        choice(CBSI_METHODS),
        "general (any damping) or normal_mode (proportional damping)",
    )


@dataclass(frozen=True)
class CampaignConfig:
    structure: StructureConfig = field(default_factory=StructureConfig)
    sensors: SensorConfig = field(default_factory=SensorConfig)
    actuators: ActuatorConfig = field(default_factory=ActuatorConfig)
    trial: TrialConfig = field(default_factory=TrialConfig)
    damage: DamageConfig = field(default_factory=DamageConfig)
    control: ControlConfig = field(default_factory=ControlConfig)
    identification: IdentificationConfig = field(default_factory=IdentificationConfig)

    @property
    def dt(self) -> float:
        return 1.0 / self.sensors.rate_hz

    @property
    def layout(self) -> Layout:
        """The sensor and actuator layout of ``sensors.channels`` and ``actuators.dofs``."""
        return Layout.from_config(self.structure.dofs, self.sensors.channels, self.actuators.dofs)

    @property
    def identifiability(self) -> Identifiability:
        """What the layout lets this identification find (:func:`~sma_nodes.core.dynamics.layout.identifiability`)."""
        i = self.identification
        return identifiability(self.layout, i.observer_order, i.validation_orders[1])

    def to_dict(self) -> dict:
        """Plain dict (lists, not tuples) for JSON and YAML."""
        return {
            section.name: {
                k: _plain(v) for k, v in dataclasses.asdict(getattr(self, section.name)).items()
            }
            for section in dataclasses.fields(self)
        }

    def replace(self, **sections: dict) -> "CampaignConfig":
        """A copy with some keys changed: ``replace(trial={"samples": 2000})``."""
        data = self.to_dict()
        for name, values in sections.items():
            data[name].update(values)
        return config_from_dict(data)


def _plain(value):
    """A config value with its tuples (nested ones too) as lists."""
    return [_plain(item) for item in value] if isinstance(value, tuple) else value


def config_from_dict(data: dict | None, source: str = "config") -> CampaignConfig:
    """Validate a parsed configuration; ``source`` prefixes every error message."""
    data = {} if data is None else data
    sections = checked_fields(CampaignConfig, data, source, f"{source}: ", "section")
    config = CampaignConfig(
        **{
            name: check_section(sections[name].default_factory, data.get(name), source, name)
            for name in sections
        }
    )
    _check_consistency(config, source)
    return config


def _check_consistency(config: CampaignConfig, source: str) -> None:
    dofs = config.structure.dofs
    for key in ("mass", "stiffness"):
        value = getattr(config.structure, key)
        if isinstance(value, list) and len(value) != dofs:
            raise ConfigError(
                f"{source}: structure.{key}: expected {dofs} values (one per DOF), got {len(value)}"
            )
    if config.damage.spring > dofs:
        raise ConfigError(
            f"{source}: damage.spring: must be in 1..{dofs}, got {config.damage.spring}"
        )
    with prefixed(f"{source}: "):
        layout = config.layout
    outputs = len(layout.identified_channels)
    ident = config.identification
    if ident.validation_orders[0] <= 2 * dofs:
        raise ConfigError(
            f"{source}: identification.validation_orders: must exceed the minimal order {2 * dofs}"
        )
    verdict = config.identifiability
    if verdict.level == "nothing":
        raise ConfigError(
            f"{source}: identification.validation_orders: {verdict.reason}: "
            "the layout identifies nothing"
        )
    needed = minimum_samples(ident.observer_order, layout.inputs, outputs)
    if config.trial.samples < needed:
        raise ConfigError(
            f"{source}: trial.samples: {config.trial.samples} is too few for observer order "
            f"{ident.observer_order} (needs >= {needed})"
        )


def load_config(path: str | Path) -> CampaignConfig:
    """Read and validate a campaign YAML file.

    Raises
    ------
    ConfigError
        If the file is missing, is not YAML, or fails validation.
    """
    return config_from_dict(read_yaml(path), source=str(path))
