"""POD studies: the POD file, its independent campaigns, and their hit/miss analysis.

A POD file is a campaign config plus a ``pod:`` section::

    pod:
      fractions:                 # one list for every case, a list per case, or auto
        open_loop: [0.0, 0.001, 0.002]
        full_state: [0.0, 0.0001, 0.0002]
      repeats: 10
      significance: 0.01
      link: auto                 # logit | probit | cloglog | auto
      scale: auto                # linear | log | auto
      layouts:                   # optional: the layout study
        accelerometers: {sensors.channels: [[1, acceleration], [2, acceleration], [3, acceleration]]}

Campaign ``(fraction, repeat)`` runs the cases whose grid holds ``fraction``,
with a seed hashed from the two (:func:`~sma_nodes.core.studies.sweep.campaign_seed`),
so outcomes at different fractions are independent while the loops of one
campaign share their structures and noise (a paired comparison). A hit is a
campaign whose element is detected (:mod:`sma_nodes.core.statistics.detection`);
:func:`analyse` fits every case and element (:mod:`sma_nodes.core.statistics.hitmiss`).
Everything here is pure: the running is :mod:`sma_nodes.campaign.pod`.
"""

from collections.abc import Iterable
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from ..experiment.config import CampaignConfig, config_from_dict
from ..experiment.keys import (
    Number,
    check_section,
    choice,
    config_key,
    dotted_keys,
    nested_keys,
    optional,
    read_yaml,
)
from ..experiment.offline_campaign import check_campaign_layout, layout_record
from ..statistics.detection import (
    detected_elements,
    element_name,
    locate,
    signed_t,
    spring_signature,
)
from ..statistics.hitmiss import (
    LINKS,
    SCALES,
    HitMissFit,
    false_calls,
    fit_hit_miss,
    t_test_effect,
    t_test_pod,
)
from ..statistics.pooled_t import pooled_variance
from ..support.errors import ConfigError, SmaError, prefixed
from .sweep import campaign_seed, significance_key

__all__ = [
    "PodSettings",
    "Pod",
    "pod_from_dict",
    "load_pod",
    "auto_fractions",
    "hit_miss_rows",
    "HITMISS_COLUMNS",
    "LAYOUT_COLUMN",
    "LAYOUT_KEYS",
    "layout_entry",
    "localization",
    "analyse",
    "AUTO_POINTS",
    "LENGTH_KEYS",
]

#: Flawed fractions ``fractions: auto`` places over [0.5, 2] x the pilot's a50 (plus 0).
AUTO_POINTS = 9
_AUTO_SPAN = (0.5, 2.0)
#: Largest fraction a bound may reach: a whole spring lost.
_SIZE_LIMIT = 1.0
_GAIN_CONFIDENCE = 0.95


def _check_list(values, check, where: str, what: str):
    """Raise ValueError, prefixed ``where``, unless ``values`` is a non-empty list of ``what``
    that each pass ``check``.
    """
    if not isinstance(values, list) or not values:
        raise ValueError(f"{where}expected a non-empty list of {what}, got {values!r}")
    for item in values:
        with prefixed(where, ValueError):
            check(item)


def _fraction_list(value, where=""):
    _check_list(value, Number(0, 1, high_open=True), where, "damage fractions")
    if len(set(value)) != len(value):
        raise ValueError(f"{where}fractions repeat: {value}")
    if not any(v > 0 for v in value):
        raise ValueError(f"{where}needs at least one fraction > 0, got {value}")
    return tuple(sorted(float(v) for v in value))


def _case_fractions(value: dict, where=""):
    if not value:
        raise ValueError(f"{where}expected a list per case, got an empty mapping")
    return {case: _fraction_list(v, f"{where}{case}: ") for case, v in value.items()}


