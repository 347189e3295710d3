"""Figures of a campaign's ``results.json`` document, in the style of the paper's Figs. 1 and 2.

Every figure is built on its own :class:`matplotlib.figure.Figure` (Agg
canvas, no pyplot, no global state) and written as a PNG:

* :func:`k_diag_figure`: one panel per diagonal element ``K_ii`` of one case,
  the identified value of every healthy and damaged trial, their mean and
  std, the true effective ``K_ii`` faintly behind, ``T`` and ``T_true`` in
  the abscissa label;
* :func:`t_statistics_figure`: ``T`` per element and case as grouped bars,
  ``T_true`` as markers (an infinite ``T_true`` is drawn as an arrow);
* :func:`era_stabilization_figure`: the ERA stabilization diagram and the
  Hankel singular values of one trial, from the JSON-serializable dict made
  by :func:`sma_nodes.core.identification.stabilization.era_example_from_record` (or
  ``era_example_from_config``).
"""

import math

import numpy as np
from matplotlib.figure import Figure
from scipy import stats as _stats

from ..core.statistics.detection import (
    DEFAULT_SIGNIFICANCE,
    element_name,
    has_truth,
    signed_t,
    true_t,
)
from .style import DAMAGED_COLOR, HEALTHY_COLOR, case_color, case_label, new_figure, styled

__all__ = [
    "k_diag_figure",
    "t_statistics_figure",
    "era_stabilization_figure",
]


def _fmt_t(value) -> str:
    return "inf" if value is None else f"{value:.2f}"


def _damage_text(config: dict) -> str:
    damage = config.get("damage", {}) if config else {}
    if "spring" not in damage:
        return ""
    return f"damage: spring {damage['spring']}, {100 * damage['fraction']:g} % loss"


def _points(ax, x, y, **style):
    """``y`` over ``x`` as markers, no line: ``ax.plot(x, y, ls="none", **style)``."""
    return ax.plot(x, y, ls="none", **style)


def _offset_text(ax, text: str, xy, offset, **style):
    """``text`` at ``offset`` points from the data point ``xy``."""
    return ax.annotate(text, xy, xytext=offset, textcoords="offset points", **style)


#: a hollow marker: its face white, its edge ``mec``
_HOLLOW = {"mfc": "white", "mew": 1.2}


def _qualities(population: dict):
    """Quality of each row of ``K_diag`` (the trials that were not ``failed``), or None."""
    rows = [t.get("quality") for t in population.get("trials", []) if t.get("quality") != "failed"]
    return rows if len(rows) == len(population["K_diag"]) else None


# --------------------------------------------------------------------------- Figs. 1 and 2


