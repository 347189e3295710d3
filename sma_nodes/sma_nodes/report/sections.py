"""The campaign report's sections: the results table, the set-up, the design, the
identification quality, the CBSI variants and the ERA example.
"""

import math

import numpy as np

from ..core.statistics.detection import element_name, has_truth
from .style import case_label
from .verdict import ALPHA
from .wording import (
    fallbacks_text,
    join_words,
    mean_std_text,
    p_text,
    percent_text,
    t_text,
)

__all__ = [
    "results_table_markdown",
    "setup_paragraph",
    "design_section",
    "quality_section",
    "cbsi_variants_section",
    "era_section",
]


def results_table_markdown(document: dict) -> str:
    """The results table of :func:`~sma_nodes.report.table.results_table`, in Markdown, plus the relative change."""
    lines = [
        "| case | element | healthy mean (std), N/m | damaged mean (std), N/m | change | T | "
        "T_true | p | fallbacks h/d |",
        "|---|---|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for case, result in document["cases"].items():
        healthy = np.asarray(result["healthy"]["K_diag"], float)
        damaged = np.asarray(result["damaged"]["K_diag"], float)
        for i in range(healthy.shape[1]):
            h, d = healthy[:, i], damaged[:, i]
            fallbacks = fallbacks_text(result) if i == 0 else ""
            T = "inf" if result["T"][i] is None else f"{result['T'][i]:.2f}"
            T_true = (
                "n/a"
                if not has_truth(result["healthy"], result["damaged"])
                else "inf"
                if result["T_true"][i] is None
                else f"{result['T_true'][i]:.2f}"
            )
            lines.append(
                f"| {case_label(case) if i == 0 else ''} | {element_name(i)} | {mean_std_text(h)} | "
                f"{mean_std_text(d)} | {percent_text((d.mean() - h.mean()) / h.mean())} "
                f"| {T} | {T_true} | {p_text(result['p'][i])} | {fallbacks} |"
            )
    return "\n".join(lines)


def _matrix_text(a, digits=4) -> str:
    """A matrix as right-aligned columns of ``digits`` decimals."""
    a = np.atleast_2d(np.asarray(a, float))
    cells = [[f"{v:.{digits}f}" for v in row] for row in a]
    width = max(len(c) for row in cells for c in row)
    return "\n".join("  ".join(c.rjust(width) for c in row) for row in cells)


def _matrix_block(title: str, a, digits=4) -> list:
    """Report lines: ``title``, then the matrix in a code block."""
    return [f"{title}", "", "```", _matrix_text(a, digits), "```", ""]


def design_section(document: dict) -> list:
    """The ``## Design`` lines; none if the campaign has no design.

    The averaged identified healthy open-loop model, and per SMA mode its gain, its targets
    and the loop it achieves.
    """
    design = document.get("design")
    if not design:
        return []
    config = document.get("config", {})
    gamma = config.get("control", {}).get("target_stiffness_fraction")
    population = design.get("population", {})
    used = len(population.get("K_diag", []))
    lines = ["## Design", ""]
    lines.append(
        f"Averaged identified healthy open-loop model, from {used} design trials "
        f"({population.get('fallbacks', 0)} fallbacks, {population.get('failed', 0)} failed); units kg, N s/m, N/m."
    )
    lines.append("")
    for name in ("M", "D", "K"):
        lines += _matrix_block(f"**{name}**", design[name])
    K = np.asarray(design["K"], float)
    D = np.asarray(design["D"], float)
    for mode, gain in design.get("gains", {}).items():
        achieved = design.get("achieved", {}).get(mode, {})
        lines += [f"### {case_label(mode)}", ""]
        shape = np.shape(gain)
        what = {
            "full_state": "F = [F1, F2] on [z; z']",
            "position": "F = F1 on z",
        }.get(mode, "on the layout's channels (and, compensated, on the last command u[k-1])")
        lines += _matrix_block(f"Gain {what} ({shape[0]} x {shape[1]}) of u = u_c - F y:", gain)
        for name, assigned in achieved.get("assigned", {}).items():
            lines += _matrix_block(
                f"Target {name}-bar on the DOFs {assigned['dofs']} (assignable block):",
                assigned["target"],
            )
        if "choice" in achieved:
            lines += [f"Designed: {achieved['choice']}.", ""]
        if gamma is not None and mode in ("full_state", "position"):
            lines += _matrix_block(f"Target stiffness gamma K (gamma = {gamma:g}), N/m:", gamma * K)
        if "K" in achieved:
            lines += _matrix_block(
                "Achieved effective stiffness of the sampled loop (identified exactly), N/m:",
                achieved["K"],
            )
        if mode == "full_state" and gamma is not None and "D" in achieved:
            lines += _matrix_block("Target damping sqrt(gamma) D, N s/m:", math.sqrt(gamma) * D)
        if "D" in achieved:
            lines += _matrix_block("Achieved effective damping, N s/m:", achieved["D"])
        if "M" in achieved:
            lines += _matrix_block("Achieved effective mass, kg:", achieved["M"])
        facts = []
        if "assignment_error" in achieved:
            facts.append(
                "assignment error max|achieved - target| / max|target| on the assigned blocks = "
                f"{achieved['assignment_error']:.2e}"
            )
        if achieved.get("spillover"):
            facts.append("entries the loop moves: " + "; ".join(achieved["spillover"]))
        if "stiffness_error" in achieved:
            facts.append(
                f"stiffness error max|K_achieved - gamma K| / max|gamma K| = {achieved['stiffness_error']:.2e}"
            )
        if mode == "full_state" and gamma is not None and "D" in achieved:
            target = math.sqrt(gamma) * D
            facts.append(
                "damping error max|D_achieved - sqrt(gamma) D| / max|sqrt(gamma) D| = "
                f"{np.abs(np.asarray(achieved['D']) - target).max() / np.abs(target).max():.2e}"
            )
        if "spectral_radius" in achieved:
            stable = "stable" if achieved["spectral_radius"] < 1 else "UNSTABLE"
            facts.append(
                f"spectral radius of the sampled closed loop = {achieved['spectral_radius']:.4f} ({stable})"
            )
        lines += [f"- {f}" for f in facts] + [""]
    return lines


def quality_section(document: dict) -> list:
    """The ``## Identification quality`` lines.

    Trials, fallbacks, failures and mean K error per population, the notes of the failed
    trials and the noise stds per case.
    """
    lines = [
        "## Identification quality",
        "",
        "Fallback: the two higher ERA orders did not confirm every mode, the unconfirmed minimal-order model was used. "
        "Failed: the trial could not be identified and is left out of the statistics. "
        "K error: mean over the identified trials of ||K_id - K_true||_F / ||K_true||_F (K_true: "
        "the true effective stiffness).",
        "",
        "| case | population | trials | identified | fallbacks | failed | mean K error |",
        "|---|---|---:|---:|---:|---:|---:|",
    ]
    populations = []
    if "population" in document.get("design", {}):
        populations.append(
            ("design (open loop)", "healthy design", document["design"]["population"])
        )
    for case, result in document["cases"].items():
        for pop in ("healthy", "damaged"):
            populations.append((case_label(case), pop, result[pop]))
    notes = {}
    for case, pop, summary in populations:
        trials = summary.get("trials", [])
        error = summary.get("K_error_mean")
        error_text = (
            "n/a"
            if error is None
            else (f"{100 * error:.3f} %" if error < 100 else f"{100 * error:.1e} %")
        )
        lines.append(
            f"| {case} | {pop} | {len(trials)} | {len(summary['K_diag'])} | {summary['fallbacks']} "
            f"| {summary['failed']} | {error_text} |"
        )
        for t in trials:
            if t.get("quality") == "failed" and t.get("note"):
                notes.setdefault(t["note"], []).append(f"{case} {pop} trial {t['trial']}")
    if notes:
        lines += ["", "Failed trials:", ""]
        lines += [f"- {note}: {join_words(where)}" for note, where in notes.items()]
    noise = {case: r["noise"] for case, r in document["cases"].items() if "noise" in r}
    if noise:
        lines += [
            "",
            "Absolute noise stds per case (measurement on [z; z'], process on each actuator):",
            "",
        ]
        for case, n in noise.items():
            meas = ", ".join(f"{v:.2e}" for v in n.get("measurement_std", []))
            proc = ", ".join(f"{v:.2e}" for v in n.get("process_std", []))
            lines.append(f"- {case_label(case)}: measurement [{meas}], process [{proc}]")
    return lines + [""]


def cbsi_variants_section(document: dict) -> list:
    """What K11 does in each closed-loop case under each CBSI variant (same ERA models)."""
    used = document.get("config", {}).get("identification", {}).get("cbsi", "general")
    lines = []
    for case, result in document["cases"].items():
        variants = result.get("cbsi_variants")
        if case == "open_loop" or not variants:
            continue
        parts = []
        truth = (
            f"{np.asarray(result['healthy']['K_diag_true'], float)[:, 0].mean():.4f}"
            if has_truth(result["healthy"])
            else "n/a"
        )
        for name, stats in variants.items():
            healthy = np.asarray(result["healthy"]["K_diag_by_cbsi"][name], float)[:, 0]
            damaged = np.asarray(result["damaged"]["K_diag_by_cbsi"][name], float)[:, 0]
            T, p = stats["T"][0], stats["p"][0]
            signed = math.inf if T is None else T
            does = "changes significantly" if p < ALPHA else "is unchanged"
            change = percent_text((damaged.mean() - healthy.mean()) / healthy.mean())
            label = f"{name} (used)" if name == used else name
            parts.append(
                f"{label}: K11 {does} (T = {t_text(signed)}, "
                f"p = {p_text(p)}, healthy mean {healthy.mean():.4f} N/m against a true "
                f"{truth}, damaged mean change {change})"
            )
        missing = [
            name for name in result["healthy"].get("K_diag_by_cbsi", {}) if name not in variants
        ]
        if missing:
            parts.append(
                f"{join_words(missing)}: fewer than two trials per population were extracted"
            )
        lines.append(f"- **{case_label(case)}**: " + "; ".join(parts) + ".")
    if not lines:
        return []
    return (
        [
            "## K11 under each CBSI variant",
            "",
            "The same ERA model of every trial, turned into M, D, K by the general CBSI (any "
            "damping) and by the classical normal-mode CBSI (proportional damping assumed). The "
            "damage does not act on K11, so a significant K11 change is the variant's misreading "
            "of the loop's damping.",
            "",
        ]
        + lines
        + [""]
    )


def setup_paragraph(document: dict) -> str:
    """The set-up in one paragraph; empty if the document has no config.

    Structure, sensors, trials, damage, SMA target and identification settings, and the
    campaign's wall time.
    """
    c = document.get("config")
    if not c:
        return ""
    s, sensors, trial, damage, control, ident = (
        c.get(k, {})
        for k in ("structure", "sensors", "trial", "damage", "control", "identification")
    )
    parts = [
        f"{s.get('dofs')}-DOF grounded chain, masses {s.get('mass')} kg, springs {s.get('stiffness')} N/m "
        + (
            "(one fixed structure, no scatter)"
            if s.get("scatter") == "fixed"
            else f"(per-trial scatter, std {s.get('stiffness_std')} N/m)"
        )
        + f", D = {s.get('damping_alpha')} M + {s.get('damping_beta')} K",
        f"sampled at {sensors.get('rate_hz')} Hz, measurement noise {100 * sensors.get('measurement_noise', 0):g} % "
        f"({sensors.get('noise_reference')}), process noise {100 * sensors.get('process_noise', 0):g} %",
        f"{trial.get('trials')} trials of {trial.get('samples')} samples per population, seed {trial.get('seed')}",
        f"damage: {100 * damage.get('fraction', 0):g} % loss of spring {damage.get('spring')}",
        f"SMA target gamma = {control.get('target_stiffness_fraction')}",
        f"OKID p = {ident.get('observer_order')}, ERA {ident.get('hankel_rows')}x{ident.get('hankel_cols')} blocks, "
        f"method {ident.get('era_method')}, validation orders {ident.get('validation_orders')}",
    ]
    text = "Setup: " + "; ".join(parts) + "."
    if "wall_time_s" in document:
        text += f" Campaign wall time {document['wall_time_s']:.1f} s."
    return text


def era_section(example: dict, link: str) -> list:
    """The ERA stabilization lines of one trial's ``example``, with the diagram at ``link``."""
    orders = sorted(int(k) for k in example["orders"])
    true_order = example["true_order"]
    sv = example["singular_values"]
    lines = ["### ERA stabilization (one trial)", ""]
    source = example.get("source")
    text = (
        f"ERA realizations of order {orders[0]} to {orders[-1]} from one Hankel "
        f"SVD{f' of {source}' if source else ''}. "
        "A mode is stable (filled) when it is matched at the next order (kind, eigenvalue, MAC, "
        "residue, as in the robust ERA)."
    )
    if len(sv) > true_order:
        text += (
            " The Hankel singular values drop by a factor "
            f"{sv[true_order - 1] / sv[true_order]:.3g} after the minimal order {true_order}."
        )
    truth = example.get("true_frequencies_hz")
    if truth:
        text += " True natural frequencies: " + ", ".join(f"{f:.4f} Hz" for f in truth) + "."
    lines += [text, "", f"![ERA stabilization diagram]({link})", ""]
    return lines
