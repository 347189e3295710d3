"""Hit/miss probability of detection (POD) as MIL-HDBK-1823A computes it.

A POD curve ``POD(a) = F(b0 + b1 t(a))`` is fitted to hit/miss outcomes by
maximum likelihood (a binomial GLM of statsmodels), ``F`` the inverse of a
logit, probit or cloglog link and ``t`` the size on a linear or a log scale;
the link and the scale are chosen by the smallest deviance. Then

* ``a50`` and ``a90`` are where the curve crosses 0.5 and 0.9;
* ``a90/95`` is the likelihood-ratio bound: the largest ``a90`` whose profile
  deviance is within ``chi2(1, 0.95) = 3.841`` of the minimum, with the
  Wald (delta-method) bound ``a90 + z(0.95) se(a90)`` beside it;
* where no bound exists (separated hits and misses, a bound that does not
  close below the size limit, an ``a90`` beyond the sizes tested) the fit
  says why in one line instead of giving a number.

Also here: false calls with their Clopper-Pearson upper bounds, and the POD a
pooled t test has in theory (a noncentral-t tail), which places the sizes of
``fractions: auto`` and checks the fitted curves. Pure numpy/scipy/statsmodels.
"""

import math
import warnings
from dataclasses import asdict, dataclass, field, replace

import numpy as np
import statsmodels.api as sm
from numpy.typing import ArrayLike
from scipy import optimize
from scipy import stats as _stats
from statsmodels.stats.proportion import proportion_confint
from statsmodels.tools.sm_exceptions import PerfectSeparationWarning

__all__ = [
    "LINKS",
    "SCALES",
    "LR_CRITERION",
    "HANDBOOK_TARGETS",
    "HitMissFit",
    "fit_hit_miss",
    "lr_band",
    "false_calls",
    "t_test_pod",
    "t_test_effect",
]

LINKS = ("logit", "probit", "cloglog")
SCALES = ("linear", "log")
#: chi-squared(1) at 0.95: the handbook's likelihood-ratio criterion.
LR_CRITERION = float(_stats.chi2.ppf(0.95, 1))
#: Targets the handbook asks for in a hit/miss study.
HANDBOOK_TARGETS = 60
#: Unflawed chances the handbook asks for per flawed one.
UNFLAWED_PER_FLAWED = 3
_Z95 = float(_stats.norm.ppf(0.95))

_LINK_CLASSES = {
    "logit": sm.families.links.Logit,
    "probit": sm.families.links.Probit,
    "cloglog": sm.families.links.CLogLog,
}


def _family(link: str):
    return sm.families.Binomial(link=_LINK_CLASSES[link]())


def _transform(sizes: ArrayLike, scale: str) -> np.ndarray:
    sizes = np.asarray(sizes, float)
    return np.log(sizes) if scale == "log" else sizes


def _untransform(t: float, scale: str) -> float:
    """The size of ``t``: ``inf`` where a log-scale value overflows (a degenerate fit's)."""
    if scale != "log":
        return float(t)
    return math.exp(t) if t < _LARGEST_EXPONENT else math.inf


#: ``math.exp`` overflows a float above this.
_LARGEST_EXPONENT = math.log(np.finfo(float).max)


def _finite(value: float) -> float | None:
    return value if math.isfinite(value) else None


@dataclass(frozen=True)
class HitMissFit:
    """A hit/miss POD fit; sizes in the caller's units (``None`` where a value does not exist).

    ``exists`` says whether ``a90_95`` is a valid bound; if not, ``why`` says
    why in one line. ``warnings`` are conditions that leave the bound valid
    but weaker than the handbook asks (fewer than 60 targets).
    """

    link: str
    scale: str
    n: int
    hits: int
    a50: float | None = None
    a90: float | None = None
    a90_95: float | None = None
    a90_95_wald: float | None = None
    deviance: float | None = None
    exists: bool = False
    why: str = ""
    warnings: list[str] = field(default_factory=list)
    #: ``(b0, b1)`` of ``link(POD) = b0 + b1 t(a)``
    params: tuple[float, float] | None = None

    def pod(self, sizes: ArrayLike) -> np.ndarray:
        """The fitted POD at ``sizes`` (NaN where there is no fit; 0 at size 0 on a log scale)."""
        sizes = np.asarray(sizes, float)
        if self.params is None:
            return np.full(sizes.shape, np.nan)
        with np.errstate(divide="ignore"):
            t = _transform(sizes, self.scale)
        lp = self.params[0] + self.params[1] * t
        return _family(self.link).link.inverse(lp)

    def to_dict(self) -> dict:
        out = asdict(self)
        out["params"] = None if self.params is None else [float(v) for v in self.params]
        return out


def _fit(t, hits, link):
    with warnings.catch_warnings():
        warnings.simplefilter("error", PerfectSeparationWarning)
        # the inverse link's exp overflows to 0 or 1 far out on a steep curve: harmless to the
        # fit, whose deviance decides, but not a message for a user's terminal
        warnings.simplefilter("ignore", RuntimeWarning)
        return sm.GLM(hits, sm.add_constant(t, has_constant="add"), family=_family(link)).fit()


