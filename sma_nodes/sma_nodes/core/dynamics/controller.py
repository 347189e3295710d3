"""The digital controller stepper: excitation plus ``u = u_c - F y``.

The controller sees only the noisy sensor sample and holds its command for
one period, like a real digital loop.

An accelerometer's reading holds the force it answers (``Ca x + Da u``): feeding it
back is an algebraic loop. The graph realises it as the plant publishes ``y[k]``, before
``u[k]`` exists, so the reading is ``Ca x[k] + Da u[k-1]``, and the controller compensates
the feedthrough with an estimate ``Da_hat``:

``u[k] = (I + F Da_hat)^-1 (u_c[k] - F (y[k] - Da_hat u[k-1]))``.

That law is linear in ``[y[k]; u[k-1]]``: its gain on that vector, ``[F, -F Da_hat]``
(:func:`compensated_gain`), carries ``F`` and the estimate both, so a compensated gain
travels as one matrix through designs, parameters and messages.
"""

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike

from ..support.errors import DataError, DesignError

__all__ = [
    "FEEDBACK_MODES",
    "LAYOUT_LOOPS",
    "LOOPS",
    "feedback_outputs",
    "compensated_gain",
    "feeds_back_accelerometers",
    "FeedbackLaw",
    "ExcitationGenerator",
    "ControllerStepper",
]

#: Today's feedback modes (displacement and velocity on every mass) and which channels each feeds back.
FEEDBACK_MODES = ("open_loop", "full_state", "position")
#: Loops of any layout, named by what they feed back: every channel the layout has, or its
#: displacement channels only. On today's layout they are ``full_state`` and ``position``.
LAYOUT_LOOPS = ("every_channel", "displacement_channels")
#: Every loop a controller runs.
LOOPS = FEEDBACK_MODES + LAYOUT_LOOPS


def feedback_outputs(mode: str, dofs: int) -> np.ndarray:
    """Selection matrix from the sensor vector ``[z; z']`` to the fed-back outputs.

    ``full_state`` feeds back ``[z; z']``, ``position`` only ``z`` and
    ``open_loop`` nothing (a 0 x 2N matrix).
    """
    if mode not in FEEDBACK_MODES:
        raise DesignError(
            f"unknown feedback mode {mode!r}; expected one of {', '.join(FEEDBACK_MODES)}"
        )
    eye = np.eye(2 * dofs)
    return {"open_loop": eye[:0], "full_state": eye, "position": eye[:dofs]}[mode]


def compensated_gain(gain: np.ndarray, feedthrough: np.ndarray) -> np.ndarray:
    """The gain ``[F, -F Da_hat]`` on ``[y[k]; u[k-1]]`` of the feedthrough-compensated law.

    Parameters
    ----------
    gain : ndarray, shape (r, q)
        ``F`` on the layout's sensor vector.
    feedthrough : ndarray, shape (q, r)
        ``Da_hat``, the estimated feedthrough of the sensors.
    """
    return np.hstack([gain, -gain @ feedthrough])


def feeds_back_accelerometers(mode: str, gain: ArrayLike | None, channels: Sequence) -> bool:
    """Whether the loop's gain acts on an accelerometer of the ``(dof, kind)`` ``channels``.

    Only a layout loop does, where a column of ``F`` on an acceleration channel is nonzero:
    its controller needs the accelerometers' readings to answer a sample.
    """
    if mode not in LAYOUT_LOOPS or gain is None:
        return False
    columns = [i for i, (_, kind) in enumerate(channels) if kind == "acceleration"]
    return bool(np.any(np.asarray(gain, dtype=float)[:, columns]))


