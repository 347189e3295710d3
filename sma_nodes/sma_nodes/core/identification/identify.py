"""The identification chain of one trial: OKID, robust ERA, CBSI."""

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike

from ..dynamics.layout import Layout
from ..support.errors import IdentificationError
from .cbsi import CBSI_METHODS, SecondOrderModel, cbsi
from .era import EraResult, EraSettings, robust_era
from .okid import check_io, okid

__all__ = ["IdentificationSettings", "TrialIdentification", "identify", "stiffness_by_cbsi"]


@dataclass(frozen=True)
class IdentificationSettings:
    """Observer order and ERA settings.

    Attributes
    ----------
    observer_order : int
        OKID observer order ``p``.
    era : EraSettings
    cbsi : str
        The CBSI variant, one of :data:`~sma_nodes.core.identification.cbsi.CBSI_METHODS`.
    """

    observer_order: int = 10
    era: EraSettings = field(default_factory=EraSettings)
    cbsi: str = "general"


@dataclass(frozen=True)
class TrialIdentification:
    """The identified structure of one trial and the ERA step behind it.

    Attributes
    ----------
    model : SecondOrderModel
    era : EraResult
    sensing : dict
        The CBSI keywords of the layout (``input_matrix``, ``output_dofs``,
        ``output_orders``): what every CBSI variant needs to read ``era``.
    """

    model: SecondOrderModel
    era: EraResult
    sensing: dict = field(default_factory=dict)

    @property
    def quality(self) -> str:
        return self.era.quality


def identify(
    u: ArrayLike,
    y: ArrayLike,
    dt: float,
    settings: IdentificationSettings = IdentificationSettings(),
    input_matrix: np.ndarray | None = None,
    layout: Layout | None = None,
) -> TrialIdentification:
    """Identify ``M``, ``D`` and ``K`` from one record.

    Parameters
    ----------
    u : ndarray, shape (L, r)
        The known excitation.
    y : ndarray, shape (L, q)
        Measured outputs: without ``layout`` the displacements, one per DOF; with
        it the layout's :attr:`~sma_nodes.core.dynamics.layout.Layout.identified_channels`.
    dt : float
        Sample time.
    settings : IdentificationSettings
    input_matrix : ndarray, shape (N, r), optional
        Actuator influence (identity by default; the layout's with ``layout``).
    layout : Layout, optional
        The sensors and actuators: the DOF and kind of every output, and the
        accelerometers' one-sample delay.

    Raises
    ------
    DataError
        On malformed records.
    IdentificationError
        On too few samples, a record that does not fit the layout, or a singular
        identified model.
    """
    u, y = check_io(u, y)
    if not dt > 0:
        raise IdentificationError(f"sample time must be positive, got {dt}")
    sensing: dict = {"input_matrix": input_matrix}
    delay = 0
    if layout is None:
        dofs = y.shape[1]
    else:
        dofs, delay = layout.dofs, layout.markov_delay
        expected = (len(layout.identified_channels), layout.inputs)
        if (y.shape[1], u.shape[1]) != expected:
            raise IdentificationError(
                f"the layout identifies {expected[0]} outputs from {expected[1]} inputs, "
                f"the record has {y.shape[1]} and {u.shape[1]}"
            )
        sensing = {
            "input_matrix": layout.input_matrix() if input_matrix is None else input_matrix,
            "output_dofs": layout.identified_dofs(),
            "output_orders": layout.identified_orders(),
        }
    era_settings = settings.era
    reachable = settings.observer_order * y.shape[1]
    if era_settings.validation_orders[1] > reachable:
        raise IdentificationError(
            f"observer order {settings.observer_order} with {y.shape[1]} outputs identifies models of order "
            f"<= {reachable}, below the validation order {era_settings.validation_orders[1]}"
        )
    markov = okid(u, y, settings.observer_order, era_settings.rows + era_settings.cols + delay)
    result = robust_era(markov, 2 * dofs, dt, era_settings, delay=delay)
    model = cbsi(result.modal, **sensing, method=settings.cbsi)
    return TrialIdentification(model=model, era=result, sensing=sensing)


def stiffness_by_cbsi(identification: TrialIdentification) -> dict:
    """The identified ``K`` diagonal under every CBSI variant (None where one fails)."""
    out = {}
    for name in CBSI_METHODS:
        try:
            model = cbsi(identification.era.modal, **identification.sensing, method=name)
            out[name] = model.K.diagonal().tolist()
        except IdentificationError:
            out[name] = None
    return out
