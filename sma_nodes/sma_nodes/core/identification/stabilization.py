"""The data of an ERA stabilization diagram: modes per model order and Hankel singular values.

OKID, one Hankel SVD and ERA realizations at a range of orders, with each
mode marked stable or not against the neighbouring order. The figure of
:mod:`sma_nodes.report.figures` only plots the dict returned here.
"""

from collections.abc import Iterable

import numpy as np
from numpy.typing import ArrayLike

from ..dynamics.layout import Layout
from ..dynamics.statespace import modal_form
from ..support.errors import SmaError
from .era import RANK_TOLERANCE, era, hankel_svd, match_modes
from .identify import IdentificationSettings
from .okid import check_io, okid

__all__ = ["era_example_from_record"]


def _continuous(modal):
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.log(modal.eigenvalues.astype(complex)) / modal.dt


def era_example_from_record(
    u: ArrayLike,
    y: ArrayLike,
    dt: float,
    settings: IdentificationSettings = IdentificationSettings(),
    orders: Iterable[int] | None = None,
    true_frequencies_hz: Iterable[float] | None = None,
    layout: Layout | None = None,
) -> dict:
    """The data of a stabilization diagram for one input/output record.

    ``layout``, as in :func:`~sma_nodes.core.identification.identify.identify`: the
    structure's DOF and the Markov parameters the Hankel matrix leaves out (one with
    accelerometers, as in :func:`~sma_nodes.core.identification.era.era`); without it, one
    output per DOF and none left out.

    OKID with ``settings.observer_order``, one Hankel SVD of
    ``settings.era.rows x cols`` blocks, then ERA realizations at every order
    of ``orders`` (default ``2N .. min(40, p q)``, the highest order the
    observer can identify). A mode of order ``n`` is *stable* if
    :func:`~sma_nodes.core.identification.era.match_modes` (same kind, continuous eigenvalue
    within ``eigenvalue_tolerance``, input/output MAC and residue size) pairs
    it with a mode of the next order (the last order: the previous one).

    Returns
    -------
    dict, JSON-serializable::

        {"dt": float, "true_order": 2N,
         "singular_values": [...]                # Hankel singular values, descending
         "orders": {"6": [[re, im], ...], ...}   # continuous eigenvalues s, one per mode
                                                 # (real modes and the im >= 0 member of each pair)
         "matched": {"6": [bool, ...], ...}      # stable against the neighbouring order
         "skipped": {"31": "reason", ...}        # orders that could not be realized
         "true_frequencies_hz": [...] or None}   # reference lines, if known

    Raises
    ------
    DataError, IdentificationError
        If OKID or the Hankel SVD cannot be done on the record.
    """
    u, y = check_io(u, y)
    q, r = y.shape[1], u.shape[1]
    true_order = 2 * (q if layout is None else layout.dofs)
    delay = 0 if layout is None else layout.markov_delay
    era_settings = settings.era
    markov = okid(u, y, settings.observer_order, era_settings.rows + era_settings.cols + delay)
    s = hankel_svd(markov, era_settings.rows, era_settings.cols, delay)[1]
    if orders is None:
        orders = range(true_order, min(40, settings.observer_order * q, s.size) + 1)
    orders = sorted({int(n) for n in orders})
    skipped = {}
    valid = []
    for n in orders:
        if n > s.size or not s[n - 1] > RANK_TOLERANCE * s[0]:
            skipped[str(n)] = "Hankel rank below this order"
        else:
            valid.append(n)
    models = era(markov, valid, era_settings.rows, era_settings.cols, dt, delay)[0] if valid else {}
    modal = {}
    for n in valid:
        try:
            modal[n] = modal_form(models[n])
        except SmaError as exc:
            skipped[str(n)] = str(exc)
    realized = sorted(modal)
    out_orders, out_matched = {}, {}
    for k, n in enumerate(realized):
        m = modal[n]
        representatives = np.flatnonzero(m.eigenvalues.imag >= 0)
        neighbour = (
            realized[k + 1] if k + 1 < len(realized) else (realized[k - 1] if k > 0 else None)
        )
        stable = set()
        if neighbour is not None:
            stable = {i for i, _ in match_modes(m, modal[neighbour], era_settings)}
        s_cont = _continuous(m)[representatives]
        out_orders[str(n)] = [[float(z.real), float(z.imag)] for z in s_cont]
        out_matched[str(n)] = [bool(i in stable) for i in representatives]
    return {
        "dt": float(dt),
        "true_order": int(true_order),
        "inputs": int(r),
        "outputs": int(q),
        "singular_values": [float(v) for v in s],
        "orders": out_orders,
        "matched": out_matched,
        "skipped": skipped,
        "true_frequencies_hz": None
        if true_frequencies_hz is None
        else [float(f) for f in true_frequencies_hz],
    }