def _fractions(value):
    if value == "auto":
        return value
    if isinstance(value, dict):
        per_layout = [isinstance(v, dict) for v in value.values()]
        if any(per_layout) and not all(per_layout):
            raise ValueError(
                f"expected a list per case or a mapping of cases per layout, not both: {value!r}"
            )
        if value and all(per_layout):
            return {name: _case_fractions(v, f"{name}: ") for name, v in value.items()}
        return _case_fractions(value)
    return _fraction_list(value)


#: The keys a layout of ``pod.layouts`` may set (the campaign's sensor/actuator layout).
LAYOUT_KEYS = ("sensors.channels", "actuators.dofs")


def _layouts(value):
    if not isinstance(value, dict) or not value:
        raise ValueError(f"expected a mapping of layout names to layouts, got {value!r}")
    for name, overrides in value.items():
        if not isinstance(name, str):
            raise ValueError(f"expected a layout name, got {name!r}")
        if not isinstance(overrides, dict):
            raise ValueError(
                f"{name}: expected a mapping of {' and/or '.join(LAYOUT_KEYS)}, got {overrides!r}"
            )
        for key in overrides:
            if key not in LAYOUT_KEYS:
                raise ValueError(
                    f"{name}: {key}: not a layout key; a layout sets {' and/or '.join(LAYOUT_KEYS)}"
                )
    return value


#: Trial keys ``pod.lengths`` may vary (the length-of-test study).
LENGTH_KEYS = ("trial.samples", "trial.trials")


def _lengths(value):
    if not isinstance(value, dict) or len(value) != 1:
        raise ValueError(
            f"expected one of {', '.join(LENGTH_KEYS)} with a list of values, got {value!r}"
        )
    ((key, values),) = value.items()
    if key not in LENGTH_KEYS:
        raise ValueError(f"expected one of {', '.join(LENGTH_KEYS)}, got {key!r}")
    _check_list(values, Number(2, integer=True), f"{key}: ", "values")
    if len(set(values)) != len(values):
        raise ValueError(f"{key}: values repeat: {values}")
    return {key: tuple(sorted(values))}


@dataclass(frozen=True)
class PodSettings:
    """The ``pod:`` section of a POD file."""

    fractions: str | dict[str, tuple[float, ...]] | dict[str, dict] | tuple[float, ...] | None = (
        config_key(
            None,
            _fractions,
            "damage fractions: one list, a list per case, a mapping of cases per layout, "
            "or auto (from a pilot)",
        )
    )
    repeats: int = config_key(10, Number(1, integer=True), "campaigns per fraction")
    significance: float = significance_key("a hit")
    link: str = config_key("auto", choice((*LINKS, "auto")), "GLM link; auto: smallest deviance")
    scale: str = config_key(
        "auto", choice((*SCALES, "auto")), "size scale; auto: smallest deviance"
    )
    pilot_repeats: int = config_key(
        3, Number(1, integer=True), "fractions: auto: pilot campaigns at damage.fraction"
    )
    bootstrap: int = config_key(
        400, Number(50, integer=True), "campaign resamples of the SMA gain's interval"
    )
    lengths: dict[str, tuple[int, ...]] | None = config_key(
        None,
        optional(_lengths),
        "length of test: the study again at each trial.samples (or trial.trials)",
    )
    layouts: dict[str, dict] | None = config_key(
        None,
        optional(_layouts),
        "layout study: name -> {sensors.channels, actuators.dofs}; each campaign runs per layout",
    )


def layout_entry(config: CampaignConfig) -> dict:
    """A layout of a layout study's document: its ``results.json`` record
    (:func:`~sma_nodes.core.experiment.offline_campaign.layout_record`: ``channels``,
    ``actuators``, ``identifiable``, ``statement``) and its one-line ``description``.
    """
    return {**layout_record(config), "description": config.layout.describe()}