def _profile_deviance(t, hits, link, t_p, q_p) -> float:
    """Deviance of the best fit through ``(t_p, q_p)``: ``link(POD) = q_p + b1 (t - t_p)``."""
    model = sm.GLM(hits, (t - t_p)[:, None], family=_family(link), offset=np.full(t.shape, q_p))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return float(model.fit().deviance)


def _lr_bound(
    t: np.ndarray,
    hits: np.ndarray,
    link: str,
    q_p: float,
    t_p: float,
    deviance: float,
    limit: float,
    criterion: float,
) -> float | None:
    """The largest ``t(a_p)`` whose profile deviance is within ``criterion``; None if not below ``limit``.

    ``q_p`` is the link of the probability ``p``, ``t_p`` the fitted ``t(a_p)``.
    """

    def excess(t_bound):
        return _profile_deviance(t, hits, link, t_bound, q_p) - deviance - criterion

    # the profile through the fitted point must reproduce the fit; near separation its GLM may
    # not converge, and then no bound is bracketed
    if excess(limit) <= 0 or not excess(t_p) < 0:
        return None
    return float(optimize.brentq(excess, t_p, limit, xtol=1e-10, rtol=1e-12))


def _separation(sizes, hits) -> str:
    """Why no maximum-likelihood curve exists (hits and misses separated), or ``""``."""
    if hits.all():
        return f"every one of the {hits.size} targets was hit: no POD curve can be fitted"
    if not hits.any():
        return f"none of the {hits.size} targets was hit: no POD curve can be fitted"
    largest_miss, smallest_hit = sizes[~hits].max(), sizes[hits].min()
    if largest_miss <= smallest_hit:
        return (
            f"hits and misses do not overlap (largest miss {largest_miss:.6g}, smallest hit "
            f"{smallest_hit:.6g}): the curve is a step, so a90/95 does not exist; test more "
            "sizes between them"
        )
    return ""


def fit_hit_miss(
    sizes: ArrayLike,
    hits: ArrayLike,
    link: str = "auto",
    scale: str = "auto",
    limit: float | None = None,
    criterion: float = LR_CRITERION,
    bounds: bool = True,
) -> HitMissFit:
    """Fit a hit/miss POD curve and its a50, a90 and a90/95 (MIL-HDBK-1823A).

    Parameters
    ----------
    sizes : array_like
        Flaw size of every target (> 0; unflawed targets are false-call chances,
        see :func:`false_calls`).
    hits : array_like of bool
        Whether each target was found.
    link : {"logit", "probit", "cloglog", "auto"}
    scale : {"linear", "log", "auto"}
        ``auto``: every candidate is fitted and the smallest deviance wins.
    limit : float, optional
        Largest size a bound may take (default ten times the largest size);
        an LR bound still open there does not exist.
    criterion : float
        Profile-deviance criterion of the LR bound (the handbook's 3.841).
    bounds : bool
        Compute the LR bound (False: a50, a90 and the Wald bound only, for resampling).

    Returns
    -------
    HitMissFit
    """
    sizes = np.asarray(sizes, float)
    hits = np.asarray(hits, bool)
    if sizes.shape != hits.shape or sizes.ndim != 1:
        raise ValueError(
            f"sizes and hits must be two 1-d arrays of one length, got {sizes.shape} and {hits.shape}"
        )
    if np.any(sizes <= 0):
        raise ValueError("hit/miss sizes must be > 0 (unflawed targets are false-call chances)")
    links = LINKS if link == "auto" else (link,)
    scales = SCALES if scale == "auto" else (scale,)
    n, n_hits = int(sizes.size), int(hits.sum())
    notes: list[str] = []
    if sizes.size < HANDBOOK_TARGETS:
        notes.append(
            f"{sizes.size} targets, fewer than the handbook's {HANDBOOK_TARGETS}: the bound is weak"
        )
    why = _separation(sizes, hits) if sizes.size else "no targets"
    if why:
        return HitMissFit(links[0], scales[0], n, n_hits, why=why, warnings=notes)
    fits = []
    for s in scales:
        for k in links:
            try:
                fits.append((_fit(_transform(sizes, s), hits, k), s, k))
            except (PerfectSeparationWarning, np.linalg.LinAlgError, ValueError):
                continue
    if not fits:
        return HitMissFit(links[0], scales[0], n, n_hits, why="no GLM converged", warnings=notes)
    result, s, k = min(fits, key=lambda f: f[0].deviance)
    b0, b1 = (float(v) for v in result.params)
    fit = HitMissFit(
        k, s, n, n_hits, deviance=float(result.deviance), params=(b0, b1), warnings=notes
    )
    if not b1 > 0:
        return replace(fit, why=f"POD does not rise with size (slope {b1:.3g})")
    family = _family(k)
    q50, q90 = (float(v) for v in family.link(np.array([0.5, 0.9])))
    t50, t90 = (q50 - b0) / b1, (q90 - b0) / b1
    gradient = np.array([-1 / b1, -t90 / b1])
    se = float(np.sqrt(gradient @ np.asarray(result.cov_params()) @ gradient))
    a50, a90 = _untransform(t50, s), _untransform(t90, s)
    if not math.isfinite(a90):
        return replace(fit, why=f"the fit is degenerate: its a90 is e^{t90:.4g}")
    fit = replace(fit, a50=a50, a90=a90, a90_95_wald=_finite(_untransform(t90 + _Z95 * se, s)))
    limit = 10 * float(sizes.max()) if limit is None else float(limit)
    if not bounds:
        return fit
    t = _transform(sizes, s)
    t_limit = float(_transform(limit, s))
    if t90 >= t_limit:
        return replace(fit, why=f"a90 = {a90:.4g} is beyond the size limit {limit:.4g}")
    t_bound = _lr_bound(t, hits, k, q90, t90, float(result.deviance), t_limit, criterion)
    if t_bound is None:
        return replace(
            fit, why=f"the likelihood-ratio bound does not close below the size limit {limit:.4g}"
        )
    fit = replace(fit, a90_95=_untransform(t_bound, s))
    if a90 > sizes.max():
        return replace(
            fit,
            why=f"a90 = {a90:.4g} lies beyond the largest size tested ({sizes.max():.4g})",
        )
    return replace(fit, exists=True)


