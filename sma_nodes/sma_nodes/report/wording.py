"""How the campaign report writes numbers and lists in its prose and tables."""

import math

__all__ = [
    "join_words",
    "t_text",
    "p_text",
    "percent_text",
    "mean_std_text",
    "fallbacks_text",
]


def join_words(items, word="and") -> str:
    """``a, b and c``: the items joined for a sentence."""
    items = list(items)
    if len(items) <= 1:
        return "".join(items)
    return ", ".join(items[:-1]) + f" {word} " + items[-1]


def t_text(value: float) -> str:
    """A test statistic to two decimals; ``n/a`` (no ground truth), ``inf`` or ``-inf``."""
    if math.isnan(value):  # T_true without a ground truth
        return "n/a"
    if not math.isfinite(value):
        return "inf" if value > 0 else "-inf"
    return f"{value:.2f}"


def p_text(value) -> str:
    """A p-value to four decimals, small ones in scientific notation; ``n/a`` if none."""
    if value is None:
        return "n/a"
    return f"{value:.4f}" if value >= 1e-3 else f"{value:.1e}"


def percent_text(fraction: float, digits: int = 2) -> str:
    """A signed percentage; absurd values (identification outliers) in scientific notation."""
    value = 100 * fraction
    return f"{value:+.{digits}f} %" if abs(value) < 1e4 else f"{value:+.1e} %"


def mean_std_text(values) -> str:
    """``mean (std)`` of a population's values, to four decimals (the sample std)."""
    return f"{values.mean():.4f} ({values.std(ddof=1):.4f})"


def fallbacks_text(result: dict) -> str:
    """``healthy/damaged``: how many trials of a case's two populations fell back."""
    return f"{result['healthy']['fallbacks']}/{result['damaged']['fallbacks']}"