@dataclass(frozen=True)
class Pod:
    """A validated POD study: the base campaign and its ``pod:`` settings."""

    base: CampaignConfig
    settings: PodSettings

    @property
    def cases(self) -> tuple:
        return self.base.control.cases

    @property
    def layouts(self) -> tuple:
        """The names of ``pod.layouts``, in file order (empty without a layout study)."""
        return tuple(self.settings.layouts or ())

    def layout_config(self, name: str, source: str = "config") -> CampaignConfig:
        """The base campaign with layout ``name``'s keys set (``source`` prefixes an error)."""
        dotted = dotted_keys(self.base.to_dict())
        dotted.update((self.settings.layouts or {})[name])
        return config_from_dict(nested_keys(dotted), source)

    def excluded(self) -> dict:
        """``name -> layout record`` of the layouts that do not identify M, D and K in full.

        Their campaigns are not run (a campaign compares identified M, D and K);
        the record (:func:`layout_entry`) says what they identify, in its ``statement``.
        """
        records = {name: layout_entry(self.layout_config(name)) for name in self.layouts}
        return {name: r for name, r in records.items() if r["identifiable"] != "full"}

    def studied_layouts(self) -> tuple:
        """The layouts whose campaigns run: those identified in full."""
        excluded = self.excluded()
        return tuple(name for name in self.layouts if name not in excluded)

    def at_layout(self, name: str) -> "Pod":
        """Layout ``name``'s study alone: its base config and grids, no ``layouts``.

        The base seed is kept, so campaign ``(fraction, repeat)`` has the same seed
        in every layout (a paired comparison).
        """
        per_layout = self._fractions_per_layout()
        fractions = self.settings.fractions if per_layout is None else per_layout[name]
        return Pod(
            self.layout_config(name), replace(self.settings, fractions=fractions, layouts=None)
        )

    def _fractions_per_layout(self) -> dict[str, dict] | None:
        """``layout -> case -> fractions`` when ``fractions`` has the per-layout form, else None."""
        fractions = self.settings.fractions
        if isinstance(fractions, dict) and all(isinstance(v, dict) for v in fractions.values()):
            return fractions  # type: ignore[return-value]  # every value is a dict (checked above)
        return None

    def grids(self) -> dict:
        """``case -> fractions`` of a study with given fractions (not ``auto``).

        With ``layouts``: ``layout -> case -> fractions`` of the studied layouts.
        """
        fractions = self.settings.fractions
        if fractions == "auto":
            raise ValueError("fractions: auto needs a pilot (see auto_fractions)")
        if self.layouts:
            return {name: self.at_layout(name).grids() for name in self.studied_layouts()}
        if isinstance(fractions, dict):
            return {case: fractions[case] for case in self.cases if case in fractions}
        return {case: fractions for case in self.cases}

    def campaigns(self, grids: dict) -> list:
        """``(fraction, repeat, cases)`` of every campaign, by fraction then repeat."""
        fractions = sorted({f for grid in grids.values() for f in grid})
        return [
            (f, r, tuple(c for c in self.cases if c in grids and f in grids[c]))
            for f in fractions
            for r in range(self.settings.repeats)
        ]

    def campaign_config(self, fraction: float, repeat: int, cases: Iterable[str]) -> CampaignConfig:
        """The campaign at ``fraction``: its cases and its independent seed."""
        seed = campaign_seed(self.base.trial.seed, {"damage.fraction": fraction}, repeat)
        return self.base.replace(
            damage={"fraction": fraction}, control={"cases": list(cases)}, trial={"seed": seed}
        )

    def pilot_config(self, repeat: int) -> CampaignConfig:
        """Pilot campaign ``repeat`` of ``fractions: auto``, at the base ``damage.fraction``."""
        fraction = self.base.damage.fraction
        seed = campaign_seed(self.base.trial.seed, {"pilot": fraction}, repeat)
        return self.base.replace(trial={"seed": seed})

    def at_length(self, value: int) -> "Pod":
        """The study at one value of its ``lengths`` key (without ``lengths`` itself)."""
        if self.settings.lengths is None:
            raise ValueError("at_length needs a study with pod.lengths")
        (dotted,) = self.settings.lengths
        key = dotted.split(".", 1)[1]
        return Pod(self.base.replace(trial={key: value}), replace(self.settings, lengths=None))

    def to_dict(self) -> dict:
        fractions = self.settings.fractions
        if fractions == "auto":
            given: str | dict = fractions
        elif self.layouts:
            given = {
                name: {c: list(v) for c, v in grid.items()} for name, grid in self.grids().items()
            }
        else:
            given = {c: list(v) for c, v in self.grids().items()}
        document = {
            "fractions": given,
            "repeats": self.settings.repeats,
            "significance": self.settings.significance,
            "link": self.settings.link,
            "scale": self.settings.scale,
            "lengths": None
            if self.settings.lengths is None
            else {k: list(v) for k, v in self.settings.lengths.items()},
        }
        if self.layouts:  # a study without layouts keeps its document as it was
            document["layouts"] = self.settings.layouts
        return document


