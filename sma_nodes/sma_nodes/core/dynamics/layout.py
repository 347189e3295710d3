"""The rig's sensor and actuator layout, and what it lets the identification find.

The paper's outputs are ``y = Hd z + Hv z' + Ha z''`` (its Eq. 2). A layout
names, for each sensor channel, the DOF it reads and the kind of sensor
(:data:`KINDS`), and the DOFs that carry an actuator: from these follow the
output influence matrices ``Hd``, ``Hv``, ``Ha`` and the input influence ``B``.
DOFs are numbered from 1, as the masses are in the paper.

An accelerometer is read just before the zero-order hold's update, the one
instant the node graph can realise (the plant publishes ``y[k]`` before the
controller has sent ``u[k]``): it measures ``Ca x[k] + Da u[k-1]``, with the
force held over the past period (process noise included).

Today's layout, the default, is a displacement and a velocity sensor on every
mass (in that order: ``y = [z; z']``) and an actuator on every mass.
"""

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from sma_msgs_py.labels import SENSOR_KINDS, every_mass_actuators, every_mass_channels

from ..support.errors import ConfigError
from .structure import Structure

__all__ = [
    "KINDS",
    "IDENTIFIABILITY",
    "Layout",
    "Identifiability",
    "identifiability",
    "output_equation",
]

#: Sensor kinds; the index of each is the order of the derivative it reads.
KINDS = SENSOR_KINDS

#: What a layout lets the identification find, from most to least.
IDENTIFIABILITY = ("full", "modal", "nothing")


def _dof(value, dofs: int, key: str, item) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or not 1 <= value <= dofs:
        raise ConfigError(f"{key}: DOF {value!r} is out of range 1..{dofs} in {item!r}")
    return value


