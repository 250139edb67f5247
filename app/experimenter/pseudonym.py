"""The one id a participant has outside the database: the export's pseudonym, e.g. "P00017".

It is their row id (stored), so the dashboard's lists and pages, its search, the erasure form and
every export name a person the same way.
"""

from __future__ import annotations

import re

PREFIX = "P"
DIGITS = 5
_PSEUDONYM = re.compile(rf"\s*[Pp](\d{{{DIGITS},18}})\s*")  # as written: P and 5 digits or more


def pseudonym_of(participant_key: int) -> str:
    """The pseudonym (the exports' participant_id) of the participant with this database key
    (their row id), e.g. 17 -> "P00017"."""
    return f"{PREFIX}{participant_key:0{DIGITS}d}"


def key_of_pseudonym(text: str) -> int | None:
    """The database key a pseudonym names ("P00017", "p00017" -> 17), or None if it is not one.
    Only the written form counts: "p17" or "17" may be part of an external id."""
    found = _PSEUDONYM.fullmatch(text)
    return int(found.group(1)) if found else None