def pod_from_dict(data: object, source: str = "pod") -> Pod:
    """Validate a parsed POD file; every error is one line naming ``source``, key and value.

    Raises
    ------
    ConfigError
        On a bad campaign or ``pod:`` key: no or empty fractions, a negative
        fraction or one of 1 or more, ``repeats < 1``, an unknown link or
        scale, or a per-case list for a case the base config does not run;
        with ``layouts``, as :func:`_check_layout_study` says.
    """
    if not isinstance(data, dict) or "pod" not in data:
        raise ConfigError(f"{source}: a POD file needs a pod: section (fractions, repeats, ...)")
    data = dict(data)
    settings = check_section(PodSettings, data.pop("pod"), source, "pod")
    if settings.fractions is None:
        raise ConfigError(f"{source}: pod.fractions: missing; give a list, a list per case or auto")
    base = config_from_dict(data, source)
    pod = Pod(base, settings)
    if pod.layouts:
        _check_layout_study(pod, source)
        return pod
    if pod._fractions_per_layout() is not None:
        raise ConfigError(
            f"{source}: pod.fractions: a mapping of cases per layout needs pod.layouts"
        )
    with prefixed(f"{source}: "):
        check_campaign_layout(base)
    for dotted, values in (settings.lengths or {}).items():
        section, key = dotted.split(".", 1)
        for value in values:
            try:
                config_from_dict({**data, section: {**data.get(section, {}), key: value}}, source)
            except ConfigError as exc:
                raise ConfigError(
                    f"{source}: pod.lengths: {dotted} = {value}: {str(exc).split(': ', 2)[-1]}"
                ) from None
    if isinstance(settings.fractions, dict):
        _check_cases(settings.fractions, base, f"{source}: pod.fractions")
    return pod


def _check_cases(cases: Iterable[str], base: CampaignConfig, where: str) -> None:
    for case in cases:
        if case not in base.control.cases:
            raise ConfigError(
                f"{where}: {case}: not a case the base config runs "
                f"(control.cases: {', '.join(base.control.cases)})"
            )


