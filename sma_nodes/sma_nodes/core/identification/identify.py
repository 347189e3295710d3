"""The identification chain of one trial: OKID, robust ERA, CBSI."""

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike

from ..support.errors import IdentificationError
from .cbsi import CBSI_VARIANTS, SecondOrderModel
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
        The CBSI variant, a key of :data:`~sma_nodes.core.identification.cbsi.CBSI_VARIANTS`.
    """

    observer_order: int = 10
    era: EraSettings = field(default_factory=EraSettings)
    cbsi: str = "general"


@dataclass(frozen=True)
class TrialIdentification:
    """The identified structure of one trial and the ERA step behind it."""

    model: SecondOrderModel
    era: EraResult

    @property
    def quality(self) -> str:
        return self.era.quality


def identify(
    u: ArrayLike,
    y: ArrayLike,
    dt: float,
    settings: IdentificationSettings = IdentificationSettings(),
    input_matrix: np.ndarray | None = None,
) -> TrialIdentification:
    """Identify ``M``, ``D`` and ``K`` from one record.

    Parameters
    ----------
    u : ndarray, shape (L, r)
        The known excitation.
    y : ndarray, shape (L, N)
        Measured displacements, one per DOF.
    dt : float
        Sample time.
    settings : IdentificationSettings
    input_matrix : ndarray, shape (N, r), optional
        Actuator influence (identity by default).

    Raises
    ------
    DataError
        On malformed records.
    IdentificationError
        On too few samples or a singular identified model.
    """
    u, y = check_io(u, y)
    if not dt > 0:
        raise IdentificationError(f"sample time must be positive, got {dt}")
    dofs = y.shape[1]
    era_settings = settings.era
    reachable = settings.observer_order * y.shape[1]
    if era_settings.validation_orders[1] > reachable:
        raise IdentificationError(
            f"observer order {settings.observer_order} with {y.shape[1]} outputs identifies models of order "
            f"<= {reachable}, below the validation order {era_settings.validation_orders[1]}"
        )
    markov = okid(u, y, settings.observer_order, era_settings.rows + era_settings.cols)
    result = robust_era(markov, 2 * dofs, dt, era_settings)
    extract = CBSI_VARIANTS[settings.cbsi]
    return TrialIdentification(model=extract(result.modal, input_matrix=input_matrix), era=result)


def stiffness_by_cbsi(
    identification: TrialIdentification, input_matrix: np.ndarray | None = None
) -> dict:
    """The identified ``K`` diagonal under every CBSI variant (None where one fails)."""
    out = {}
    for name, extract in CBSI_VARIANTS.items():
        try:
            model = extract(identification.era.modal, input_matrix=input_matrix)
            out[name] = model.K.diagonal().tolist()
        except IdentificationError:
            out[name] = None
    return out