def k_diag_figure(document: dict, case: str) -> Figure:
    """Identified ``K_ii`` of every healthy and damaged trial of one case, a panel per element.

    Healthy trials are numbered ``1..L_h`` and damaged ones follow. Each
    population gets its mean (line), its +-1 std band and the text
    ``mean (std)``; the true effective ``K_ii`` of each trial is drawn
    faintly, so structural scatter can be told from identification error.
    Fallback trials (unconfirmed minimal ERA model) are drawn hollow.
    """

    result = document["cases"][case]
    healthy, damaged = result["healthy"], result["damaged"]
    kh, kd = np.asarray(healthy["K_diag"], float), np.asarray(damaged["K_diag"], float)
    dofs = kh.shape[1] if kh.ndim == 2 and kh.size else kd.shape[1]
    # no ground truth from the rig: no true values to draw
    th, td = (
        np.asarray(s["K_diag_true"], float) if has_truth(s) else np.empty((0, dofs))
        for s in (healthy, damaged)
    )
    xh = np.arange(1, kh.shape[0] + 1)
    xd = np.arange(kh.shape[0] + 1, kh.shape[0] + kd.shape[0] + 1)
    qh, qd = _qualities(healthy), _qualities(damaged)
    with styled():
        fig = new_figure(4.6 * dofs, 4.6)
        axes = fig.subplots(1, dofs, squeeze=False)[0]
        legend = {}
        for i, ax in enumerate(axes):
            for x, k, t, q, color, marker, name in (
                (xh, kh, th, qh, HEALTHY_COLOR, "o", "healthy"),
                (xd, kd, td, qd, DAMAGED_COLOR, "s", "damaged"),
            ):
                if k.shape[0] == 0:
                    continue
                values = k[:, i]
                mean = values.mean()
                std = values.std(ddof=1) if values.size > 1 else 0.0
                span = (x[0] - 0.5, x[-1] + 0.5)
                band = ax.fill_between(span, mean - std, mean + std, color=color, alpha=0.13, lw=0)
                (line,) = ax.plot(span, (mean, mean), color=color, lw=1.6)
                fallback = (
                    np.array([qq == "fallback" for qq in q])
                    if q is not None
                    else np.zeros(values.size, bool)
                )
                (ident,) = _points(
                    ax, x[~fallback], values[~fallback], marker=marker, ms=5, color=color, zorder=3
                )
                legend.setdefault(f"{name} identified", ident)
                if t.shape[0] == k.shape[0]:
                    (true,) = _points(
                        ax, x, t[:, i], marker="_", ms=13, mew=2.2, color=color, alpha=0.4, zorder=2
                    )
                    legend.setdefault(f"{name} true effective (no identification error)", true)
                legend.setdefault(f"{name} mean \u00b1 1 std", (band, line))
                if fallback.any():
                    hollow = {**_HOLLOW, "ms": 5}
                    _points(
                        ax,
                        x[fallback],
                        values[fallback],
                        marker=marker,
                        mec=color,
                        zorder=3,
                        **hollow,
                    )
                    legend.setdefault(
                        "fallback", _points(ax, [], [], marker="o", mec="0.3", **hollow)[0]
                    )
            stats_text = "\n".join(
                f"{name}: {k[:, i].mean():.4f} ({k[:, i].std(ddof=1):.4f})"
                for name, k in (("healthy", kh), ("damaged", kd))
                if k.shape[0] > 1
            )
            ax.text(
                0.02,
                0.98,
                stats_text,
                transform=ax.transAxes,
                va="top",
                ha="left",
                fontsize=8.5,
                family="monospace",
                bbox={"boxstyle": "round,pad=0.3", "fc": "white", "ec": "0.7", "alpha": 0.9},
            )
            if xd.size:
                ax.axvline(xh[-1] + 0.5 if xh.size else 0.5, color="0.6", lw=0.8, ls=":")
            T, T_true, p = result["T"][i], result["T_true"][i], result["p"][i]
            true_text = _fmt_t(T_true) if has_truth(healthy, damaged) else "n/a"
            ax.set_xlabel(
                f"trial (healthy | damaged)\n$T$ = {_fmt_t(T)}   $T_\\mathrm{{true}}$ = "
                f"{true_text}   $p$ = {p:.2g}"
            )
            ax.set_ylabel(f"$K_{{{i + 1}{i + 1}}}$ (N/m)")
            ax.set_title(element_name(i))
            ax.set_xlim(0.3, xh.size + xd.size + 0.7)
            ax.grid(True, alpha=0.25)
            ax.margins(y=0.25)
            ylo, yhi = ax.get_ylim()
            ax.set_ylim(ylo, yhi + 0.25 * (yhi - ylo))  # room for the text box
        kinds = ("identified", "true effective (no identification error)", "mean \u00b1 1 std")
        rows = [
            [f"{name} {kind}" for kind in kinds if f"{name} {kind}" in legend]
            for name in ("healthy", "damaged")
        ]
        rows = [row for row in rows if row]
        width = max(len(row) for row in rows)
        labels = [
            row[c] for c in range(width) for row in rows if c < len(row)
        ]  # one row per population
        handles = [legend[label] for label in labels]
        if "fallback" in legend:
            handles.append(legend["fallback"])
            labels.append("hollow: fallback trial (unconfirmed ERA model)")
        fig.legend(
            handles,
            labels,
            loc="outside lower center",
            ncol=width + ("fallback" in legend),
            frameon=False,
        )
        subtitle = ", ".join(
            filter(
                None,
                [_damage_text(document.get("config")), f"{kh.shape[0]} + {kd.shape[0]} trials"],
            )
        )
        fig.suptitle(
            f"{case_label(case)}: diagonal elements of the identified stiffness matrix ({subtitle})",
            fontsize=12,
        )
    return fig


# --------------------------------------------------------------------------- T per element


def _critical_t(document: dict, significance: float):
    """``|T|`` of a two-sided ``p = significance`` for each case's degrees of freedom."""
    out = {}
    for case, result in document["cases"].items():
        dof = len(result["healthy"]["K_diag"]) + len(result["damaged"]["K_diag"]) - 2
        if dof > 0:
            out[case] = float(_stats.t.isf(significance / 2, dof))
    return out