@dataclass(frozen=True)
class Layout:
    """Sensor channels and actuators of a rig with ``dofs`` masses.

    Attributes
    ----------
    dofs : int
        Number of masses ``N``.
    channels : tuple of (int, str)
        ``(dof, kind)`` of each sensor channel, in the order of the sensor vector.
    actuators : tuple of int
        The DOFs that carry an actuator, in the order of the input vector.

    Raises
    ------
    ConfigError
        Naming the key (``sensors.channels`` or ``actuators.dofs``) and the
        value: a DOF out of range, an unknown kind, a channel twice, an
        actuator twice, no channel or no actuator.
    """

    dofs: int
    channels: tuple
    actuators: tuple

    def __post_init__(self):
        if not self.channels:
            raise ConfigError("sensors.channels: no sensor channel: a layout needs at least one")
        for item in self.channels:
            if not isinstance(item, (tuple, list)) or len(item) != 2:
                raise ConfigError(
                    f"sensors.channels: expected [dof, kind] pairs, got {list(self.channels)!r}"
                )
            _dof(item[0], self.dofs, "sensors.channels", list(item))
            if item[1] not in KINDS:
                raise ConfigError(
                    f"sensors.channels: unknown kind {item[1]!r} in {list(item)!r}; "
                    f"expected one of {', '.join(KINDS)}"
                )
        if len(set(map(tuple, self.channels))) != len(self.channels):
            twice = next(c for c in self.channels if list(self.channels).count(c) > 1)
            raise ConfigError(f"sensors.channels: channel {list(twice)!r} appears twice")
        if not self.actuators:
            raise ConfigError("actuators.dofs: no actuator: a layout needs at least one")
        for dof in self.actuators:
            _dof(dof, self.dofs, "actuators.dofs", list(self.actuators))
        if len(set(self.actuators)) != len(self.actuators):
            raise ConfigError(
                f"actuators.dofs: an actuator appears twice in {list(self.actuators)!r}"
            )
        object.__setattr__(self, "channels", tuple((int(d), str(k)) for d, k in self.channels))
        object.__setattr__(self, "actuators", tuple(int(d) for d in self.actuators))

    @classmethod
    def every_mass(cls, dofs: int) -> "Layout":
        """Today's layout: displacement then velocity on every mass, an actuator on every mass."""
        return cls(dofs, every_mass_channels(dofs), every_mass_actuators(dofs))

    @classmethod
    def from_config(
        cls, dofs: int, channels: Sequence | None, actuators: Sequence | None
    ) -> "Layout":
        """The layout of the config keys ``sensors.channels`` and ``actuators.dofs`` (None: today's)."""
        default = cls.every_mass(dofs)
        return cls(
            dofs,
            default.channels if channels is None else tuple(map(tuple, channels)),
            default.actuators if actuators is None else tuple(actuators),
        )

    @property
    def is_every_mass(self) -> bool:
        """Whether this is today's layout (:meth:`every_mass`)."""
        return self == Layout.every_mass(self.dofs)

    @property
    def outputs(self) -> int:
        """Number of sensor channels ``q``."""
        return len(self.channels)

    @property
    def inputs(self) -> int:
        """Number of actuators ``r``."""
        return len(self.actuators)

    @property
    def has_acceleration(self) -> bool:
        return any(kind == "acceleration" for _, kind in self.channels)

    def influence(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The output influence matrices ``(Hd, Hv, Ha)`` of Eq. 2, each of shape (q, N)."""
        H = np.zeros((len(KINDS), self.outputs, self.dofs))
        for row, (dof, kind) in enumerate(self.channels):
            H[KINDS.index(kind), row, dof - 1] = 1.0
        return H[0], H[1], H[2]

    def input_matrix(self) -> np.ndarray:
        """The input influence ``B``, shape (N, r): column ``j`` is the unit force on ``actuators[j]``."""
        return np.eye(self.dofs)[:, [d - 1 for d in self.actuators]]

    @property
    def identified_channels(self) -> tuple:
        """Indices of the channels the identification uses: every one, except a velocity or an
        acceleration channel on a DOF that also has a displacement channel.

        Such a channel adds no DOF to the mode shapes, only its own noise; the identifier has
        used the displacements alone in today's layout since the start. And in a loop that
        feeds an accelerometer back, the accelerometer (read before the hold update) sees
        another structure than the displacements do
        (:func:`~sma_nodes.core.control.layout_loops.sensed_structure`): the displacements
        see the one the design assigns.
        """
        displaced = {d for d, kind in self.channels if kind == "displacement"}
        return tuple(
            i
            for i, (d, kind) in enumerate(self.channels)
            if kind == "displacement" or d not in displaced
        )

    def identified_orders(self) -> np.ndarray:
        """The derivative order (0, 1, 2) of each identified channel."""
        return np.array([KINDS.index(self.channels[i][1]) for i in self.identified_channels])

    def identified_dofs(self) -> np.ndarray:
        """Which DOF each identified channel reads, as a (q_id, N) 0/1 matrix."""
        rows = np.zeros((len(self.identified_channels), self.dofs))
        for row, i in enumerate(self.identified_channels):
            rows[row, self.channels[i][0] - 1] = 1.0
        return rows

    @property
    def markov_delay(self) -> int:
        """Samples by which the identified outputs lag the input: 1 with accelerometers.

        A before-the-update accelerometer's first Markov parameter ``Ca B + Da`` belongs to
        none of the structure's modes (the held force appears as r poles at z = 0), so the
        realization starts at the second one.
        """
        return int(any(self.channels[i][1] == "acceleration" for i in self.identified_channels))

    def describe(self) -> str:
        """One line: the channels and the actuators."""
        names = {"displacement": "z", "velocity": "z'", "acceleration": "z''"}
        sensed = ", ".join(f"{names[kind]}{dof}" for dof, kind in self.channels)
        return f"sensors {sensed}; actuators at DOF {', '.join(map(str, self.actuators))}"


@dataclass(frozen=True)
class Identifiability:
    """What a layout lets the identification find, and why.

    Attributes
    ----------
    level : str
        One of :data:`IDENTIFIABILITY`: ``full`` (M, D and K in full),
        ``modal`` (only modal data: eigenvalues and the shapes at the sensed DOFs)
        or ``nothing``.
    reason : str
    """

    level: str
    reason: str

    def statement(self) -> str:
        """One line for a campaign's output: what can be identified, and why."""
        what = {
            "full": "M, D and K in full",
            "modal": "only modal data (frequencies, damping, shapes at the sensed DOFs)",
            "nothing": "nothing",
        }[self.level]
        return f"identifiable: {what}: {self.reason}"


def identifiability(layout: Layout, observer_order: int, validation_order: int) -> Identifiability:
    """What the identification chain (OKID, ERA, CBSI) can find from ``layout``.

    Parameters
    ----------
    layout : Layout
    observer_order : int
        OKID's observer order ``p``: with ``q`` identified channels OKID realises models of
        order up to ``p q``.
    validation_order : int
        The highest order the ERA validation realises.

    Returns
    -------
    Identifiability
        ``nothing`` if OKID cannot reach the validation order; ``modal`` if a DOF carries
        no sensor (no row of the mode shapes there, so no physical coordinates); else
        ``full``: every DOF sensed, so the shapes are known, and the actuators are
        collocated with sensors (``B`` known), which with ``r < N`` the symmetry of
        ``M``, ``D`` and ``K`` completes.
    """
    q = len(layout.identified_channels)
    if validation_order > observer_order * q:
        return Identifiability(
            "nothing",
            f"{validation_order} exceeds the highest order observer order {observer_order} "
            f"can identify with {q} outputs ({observer_order * q})",
        )
    sensed = sorted({d for d, _ in layout.channels})
    missing = sorted(set(range(1, layout.dofs + 1)) - set(sensed))
    if missing:
        return Identifiability(
            "modal",
            f"DOF {', '.join(map(str, missing))} carr{'ies' if len(missing) == 1 else 'y'} no "
            f"sensor: the mode shapes are known at DOF {', '.join(map(str, sensed))} only",
        )
    reason = f"every DOF of {layout.dofs} is sensed"
    if layout.inputs < layout.dofs:
        reason += (
            f"; {layout.inputs} actuator(s) for {layout.dofs} DOF (at DOF "
            f"{', '.join(map(str, layout.actuators))}, collocated with sensors): "
            "the symmetry of M and K closes the solve"
        )
    else:
        reason += "; an actuator on every DOF"
    if layout.markov_delay:
        reason += (
            "; accelerometers read before the hold update (Hankel from the 2nd Markov parameter)"
        )
    return Identifiability("full", reason)


def output_equation(structure: Structure, layout: Layout) -> tuple[np.ndarray, np.ndarray]:
    """Continuous ``y = C x + D u`` of the layout's sensors, state ``x = [z; z']``.

    With ``z'' = M^-1 (B u - K z - D z')``: ``C = [Hd - Ha M^-1 K, Hv - Ha M^-1 D]``
    and ``D = Ha M^-1 B`` (the paper's Eq. 12 in physical coordinates).

    Returns
    -------
    C : ndarray, shape (q, 2N)
    D : ndarray, shape (q, r)
    """
    Hd, Hv, Ha = layout.influence()
    Minv = np.linalg.inv(structure.M)
    C = np.hstack([Hd - Ha @ Minv @ structure.K, Hv - Ha @ Minv @ structure.D])
    return C, Ha @ Minv @ structure.B