def _check_layout_study(pod: Pod, source: str) -> None:
    """Refuse a bad layout study before any work; a layout not identified in full is no error.

    Raises
    ------
    ConfigError
        One line naming the key: ``fractions: auto`` or ``lengths`` with layouts,
        per-layout fractions that miss or add a layout or name a case the base
        does not run, a layout key the campaign config refuses, a loop a
        studied layout cannot run, or no layout identified in full.
    """
    settings = pod.settings
    if settings.fractions == "auto":
        raise ConfigError(
            f"{source}: pod.fractions: auto: not with pod.layouts; give the fractions "
            "(one list, a list per case, or a mapping of cases per layout)"
        )
    if settings.lengths is not None:
        raise ConfigError(
            f"{source}: pod.lengths: not with pod.layouts; study the length of test per layout "
            "in a POD file of its own"
        )
    per_layout = pod._fractions_per_layout()
    if per_layout is not None:
        for name in per_layout:
            if name not in pod.layouts:
                raise ConfigError(
                    f"{source}: pod.fractions: {name}: not a layout of pod.layouts "
                    f"({', '.join(pod.layouts)})"
                )
        for name in pod.layouts:
            if name not in per_layout:
                raise ConfigError(
                    f"{source}: pod.fractions: {name}: missing; the per-layout form gives every "
                    "layout of pod.layouts its fractions"
                )
            _check_cases(per_layout[name], pod.base, f"{source}: pod.fractions: {name}")
    elif isinstance(settings.fractions, dict):
        _check_cases(settings.fractions, pod.base, f"{source}: pod.fractions")
    for name in pod.layouts:
        where = f"{source}: pod.layouts.{name}"
        config = pod.layout_config(name, where)
        if config.identifiability.level != "full":
            continue  # reported by Pod.excluded, not run
        runs = pod.at_layout(name).grids()
        with prefixed(f"{where}: "):
            check_campaign_layout(config.replace(control={"cases": list(runs)}))
    if not pod.studied_layouts():
        raise ConfigError(
            f"{source}: pod.layouts: none identifies M, D and K in full, so no campaign can run"
        )


def load_pod(path: str | Path) -> Pod:
    """Read and validate a POD YAML file (see :func:`pod_from_dict`)."""
    return pod_from_dict(read_yaml(path), source=str(path))


def _round(value: float) -> float:
    return float(f"{value:.3g}")


def auto_fractions(
    pilot_T: float, pilot_fraction: float, dof: int, significance: float
) -> tuple[float, ...]:
    """The fractions of ``fractions: auto`` for one case from its pilot's mean T.

    T grows in proportion to the loss, so the pilot's T at ``pilot_fraction``
    gives the loss at which the noncentral-t POD of the t test is 0.5
    (:func:`~sma_nodes.core.statistics.hitmiss.t_test_effect`); :data:`AUTO_POINTS`
    evenly spaced fractions over [0.5, 2] x that a50, and 0, are returned.

    Raises
    ------
    SmaError
        If the pilot's T is not a finite positive number or a50 is too large.
    """
    if not (np.isfinite(pilot_T) and pilot_T > 0):
        raise SmaError(
            f"pod.fractions: auto: the pilot at damage.fraction = {pilot_fraction} gives "
            f"T = {pilot_T:.3g}, which places no grid; raise damage.fraction or give the fractions"
        )
    a50 = pilot_fraction * t_test_effect(0.5, dof, significance) / pilot_T
    low, high = (factor * a50 for factor in _AUTO_SPAN)
    if high >= _SIZE_LIMIT:
        raise SmaError(
            f"pod.fractions: auto: the estimated a50 = {a50:.3g} puts the grid at or beyond a "
            "whole spring; this loop cannot find a loss of one spring"
        )
    return (0.0, *(_round(v) for v in np.linspace(low, high, AUTO_POINTS)))


# --------------------------------------------------------------------------- analysis

#: The columns of ``hitmiss.csv``, one row per campaign, case and element.
HITMISS_COLUMNS = ("case", "element", "fraction", "repeat", "seed", "hit", "T", "p")
#: The column a layout study's rows carry first: the name of the campaign's layout.
LAYOUT_COLUMN = "layout"