def lr_band(
    sizes: ArrayLike,
    hits: ArrayLike,
    fit: HitMissFit,
    probabilities: ArrayLike,
    limit: float | None = None,
    criterion: float = LR_CRITERION,
) -> np.ndarray:
    """The likelihood-ratio lower confidence band of a fitted POD curve, as sizes.

    For each probability ``p`` the largest ``a_p`` within the profile-deviance
    ``criterion`` (at ``p = 0.9`` this is ``a90/95``): the band passes through
    ``(a_p/95, p)``. NaN where the bound does not close below ``limit``.
    """
    probabilities = np.asarray(probabilities, float)
    if fit.params is None or fit.deviance is None or not fit.params[1] > 0:
        return np.full(probabilities.shape, np.nan)
    sizes = np.asarray(sizes, float)
    t = _transform(sizes, fit.scale)
    t_limit = float(_transform(10 * float(sizes.max()) if limit is None else limit, fit.scale))
    b0, b1 = fit.params
    out: list[float] = []
    for q in _family(fit.link).link(probabilities):
        t_p = (float(q) - b0) / b1
        bound = (
            None
            if t_p >= t_limit
            else _lr_bound(
                t, np.asarray(hits, bool), fit.link, float(q), t_p, fit.deviance, t_limit, criterion
            )
        )
        out.append(np.nan if bound is None else _untransform(bound, fit.scale))
    return np.array(out)


def false_calls(flags: ArrayLike, flawed: int | None = None) -> dict:
    """False calls: ``k`` flags in ``n`` unflawed chances, with Clopper-Pearson upper bounds.

    Parameters
    ----------
    flags : array_like of bool
        One per unflawed chance: whether it was flagged.
    flawed : int, optional
        Flawed targets of the same study; a warning is given when there are
        fewer than three unflawed chances per flawed one.

    Returns
    -------
    dict
        ``{"k", "n", "rate", "upper50", "upper95", "warnings"}``; the bounds are
        one-sided (the two-sided ``beta`` interval at twice the error).
    """
    flags = np.asarray(flags, bool)
    k, n = int(flags.sum()), int(flags.size)
    notes: list[str] = []
    if flawed is not None and n < UNFLAWED_PER_FLAWED * flawed:
        notes.append(
            f"{n} unflawed chances for {flawed} flawed targets, fewer than the handbook's "
            f"{UNFLAWED_PER_FLAWED} per flawed one"
        )
    if n == 0:
        return {"k": 0, "n": 0, "rate": None, "upper50": 1.0, "upper95": 1.0, "warnings": notes}
    upper = {
        level: float(proportion_confint(k, n, alpha=2 * (1 - level), method="beta")[1])
        for level in (0.5, 0.95)
    }
    upper = {level: 1.0 if k == n else value for level, value in upper.items()}
    return {
        "k": k,
        "n": n,
        "rate": k / n,
        "upper50": upper[0.5],
        "upper95": upper[0.95],
        "warnings": notes,
    }


def t_test_pod(effect: ArrayLike, dof: int, significance: float) -> np.ndarray:
    """The POD of the one-sided detection ``p < significance and T > 0`` of a pooled t test.

    ``effect`` is the true mean difference over its standard error, the
    noncentrality of ``T``'s noncentral-t distribution with ``dof`` degrees
    of freedom.
    """
    critical = _stats.t.isf(significance / 2, dof)
    return _stats.nct.sf(critical, dof, np.asarray(effect, float))


def t_test_effect(pod: float, dof: int, significance: float) -> float:
    """The effect (noncentrality) at which :func:`t_test_pod` equals ``pod``."""
    critical = float(_stats.t.isf(significance / 2, dof))
    return float(
        optimize.brentq(
            lambda d: t_test_pod(d, dof, significance) - pod, critical - 20, critical + 40
        )
    )
