"""The sampled plant stepper: what the plant simulator node wraps.

One call of :meth:`PlantStepper.measure` and one of :meth:`PlantStepper.step`
make one sample. Measurement and process noise come from two separate seeded
streams, so the offline run and the node graph draw the same numbers.
"""

import numpy as np
from numpy.typing import ArrayLike
from scipy.linalg import solve_discrete_lyapunov

from ..support.errors import DataError
from .statespace import DiscreteModel

__all__ = ["PlantStepper", "stationary_rms"]


def stationary_rms(A: np.ndarray, B: np.ndarray, C: np.ndarray, input_std: float) -> np.ndarray:
    """RMS of each output of ``x+ = A x + B u, y = C x`` driven by white ``u``.

    Parameters
    ----------
    A, B, C : ndarray
        A stable discrete loop.
    input_std : float
        Standard deviation of each (independent) input.

    Returns
    -------
    ndarray, shape (q,)
        ``sqrt(diag(C P C^T))`` with ``P = A P A^T + input_std^2 B B^T``.
    """
    if np.max(np.abs(np.linalg.eigvals(A))) >= 1.0:
        raise DataError("the loop is unstable: its stationary RMS does not exist")
    P = solve_discrete_lyapunov(A, input_std**2 * (B @ B.T))
    return np.sqrt(np.diag(C @ P @ C.T))


class PlantStepper:
    """Sampled structure with noisy sensors.

    Parameters
    ----------
    model : DiscreteModel
        The ZOH-sampled true structure with the layout's sensors
        (:func:`~sma_nodes.core.dynamics.statespace.sampled_structure`); today's layout
        reads ``[z; z']``.
    measurement_noise_std : array_like, shape (q,)
        Standard deviation of the white noise on each sensor channel.
    process_noise_std : array_like, shape (r,)
        Standard deviation of the white noise added to each applied force.
    measurement_rng, process_rng : numpy.random.Generator
        The two noise streams.
    """

    def __init__(
        self,
        model: DiscreteModel,
        measurement_noise_std: ArrayLike,
        process_noise_std: ArrayLike,
        measurement_rng: np.random.Generator,
        process_rng: np.random.Generator,
    ):
        self.model = model
        q, r = model.C.shape[0], model.B.shape[1]
        self.measurement_noise_std = np.broadcast_to(
            np.asarray(measurement_noise_std, float), (q,)
        ).copy()
        self.process_noise_std = np.broadcast_to(np.asarray(process_noise_std, float), (r,)).copy()
        self._measurement_rng = measurement_rng
        self._process_rng = process_rng
        self.state = np.zeros(model.A.shape[0])
        self.sample = 0

    @property
    def inputs(self) -> int:
        return self.model.B.shape[1]

    def measure(self) -> np.ndarray:
        """Noisy sensor sample ``y[k] = C x[k] + v[k]`` at the current sample."""
        noise = self.measurement_noise_std * self._measurement_rng.standard_normal(
            self.measurement_noise_std.size
        )
        return self.model.C @ self.state + noise

    def draw_noise(self, samples: int) -> tuple[np.ndarray, np.ndarray]:
        """The noise of the next ``samples`` samples, one draw per stream.

        Returns ``(measurement (L, q), process (L, r))``: the numbers ``L``
        calls of :meth:`measure` and :meth:`step` would draw.
        """
        q = self.measurement_noise_std.size
        measurement = self.measurement_noise_std * self._measurement_rng.standard_normal(
            (samples, q)
        )
        process = self.process_noise_std * self._process_rng.standard_normal((samples, self.inputs))
        return measurement, process

    def true_output(self) -> np.ndarray:
        """Noise-free sensor sample at the current sample."""
        return self.model.C @ self.state

    def step(self, force: np.ndarray) -> None:
        """Hold ``force`` (plus process noise) for one period and advance one sample.

        Raises
        ------
        DataError
            If ``force`` has the wrong length or a non-finite entry.
        """
        u = np.asarray(force, dtype=float)
        if u.shape != (self.inputs,):
            raise DataError(f"force must have {self.inputs} entries, got shape {u.shape}")
        if not np.all(np.isfinite(u)):
            raise DataError(f"force has non-finite entries: {u.tolist()}")
        applied = u + self.process_noise_std * self._process_rng.standard_normal(self.inputs)
        self.state = self.model.A @ self.state + self.model.B @ applied
        self.sample += 1