def t_statistics_figure(document: dict, significance: float = DEFAULT_SIGNIFICANCE) -> Figure:
    """``T`` of every element and case as grouped bars, with ``T_true`` as markers.

    An infinite ``T`` or ``T_true`` (``null`` in the document: no spread, as
    for one fixed structure) is drawn as an arrow at the top labelled ``inf``.
    The dashed line is ``|T|`` of a two-sided ``p = significance``.
    """
    cases = list(document["cases"])
    dofs = len(next(iter(document["cases"].values()))["T"])
    T = {}
    T_true = {}
    for case in cases:
        r = document["cases"][case]
        T[case] = signed_t(r["T"], r["healthy"]["K_diag"], r["damaged"]["K_diag"]).tolist()
        T_true[case] = true_t(r).tolist()  # NaN without a ground truth: no marker
    finite = [v for d in (T, T_true) for c in cases for v in d[c] if math.isfinite(v)]
    critical = _critical_t(document, significance)
    finite += list(critical.values())
    top = max([0.0] + finite)
    bottom = min([0.0] + finite)
    any_inf = any(math.isinf(v) for d in (T, T_true) for c in cases for v in d[c])
    span = (top - bottom) or 1.0
    y_inf = top + 0.1 * span  # infinite values are drawn at the top, whatever their sign
    with styled():
        fig = new_figure(max(9.5, 2.6 * dofs + 3.5), 5.2)
        ax = fig.subplots()
        width = 0.8 / len(cases)
        groups = np.arange(dofs)
        true_marker = {**_HOLLOW, "marker": "D", "ms": 6, "mec": "black", "mew": 1.3}

        def infinity(xi, v, y):
            ax.annotate(
                "",
                xy=(xi, y + 0.06 * span),
                xytext=(xi, y),
                arrowprops={"arrowstyle": "-|>", "color": "black", "lw": 1.3},
                zorder=4,
            )
            ax.annotate(
                ("+" if v > 0 else "\u2212") + "inf",
                (xi, y + 0.065 * span),
                ha="center",
                va="bottom",
                fontsize=8,
            )

        for c, case in enumerate(cases):
            x = groups - 0.4 + width * (c + 0.5)
            heights = [v if math.isfinite(v) else y_inf for v in T[case]]
            bars = ax.bar(
                x,
                heights,
                width * 0.92,
                color=case_color(case, c),
                label=f"{case_label(case)}: $T$",
                zorder=2,
            )
            for xi, v, bar in zip(x, T[case], bars):
                h = bar.get_height()
                if not math.isfinite(v):
                    infinity(xi, v, h)
                    continue
                label = f"{v:.1f}" if abs(v) >= 10 else f"{v:.2f}"
                if abs(h) > 0.15 * span:  # inside the bar, clear of the T_true marker
                    at, offset = h, (0, -8 if h > 0 else 8)
                    va = "top" if h > 0 else "bottom"
                    style = {"va": va, "fontsize": 8.5, "color": "white", "fontweight": "bold"}
                else:  # above a positive bar's top; above the zero line for a negative bar
                    at, offset, style = max(h, 0.0), (0, 3), {"va": "bottom", "fontsize": 8}
                _offset_text(ax, label, (xi, at), offset, ha="center", zorder=5, **style)
            for xi, v in zip(x, T_true[case]):
                if math.isfinite(v):
                    _points(ax, xi, v, **true_marker, zorder=4)
                elif math.isinf(v):
                    infinity(xi, v, y_inf)
        _points(ax, [], [], **true_marker, label="$T_\\mathrm{true}$ (perfect identification)")
        if any_inf:
            _points(
                ax,
                [],
                [],
                marker=r"$\uparrow$",
                ms=9,
                color="black",
                label="infinite (no spread, e.g. no\nstructural scatter)",
            )
        if critical:
            level = max(critical.values())
            dofs_text = "/".join(
                sorted(
                    {
                        str(
                            len(document["cases"][c]["healthy"]["K_diag"])
                            + len(document["cases"][c]["damaged"]["K_diag"])
                            - 2
                        )
                        for c in critical
                    }
                )
            )
            text = f"$|T|$ at p = {significance:g}\n({level:.2f}, {dofs_text} dof)"
            for sign in (1, -1):  # the level's text in the legend once
                label = text if sign > 0 else None
                ax.axhline(sign * level, color="0.35", ls="--", lw=0.9, zorder=1, label=label)
        ax.axhline(0, color="black", lw=0.8)
        ax.set_xticks(groups, [f"$K_{{{i + 1}{i + 1}}}$" for i in range(dofs)])
        ax.set_xlabel("diagonal element of the identified stiffness matrix")
        ax.set_ylabel("test statistic $T$ (healthy vs damaged)")
        upper = (y_inf + 0.2 * span) if any_inf else top + 0.08 * span
        lower = bottom - 0.1 * span
        ax.set_ylim(lower, upper)
        ax.grid(True, axis="y", alpha=0.25)
        fig.legend(*ax.get_legend_handles_labels(), loc="outside right upper", frameon=False)
        damage = _damage_text(document.get("config"))
        ax.set_title(
            f"Damage test statistic per element and loop ({damage})"
            if damage
            else "Damage test statistic per element and loop"
        )
    return fig


# --------------------------------------------------------------------------- ERA stabilization


#: The modes of the stabilization diagram, as drawn: marker, size, colour, label, z-order.
_MODE_KINDS = {
    "loose": ("x", 4, "0.6", "not stable (noise / computational)", 2),
    "complex": ("o", 5.5, "#1f5fa8", "stable complex mode", 3),
    "real": ("^", 5.5, "#e76f51", "stable real (overdamped) mode", 3),
}


