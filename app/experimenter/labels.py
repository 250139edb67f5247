"""Planner names as pages, reports and figures show them (the registry's display names).

The data and the exports keep the planners' ids ("potential_field"); everything a person reads
shows ``planners.planner_name`` ("Potential field (entropy-scaled)").
"""

from __future__ import annotations

import re
from typing import Any

from planners import planner_name

PAIR = " vs "


def planner_label(value: Any) -> str:
    """The display name of a planner id, or of each id of an "a vs b" pair; "all" and ids the
    registry does not know stay as they are."""
    return PAIR.join(planner_name(part) for part in str(value).split(PAIR))


def effect_sentence(block: str | None = None, planner: str | None = None) -> str:
    """The effect's sign in one sentence, naming the first block (H1) and the study's
    first-listed planner (H2) when given."""
    named = [f"{block} in H1"] if block else []
    if planner:
        named.append(f"{planner_name(planner)}, the study's first-listed planner, in H2")
    who = f" ({'; '.join(named)})" if named else ""
    return (
        f"Effect: rank-biserial correlation, positive when the first-named condition{who} has "
        "the higher values: worse guesses for the score and the first rank, better ones for "
        "top-1 accuracy."
    )


_TERM = re.compile(r"^C\((\w+)\)\[T\.(.+)\]$")


def term_label(term: Any) -> str:
    """A model term as a reader reads it: "C(planner)[T.bodden]:C(block)[T.cluttered]" ->
    "planner Bodden et al. × block cluttered" (other terms, e.g. "Intercept", as they are)."""
    parts = []
    for part in str(term).split(":"):
        found = _TERM.match(part)
        if found is None:
            parts.append(part)
            continue
        factor, level = found.groups()
        parts.append(f"{factor} {planner_name(level) if factor == 'planner' else level}")
    return " × ".join(parts)