def hit_miss_rows(document: dict, fraction: float, repeat: int, significance: float) -> list:
    """The hit/miss rows of one campaign's ``results.json``, one per case and element.

    Each row has the :data:`HITMISS_COLUMNS` (``element`` a 0-based index,
    ``T`` a :func:`~sma_nodes.core.statistics.detection.signed_t` float) and, for the
    model check, ``difference`` (healthy - damaged mean of the identified
    element), ``std`` (its pooled standard deviation) and ``trials``.
    """
    rows: list[dict] = []
    seed = document["config"]["trial"]["seed"]
    for case, result in document["cases"].items():
        healthy = np.asarray(result["healthy"]["K_diag"], float)
        damaged = np.asarray(result["damaged"]["K_diag"], float)
        T = signed_t(result["T"], healthy, damaged)
        hits = detected_elements(result["p"], T, significance)
        pooled = np.sqrt(pooled_variance(healthy, damaged))
        difference = healthy.mean(axis=0) - damaged.mean(axis=0)
        for i in range(T.size):
            rows.append(
                {
                    "case": case,
                    "element": i,
                    "fraction": fraction,
                    "repeat": repeat,
                    "seed": seed,
                    "hit": bool(hits[i]),
                    "T": float(T[i]),
                    "p": result["p"][i],
                    "difference": float(difference[i]),
                    "std": float(pooled[i]),
                    "trials": [int(healthy.shape[0]), int(damaged.shape[0])],
                }
            )
    return rows


def _model_check(rows: list[dict], fit: HitMissFit, significance: float) -> dict | None:
    """The t test's noncentral-t POD from the campaigns' own spread, against the fit.

    The change per unit damage is the median over the flawed campaigns of the
    mean difference (healthy - damaged) over the fraction, and the spread the
    median pooled standard deviation of the identified element: the typical
    campaign, so a campaign spoiled by an identification outlier shows up as
    a disagreement instead of moving the model.
    """
    flawed = [r for r in rows if r["fraction"] > 0]
    if not flawed:
        return None
    f = np.array([r["fraction"] for r in flawed])
    slope = float(np.median([r["difference"] for r in flawed] / f))
    std = float(np.median([r["std"] for r in rows]))
    trials = [int(np.median([r["trials"][k] for r in rows])) for k in (0, 1)]
    dof = trials[0] + trials[1] - 2
    scale = std * np.sqrt(1 / trials[0] + 1 / trials[1])
    sizes = np.linspace(f.min(), f.max(), 200)
    model = t_test_pod(slope * sizes / scale, dof, significance)
    out = {"slope": slope, "std": std, "trials": trials, "a90": None}
    if slope > 0 and scale > 0:
        out["a90"] = float(t_test_effect(0.9, dof, significance) * scale / slope)
    fitted = fit.pod(sizes)
    if np.all(np.isfinite(fitted)):
        gap = np.abs(fitted - model)
        worst = int(np.argmax(gap))
        out.update(max_difference=float(gap[worst]), at=float(sizes[worst]))
    else:
        out.update(max_difference=None, at=None)
    return out


def _resampled_ratio(
    by_campaign: dict[float, dict[int, dict[str, bool]]],
    models: dict[str, tuple[str, str]],
    closed_case: str,
    rng: np.random.Generator,
) -> float | None:
    """One campaign resample's a90(open) / a90(closed), each with its own link and scale."""
    drawn: dict[str, tuple[list[float], list[bool]]] = {
        "open_loop": ([], []),
        closed_case: ([], []),
    }
    for fraction, repeats in by_campaign.items():
        keys = list(repeats)
        for r in rng.choice(len(keys), size=len(keys)):
            for case, (sizes, hits) in drawn.items():
                hit = repeats[keys[r]].get(case)
                if hit is not None:
                    sizes.append(fraction)
                    hits.append(hit)
    a90: dict[str, float] = {}
    for case, (sizes, hits) in drawn.items():
        link, scale = models[case]
        fit = fit_hit_miss(sizes, hits, link, scale, bounds=False)
        if fit.a90 is None:
            return None
        a90[case] = fit.a90
    return a90["open_loop"] / a90[closed_case]


