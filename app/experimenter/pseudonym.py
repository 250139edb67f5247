"""The one id a participant has outside the database: the export's pseudonym, e.g. "P00017".

It is their row id (stored, never reused on PostgreSQL; see README "Getting the data out"), so the
dashboard's lists and pages, its search and every export name a person the same way.
"""

from __future__ import annotations

import re

PREFIX = "P"
DIGITS = 5
_PSEUDONYM = re.compile(r"\s*[Pp]0*(\d{1,18})\s*")


def participant_id(number: int) -> str:
    """The pseudonym of the participant with this row id, e.g. 17 -> "P00017"."""
    return f"{PREFIX}{number:0{DIGITS}d}"


def row_id(text: str) -> int | None:
    """The row id a pseudonym names ("P00017", "p17", "P17" -> 17), or None if it is not one.
    A bare number is not taken as a pseudonym (it may be part of an external id)."""
    found = _PSEUDONYM.fullmatch(text)
    return int(found.group(1)) if found else None
