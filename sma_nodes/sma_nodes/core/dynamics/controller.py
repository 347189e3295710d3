"""The digital controller stepper: excitation plus ``u = u_c - F y``.

The controller sees only the noisy sensor sample and holds its command for
one period, like a real digital loop.
"""

import numpy as np

from ..support.errors import DataError, DesignError

__all__ = ["FEEDBACK_MODES", "feedback_outputs", "ExcitationGenerator", "ControllerStepper"]

#: Feedback modes and which sensor channels each feeds back.
FEEDBACK_MODES = ("open_loop", "full_state", "position")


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
    mode : str
        One of :data:`FEEDBACK_MODES`.
    gain : array_like, shape (r, q_fb) or None
        The output-feedback gain ``F``; ``q_fb`` is 2N for ``full_state`` and N
        for ``position``. Ignored (must be None or empty) in ``open_loop``.
    excitation : ExcitationGenerator
    dofs : int
    force_limit : float, optional
        Saturation of each command, in newtons (``inf``: none).
    outputs : int, optional
        Sensor channels of a layout other than today's ``[z; z']`` (2N by default);
        only ``open_loop`` runs on such a layout.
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
        self.selection = feedback_outputs(mode, dofs)
        if outputs is not None and outputs != self.selection.shape[1]:
            if mode != "open_loop":
                raise DesignError(
                    f"{mode} feeds back displacement and velocity on every mass; "
                    f"a layout of {outputs} other channels runs open_loop only"
                )
            self.selection = np.zeros((0, outputs))
        self.mode = mode
        r = excitation.inputs
        expected = (r, self.selection.shape[0])
        if mode == "open_loop":
            F = np.zeros(expected)
        else:
            F = np.asarray(gain, dtype=float)
            if F.shape != expected:
                raise DesignError(f"{mode} gain must have shape {expected}, got {F.shape}")
            if not np.all(np.isfinite(F)):
                raise DesignError("the gain has non-finite entries")
        if not force_limit > 0:
            raise DesignError(f"force limit must be positive, got {force_limit}")
        self.gain = F
        self.excitation = excitation
        self.force_limit = float(force_limit)
        self._loop_gain = F @ self.selection  # acts on the full sensor vector

    def command(self, measured: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Return ``(u_c, u)`` for the noisy sensor sample ``measured = [z; z']``.

        Raises
        ------
        DataError
            If the sample has the wrong length or a non-finite entry.
        """
        y = np.asarray(measured, dtype=float)
        if y.shape != (self._loop_gain.shape[1],):
            raise DataError(
                f"sensor sample must have {self._loop_gain.shape[1]} entries, got shape {y.shape}"
            )
        if not np.all(np.isfinite(y)):
            raise DataError(f"sensor sample has non-finite entries: {y.tolist()}")
        u_c = self.excitation.next()
        u = np.clip(u_c - self._loop_gain @ y, -self.force_limit, self.force_limit)
        return u_c, u