def _gain(
    rows: list[dict], fits: dict[str, dict], case: str, element: int, replicates: int, seed: int
) -> dict:
    """a90(open loop) / a90(case) with a percentile interval from joint campaign resamples."""
    name = element_name(element)
    opened, closed = fits["open_loop"][name], fits[case][name]
    if opened["a90"] is None or closed["a90"] is None:
        return {"ratio": None, "low": None, "high": None, "why": "an a90 does not exist"}
    # fraction -> repeat -> case -> hit: a campaign's loops stay together
    by_campaign: dict[float, dict[int, dict[str, bool]]] = {}
    for r in rows:
        if r["element"] == element and r["fraction"] > 0 and r["case"] in ("open_loop", case):
            by_campaign.setdefault(r["fraction"], {}).setdefault(r["repeat"], {})[r["case"]] = r[
                "hit"
            ]
    models = {c: (fits[c][name]["link"], fits[c][name]["scale"]) for c in ("open_loop", case)}
    rng = np.random.default_rng(seed)
    ratios = [_resampled_ratio(by_campaign, models, case, rng) for _ in range(replicates)]
    done = [v for v in ratios if v is not None]
    tail = 100 * (1 - _GAIN_CONFIDENCE) / 2
    low, high = np.percentile(done, [tail, 100 - tail]) if done else (None, None)
    why = "" if opened["exists"] and closed["exists"] else "an a90/95 does not exist (see the fits)"
    return {
        "ratio": opened["a90"] / closed["a90"],
        "low": None if low is None else float(low),
        "high": None if high is None else float(high),
        "element": name,
        "replicates": len(done),
        "failed_replicates": len(ratios) - len(done),
        "why": why,
    }


def _analyse_loops(rows: list[dict], pod: Pod, seed: int) -> dict:
    """:func:`analyse` of a study without layouts: fits, false calls and gains per loop."""
    settings = pod.settings
    dofs, spring = pod.base.structure.dofs, pod.base.damage.spring
    changed = set(spring_signature(spring, dofs))
    cases: dict[str, dict[str, dict]] = {}
    calls: dict[str, dict] = {}
    gains: dict[str, dict] = {}
    for case in pod.cases:
        case_rows = [r for r in rows if r["case"] == case]
        if not case_rows:
            continue
        cases[case] = {}
        for element in range(dofs):
            element_rows = [r for r in case_rows if r["element"] == element]
            flawed = [r for r in element_rows if r["fraction"] > 0]
            fit = fit_hit_miss(
                [r["fraction"] for r in flawed],
                [r["hit"] for r in flawed],
                settings.link,
                settings.scale,
                limit=_SIZE_LIMIT,
            )
            entry = fit.to_dict()
            entry["model"] = _model_check(element_rows, fit, settings.significance)
            cases[case][element_name(element)] = entry
        chances = [r["hit"] for r in case_rows if r["fraction"] == 0 or r["element"] not in changed]
        flawed_campaigns = sum(
            1 for r in case_rows if r["fraction"] > 0 and r["element"] == spring - 1
        )
        calls[case] = false_calls(chances, flawed=flawed_campaigns)
    if "open_loop" in cases:
        for case in cases:
            if case != "open_loop":
                gains[case] = _gain(rows, cases, case, spring - 1, settings.bootstrap, seed)
    return {"cases": cases, "false_calls": calls, "gain": gains}


