"""The results table, in the style of the paper's Figs. 1 and 2."""

import numpy as np

from ..core.statistics.detection import element_name, has_truth
from .wording import fallbacks_text, mean_std_text

__all__ = ["results_table"]


def _fmt(value, width=8, digits=2):
    if value is None:
        return f"{'inf':>{width}}"
    return f"{value:>{width}.{digits}f}"


def results_table(document: dict) -> str:
    """Mean (std) of each identified K_ii, healthy and damaged, with T, T_true and p."""
    lines = [
        f"{'case':<11} {'elem':<5} {'healthy mean (std)':>20} {'damaged mean (std)':>20} {'T':>8} "
        f"{'T_true':>8} {'p':>8}  fallbacks h/d",
    ]
    for case, result in document["cases"].items():
        truth = has_truth(result["healthy"], result["damaged"])
        healthy = np.asarray(result["healthy"]["K_diag"])
        damaged = np.asarray(result["damaged"]["K_diag"])
        for i in range(healthy.shape[1]):
            h, d = mean_std_text(healthy[:, i]), mean_std_text(damaged[:, i])
            fallbacks = fallbacks_text(result) if i == 0 else ""
            # n/a: no ground truth from this rig
            T_true = _fmt(result["T_true"][i]) if truth else f"{'n/a':>8}"
            lines.append(
                f"{case if i == 0 else '':<11} {element_name(i):<5} {h:>20} {d:>20} "
                f"{_fmt(result['T'][i])} {T_true} {_fmt(result['p'][i], digits=4)}  {fallbacks}"
            )
    return "\n".join(lines)