def era_stabilization_figure(example: dict) -> Figure:
    """Stabilization diagram (natural frequency per model order) and Hankel singular values.

    Left: for every model order, the natural frequency ``|s| / 2 pi`` of each
    identified mode; modes stable against the neighbouring order are filled,
    the others are small grey crosses, so the structural modes stand as
    vertical columns among scattered noise modes. Right: the Hankel singular
    values on a log scale with the minimal order ``2N`` marked.
    """

    dt = example["dt"]
    nyquist = 0.5 / dt
    true_order = example["true_order"]
    with styled():
        fig = new_figure(12.5, 5.4)
        left, right = fig.subplots(1, 2, width_ratios=[1.8, 1])
        modes = {kind: ([], []) for kind in _MODE_KINDS}  # kind -> (frequencies, orders)
        for key, eigenvalues in example["orders"].items():
            n = int(key)
            s = (
                np.array([complex(a, b) for a, b in eigenvalues])
                if eigenvalues
                else np.zeros(0, complex)
            )
            f = np.abs(s) / (2 * np.pi)
            real = np.abs(s.imag) <= 1e-9 * np.maximum(np.abs(s), 1e-300)
            for fi, ok, is_real in zip(f, example["matched"][key], real):
                target = modes[("real" if is_real else "complex") if ok else "loose"]
                target[0].append(fi)
                target[1].append(n)
        for fi in example.get("true_frequencies_hz") or []:
            left.axvline(fi, color="0.55", ls="--", lw=0.9, zorder=1)
        if example.get("true_frequencies_hz"):
            left.plot([], [], color="0.55", ls="--", lw=0.9, label="true natural frequencies")
        for kind, (marker, ms, color, label, zorder) in _MODE_KINDS.items():
            if (
                modes[kind][0] or kind != "real"
            ):  # real modes in the legend only when there are some
                _points(
                    left,
                    *modes[kind],
                    marker=marker,
                    ms=ms,
                    color=color,
                    label=label,
                    zorder=zorder,
                )
        left.axhline(
            true_order,
            color="#2a9d8f",
            lw=1.0,
            ls=":",
            zorder=1,
            label=f"minimal order 2N = {true_order}",
        )
        # heavily damped noise modes can have |s| far above Nyquist; they are left out of view
        frequencies = modes["complex"][0] + modes["real"][0] + modes["loose"][0]
        x_max = min(max([nyquist] + frequencies), 1.2 * nyquist) * 1.02
        beyond = sum(f > x_max for f in frequencies)
        left.set_xlim(0, x_max)
        all_orders = [int(k) for k in example["orders"]] or [true_order]
        left.set_ylim(min(all_orders) - 1, max(all_orders) + 1)
        left.set_xlabel("natural frequency $|s|/2\\pi$ (Hz)")
        left.set_ylabel("ERA model order")
        left.axvline(nyquist, color="black", lw=0.8)
        _offset_text(
            left,
            "Nyquist",
            (nyquist, max(all_orders) + 1),
            (-3, -3),
            ha="right",
            va="top",
            fontsize=8,
            rotation=90,
        )
        if beyond:
            left.set_xlabel(
                f"natural frequency $|s|/2\\pi$ (Hz)   [{beyond} mode(s) above {x_max:.2f} Hz not shown]"
            )
        left.grid(True, alpha=0.25)
        fig.legend(
            *left.get_legend_handles_labels(), loc="outside lower center", ncol=5, frameon=False
        )
        left.set_title("Stabilization diagram (stable = matched at the next order)")
        sv = np.asarray(example["singular_values"], float)
        shown = min(sv.size, max(all_orders) + 10)
        index = np.arange(1, shown + 1)
        right.semilogy(index, sv[:shown], marker="o", ms=3.5, color="0.45", lw=0.9)
        marker, ms, color = _MODE_KINDS["complex"][:3]  # the structural modes, as on the left
        right.semilogy(
            index[:true_order],
            sv[:true_order],
            ls="none",
            marker=marker,
            ms=ms,
            color=color,
            label=f"first {true_order} (structural)",
        )
        right.axvline(
            true_order + 0.5,
            color="#2a9d8f",
            ls=":",
            lw=1.2,
            label=f"minimal order 2N = {true_order}",
        )
        right.set_xlabel("index")
        right.set_ylabel("Hankel singular value")
        right.set_title("Hankel singular values")
        right.grid(True, which="both", alpha=0.25)
        right.legend(loc="lower left", framealpha=0.92)
        source = example.get("source")
        fig.suptitle(f"ERA on one trial{f' ({source})' if source else ''}", fontsize=12)
    return fig