def localization(rows: list[dict], spring: int, dofs: int) -> dict:
    """How often one loop's damaged campaigns locate the damage exactly.

    A damaged campaign (fraction > 0) locates it when its flagged elements (the
    rows' hits: :func:`~sma_nodes.core.statistics.detection.detected_elements`)
    are exactly the signature of the damaged spring: :func:`~sma_nodes.core.statistics.detection.locate`
    finds that spring alone.

    Parameters
    ----------
    rows : list of dict
        Hit/miss rows of one layout and one case (:func:`hit_miss_rows`).
    spring : int
        The damaged spring, 1-based.
    dofs : int

    Returns
    -------
    dict
        ``located`` and ``campaigns`` (counts), ``rate`` (their ratio, None
        without a damaged campaign) and ``by_fraction``: per fraction
        ``{"fraction", "located", "campaigns"}``.
    """
    flagged: dict[tuple[float, int], set] = {}
    for r in rows:
        if r["fraction"] > 0:
            found = flagged.setdefault((r["fraction"], r["repeat"]), set())
            if r["hit"]:
                found.add(r["element"])
    per_fraction: dict[float, list[int]] = {}
    for (fraction, _), found in sorted(flagged.items()):
        where = locate(found, dofs)
        counts = per_fraction.setdefault(fraction, [0, 0])
        counts[0] += where["exact"] and where["springs"] == [spring]
        counts[1] += 1
    located = sum(k for k, _ in per_fraction.values())
    campaigns = sum(n for _, n in per_fraction.values())
    return {
        "located": located,
        "campaigns": campaigns,
        "rate": located / campaigns if campaigns else None,
        "by_fraction": [
            {"fraction": f, "located": k, "campaigns": n} for f, (k, n) in per_fraction.items()
        ],
    }


def _layout_table(layouts: dict, element: str) -> list:
    """One row per studied layout and loop: a90, a90/95 on ``element``, false calls, localization."""
    table = []
    for name, result in layouts.items():
        for case, fits in result["cases"].items():
            fit, calls = fits[element], result["false_calls"][case]
            table.append(
                {
                    "layout": name,
                    "case": case,
                    "element": element,
                    "a90": fit["a90"],
                    "a90_95": fit["a90_95"] if fit["exists"] else None,
                    "why": fit["why"],
                    "false_call_rate": calls["k"] / calls["n"] if calls["n"] else None,
                    "false_calls": [calls["k"], calls["n"]],
                    "localization": result["localization"][case]["rate"],
                    "located": [
                        result["localization"][case]["located"],
                        result["localization"][case]["campaigns"],
                    ],
                }
            )
    return table


def analyse(rows: list[dict], pod: Pod, seed: int = 0) -> dict:
    """The hit/miss analysis of a POD study's campaigns (``pod.json`` but its ``config``).

    Parameters
    ----------
    rows : list of dict
        One per campaign, case and 0-based element: ``case``, ``element``,
        ``fraction``, ``repeat``, ``seed``, ``hit``, ``T``, ``p``, and for the
        model check ``difference`` (healthy - damaged mean), ``std`` (pooled)
        and ``trials`` ``[healthy, damaged]``; in a layout study also ``layout``.
    pod : Pod
    seed : int
        Seed of the gain's resampling.

    Returns
    -------
    dict
        Without layouts: ``cases[case][element]``: the
        :class:`~sma_nodes.core.statistics.hitmiss.HitMissFit` fields and ``model``;
        ``false_calls[case]``; ``gain[case]`` for every closed-loop case (on the
        damaged spring's own element). With layouts: ``layouts[name]``, each
        those three, its ``layout`` record and ``localization[case]``
        (:func:`localization`); ``excluded`` (:meth:`Pod.excluded`); and
        ``layout_table``, one row per layout and loop on the damaged spring's element.
    """
    if not pod.layouts:
        return _analyse_loops(rows, pod, seed)
    spring, dofs = pod.base.damage.spring, pod.base.structure.dofs
    layouts = {}
    for name in pod.studied_layouts():
        study = pod.at_layout(name)
        mine = [r for r in rows if r[LAYOUT_COLUMN] == name]
        result = _analyse_loops(mine, study, seed)
        result["layout"] = layout_entry(study.base)
        result["localization"] = {
            case: localization([r for r in mine if r["case"] == case], spring, dofs)
            for case in result["cases"]
        }
        layouts[name] = result
    return {
        "layouts": layouts,
        "excluded": pod.excluded(),
        "layout_table": _layout_table(layouts, element_name(spring - 1)),
    }
