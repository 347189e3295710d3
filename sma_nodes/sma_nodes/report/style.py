"""The one look of every report figure: case names and colours, fonts, size and PNG output.

Serves the campaign figures (:mod:`.figures`), the sweep report
(:mod:`.sweep`) and the POD report (:mod:`.pod`). Figures are drawn inside
:func:`styled` on a :func:`new_figure` (Agg canvas, no pyplot, no global
state) and written by :func:`save_figure`.
"""

from pathlib import Path

from matplotlib.figure import Figure

__all__ = [
    "CASE_LABELS",
    "CASE_COLORS",
    "HEALTHY_COLOR",
    "DAMAGED_COLOR",
    "DPI",
    "STYLE",
    "case_label",
    "case_color",
    "styled",
    "new_figure",
    "save_figure",
]

CASE_LABELS = {
    "open_loop": "Open loop",
    "full_state": "Full-state SMA",
    "position": "Position SMA",
    "every_channel": "SMA on every channel",
    "displacement_channels": "SMA on the displacement channels",
}
CASE_COLORS = {
    "open_loop": "#6c757d",
    "full_state": "#2a9d8f",
    "position": "#e76f51",
    "every_channel": "#264653",
    "displacement_channels": "#e9c46a",
}
HEALTHY_COLOR, DAMAGED_COLOR = "#1f5fa8", "#c0392b"
DPI = 150
#: matplotlib rc settings of every report figure
STYLE = {
    "font.size": 10,
    "axes.titlesize": 11,
    "axes.labelsize": 10,
    "legend.fontsize": 9,
    "xtick.labelsize": 9,
    "ytick.labelsize": 9,
}


def case_label(case: str) -> str:
    """The reader's name of a feedback case (``full_state`` -> ``Full-state SMA``)."""
    return CASE_LABELS.get(case, case.replace("_", " "))


def case_color(case: str, index: int = 0) -> str:
    """The colour of a case; an unknown case gets matplotlib's ``C<index>``."""
    return CASE_COLORS.get(case, f"C{index}")


def styled():
    """A context in which figures are drawn in the report style."""
    import matplotlib

    return matplotlib.rc_context(STYLE)


def new_figure(width: float, height: float) -> Figure:
    """An empty report figure of ``width`` x ``height`` inches (constrained layout)."""
    with styled():
        return Figure(figsize=(width, height), dpi=DPI, layout="constrained")


def save_figure(fig: Figure, path) -> Path:
    """Write ``fig`` as a PNG (parent directories created) and return the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=DPI, format="png", facecolor="white")
    return path