class FeedbackLaw:
    """The linear law of a loop: ``u[k]`` from ``u_c[k]``, the sensor sample and ``u[k-1]``.

    Parameters
    ----------
    mode : str
        One of :data:`LOOPS`.
    gain : array_like or None
        Today's modes: ``F`` on the channels the mode feeds back (``r x 2N`` or ``r x N``).
        A layout loop: ``F`` on the whole sensor vector (``r x q``), or the compensated gain
        ``[F, -F Da_hat]`` (``r x (q + r)``, :func:`compensated_gain`). Ignored (None or empty)
        in ``open_loop``.
    inputs, outputs : int
        Actuators ``r`` and sensor channels ``q``.

    Attributes
    ----------
    sensor_gain : ndarray, shape (r, q)
        ``G`` in ``u = S u_c - G y - H u[k-1]``.
    history_gain : ndarray, shape (r, r), or None
        ``H``; None without compensation (then ``S = I``).
    excitation_gain : ndarray, shape (r, r), or None
        ``S = (I + F Da_hat)^-1``; None without compensation.

    Raises
    ------
    DesignError
        One line: an unknown mode, a gain of the wrong shape or with non-finite entries, or a
        compensated law whose ``I + F Da_hat`` is singular.
    """

    def __init__(self, mode: str, gain: ArrayLike | None, inputs: int, outputs: int):
        if mode not in LOOPS:
            raise DesignError(f"unknown feedback mode {mode!r}; expected one of {', '.join(LOOPS)}")
        self.mode = mode
        self.history_gain = self.excitation_gain = None
        if mode == "open_loop":
            self.gain = np.zeros((inputs, 0))
            self.sensor_gain = np.zeros((inputs, outputs))
            return
        F = np.asarray(gain, dtype=float)
        if mode in FEEDBACK_MODES:
            selection = feedback_outputs(mode, outputs // 2)
            if outputs % 2 or F.shape != (inputs, selection.shape[0]):
                raise DesignError(
                    f"{mode} gain must have shape {(inputs, selection.shape[0])}, got {F.shape}"
                )
        elif F.shape not in ((inputs, outputs), (inputs, outputs + inputs)):
            raise DesignError(
                f"a {mode} gain must be {inputs} x {outputs} (actuators x channels), or "
                f"{inputs} x {outputs + inputs} compensated (with the last command), got "
                f"{' x '.join(map(str, F.shape))}"
            )
        if not np.all(np.isfinite(F)):
            raise DesignError("the gain has non-finite entries")
        self.gain = F
        if mode in FEEDBACK_MODES:
            self.sensor_gain = F @ selection  # acts on the full sensor vector
        elif F.shape[1] == outputs:
            self.sensor_gain = F
        else:
            algebraic = np.eye(inputs) - F[:, outputs:]  # I + F Da_hat
            if np.linalg.cond(algebraic) > 1e12:
                raise DesignError(
                    "I + F Da_hat is singular: the compensated loop has no solution u[k]"
                )
            solve = np.linalg.inv(algebraic)
            self.excitation_gain = solve
            self.sensor_gain = solve @ F[:, :outputs]
            self.history_gain = solve @ F[:, outputs:]

    def command(
        self, excitation: np.ndarray, measured: np.ndarray, previous: np.ndarray
    ) -> np.ndarray:
        """``u[k]`` before saturation, from ``u_c[k]``, ``y[k]`` and the last command ``u[k-1]``."""
        if self.history_gain is None:
            return excitation - self.sensor_gain @ measured
        return (
            self.excitation_gain @ excitation
            - self.sensor_gain @ measured
            - self.history_gain @ previous
        )

    def sensed_loop(
        self, A: np.ndarray, B: np.ndarray, C: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """The noise-free loop ``(A_cl, B_cl)`` of a sampled plant ``(A, B, C)`` from ``u_c``.

        Its state is the plant's: with compensation the plant must hold the last force as its
        last ``r`` states (:func:`~sma_nodes.core.dynamics.statespace.sampled_structure` with
        accelerometers), which without noise is the last command.
        """
        if self.history_gain is None:
            return A - B @ self.sensor_gain @ C, B
        r = B.shape[1]
        held = np.hstack([np.zeros((r, A.shape[0] - r)), self.history_gain])
        return A - B @ (self.sensor_gain @ C + held), B @ self.excitation_gain


class ExcitationGenerator:
    """White Gaussian excitation ``u_c`` of standard deviation ``std`` on every actuator."""

    def __init__(self, inputs: int, std: float, rng: np.random.Generator):
        self.inputs = inputs
        self.std = float(std)
        self._rng = rng

    def next(self) -> np.ndarray:
        return self.std * self._rng.standard_normal(self.inputs)

    def draw(self, samples: int) -> np.ndarray:
        """The next ``samples`` excitations, shape (L, r): what ``L`` calls of :meth:`next` return."""
        return self.std * self._rng.standard_normal((samples, self.inputs))


class ControllerStepper:
    """Computes one command per sensor sample.

    Parameters
    ----------
    mode, gain
        The loop and its gain, as :class:`FeedbackLaw` takes them.
    excitation : ExcitationGenerator
    dofs : int
    force_limit : float, optional
        Saturation of each command, in newtons (``inf``: none).
    outputs : int, optional
        Sensor channels of a layout other than today's ``[z; z']`` (2N by default);
        ``full_state`` and ``position`` run on today's layout only.
    """

    def __init__(
        self,
        mode: str,
        gain: np.ndarray | None,
        excitation: ExcitationGenerator,
        dofs: int,
        force_limit: float = np.inf,
        outputs: int | None = None,
    ):
        outputs = 2 * dofs if outputs is None else outputs
        if mode in ("full_state", "position") and outputs != 2 * dofs:
            raise DesignError(
                f"{mode} feeds back displacement and velocity on every mass; on a layout of "
                f"{outputs} other channels run open_loop or one of {', '.join(LAYOUT_LOOPS)}"
            )
        if not force_limit > 0:
            raise DesignError(f"force limit must be positive, got {force_limit}")
        self.law = FeedbackLaw(mode, gain, excitation.inputs, outputs)
        self.mode = mode
        self.gain = self.law.gain
        self.excitation = excitation
        self.force_limit = float(force_limit)
        self.previous = np.zeros(excitation.inputs)  # the last command, u[k-1]

    def command(self, measured: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Return ``(u_c, u)`` for the noisy sensor sample ``measured`` (the layout's channels).

        Raises
        ------
        DataError
            If the sample has the wrong length or a non-finite entry.
        """
        y = np.asarray(measured, dtype=float)
        channels = self.law.sensor_gain.shape[1]
        if y.shape != (channels,):
            raise DataError(f"sensor sample must have {channels} entries, got shape {y.shape}")
        if not np.all(np.isfinite(y)):
            raise DataError(f"sensor sample has non-finite entries: {y.tolist()}")
        u_c = self.excitation.next()
        u = np.clip(self.law.command(u_c, y, self.previous), -self.force_limit, self.force_limit)
        self.previous = u
        return u_c, u
