"""Numbers as the analysis tables show them (Jinja filters num and pvalue; planner and term
name planners by their display names)."""

from __future__ import annotations

import math
from typing import Any

from app.experimenter.labels import planner_label, term_label


def fmt_number(value: Any, digits: int = 3) -> str:
    """A number with `digits` decimals, "–" for NaN or None."""
    if value is None:
        return "–"
    try:
        number = float(value)
    except (TypeError, ValueError):
        return str(value)
    if math.isnan(number):
        return "–"
    return f"{number:.{digits}f}"


def fmt_p(value: Any) -> str:
    """A p-value: 4 decimals, or "< 0.0001" style scientific for small ones; "–" for NaN."""
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "–"
    p = float(value)
    return f"{p:.4f}" if p >= 1e-4 else f"{p:.1e}"


FILTERS = {"num": fmt_number, "pvalue": fmt_p, "planner": planner_label, "term": term_label}
