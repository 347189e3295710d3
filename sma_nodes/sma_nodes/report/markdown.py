"""The Markdown report of a campaign: :func:`write_report` writes the PNG figures of
:mod:`.figures` and ``report.md`` (the verdict of :mod:`.verdict` and the sections of
:mod:`.sections`) into a directory.
"""

from pathlib import Path

from ..core.statistics.detection import has_truth
from .figures import era_stabilization_figure, k_diag_figure, t_statistics_figure
from .sections import (
    cbsi_variants_section,
    design_section,
    era_section,
    quality_section,
    results_table_markdown,
    setup_paragraph,
)
from .style import case_label, save_figure
from .verdict import ALPHA, NO_TRUTH, verdict_markdown

__all__ = ["report_markdown", "write_report"]


def _without_truth(document: dict) -> bool:
    """Whether some case of ``document`` has no ground truth (its T_true, K error are n/a)."""
    return not all(
        has_truth(result["healthy"], result["damaged"]) for result in document["cases"].values()
    )


def report_markdown(document: dict, figures: dict, era_example=None) -> str:
    """The text of ``report.md``; ``figures`` maps figure keys to relative links."""
    lines = ["# SMA damage identification: campaign report", ""]
    setup = setup_paragraph(document)
    if setup:
        lines += [setup, ""]
    lines += [verdict_markdown(document), ""]
    lines += cbsi_variants_section(document)
    lines += [
        "## Results",
        "",
        "Identified stiffness diagonal, healthy and damaged populations; T > 0 means a lower damaged mean. "
        "T_true is the same statistic on the true effective stiffness (perfect identification); inf: no spread"
        + (f"; {NO_TRUTH}." if _without_truth(document) else "."),
        "",
    ]
    lines += [results_table_markdown(document), ""]
    lines += ["## Figures", ""]
    for case in document["cases"]:
        key = f"k_diag_{case}"
        if key in figures:
            lines += [
                f"### {case_label(case)}: identified diagonal stiffness",
                "",
                f"![{case_label(case)}: identified K_ii per trial]({figures[key]})",
                "",
            ]
    if "t_statistics" in figures:
        lines += [
            "### Test statistic per element",
            "",
            f"Bars: T of the identified stiffness; diamonds: T_true; dashed: |T| of a two-sided p = {ALPHA}.",
            "",
            f"![T per element and case]({figures['t_statistics']})",
            "",
        ]
    if era_example is not None and "era_stabilization" in figures:
        lines += era_section(era_example, figures["era_stabilization"])
    lines += design_section(document)
    lines += quality_section(document)
    return "\n".join(lines).rstrip() + "\n"


def write_report(document: dict, out_dir, era_example=None) -> dict:
    """Write the figures and ``report.md`` of a results document into ``out_dir``.

    Parameters
    ----------
    document : dict
        The ``results.json`` document of :func:`~sma_nodes.core.experiment.offline_campaign.run_campaign`.
    out_dir : path
        Created if missing.
    era_example : dict, optional
        From :func:`~sma_nodes.core.identification.stabilization.era_example_from_record`; the
        stabilization diagram is skipped without it.

    Returns
    -------
    dict of str to Path
        ``k_diag_<case>``, ``t_statistics``, ``era_stabilization`` (if
        drawn) and ``report``.
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    files = {}
    for case in document["cases"]:
        files[f"k_diag_{case}"] = save_figure(
            k_diag_figure(document, case), out_dir / f"k_diag_{case}.png"
        )
    files["t_statistics"] = save_figure(t_statistics_figure(document), out_dir / "t_statistics.png")
    if era_example is not None:
        files["era_stabilization"] = save_figure(
            era_stabilization_figure(era_example), out_dir / "era_stabilization.png"
        )
    text = report_markdown(document, {key: path.name for key, path in files.items()}, era_example)
    report = out_dir / "report.md"
    report.write_text(text)
    files["report"] = report
    return files
