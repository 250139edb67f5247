"""The study's words, each defined once: participant statuses and kinds, block-order policies,
the experimenter's study states. StrEnums, so they compare equal to (and store as) their text."""

from __future__ import annotations

from enum import StrEnum


class ParticipantStatus(StrEnum):
    """Taking part ("in progress"), declined consent, or through to the completion code."""

    IN_PROGRESS = "in_progress"
    DECLINED = "declined"
    COMPLETED = "completed"


# Older words for a status, still understood where a researcher filters by status.
STATUS_ALIASES = {
    "active": ParticipantStatus.IN_PROGRESS,
    "in progress": ParticipantStatus.IN_PROGRESS,
}


def status_words(status: str) -> str:
    """A status as the pages write it ("in progress")."""
    return str(status).replace("_", " ")


class ParticipantKind(StrEnum):
    """Who a participant is: counterbalancing and the analysis count each kind apart."""

    LIVE = "live"
    PILOT = "pilot"
    SIMULATED = "simulated"


class BlockOrderPolicy(StrEnum):
    """How a participant's block order is chosen."""

    COUNTERBALANCED = "counterbalanced"  # the least-completed row of a cyclic Latin square
    FIXED = "fixed"  # the definition's order
    RANDOM = "random"  # a random permutation from the participant's seed


class StudyState(StrEnum):
    """Whether the study enrols: open; paused (people in progress finish); closed."""

    OPEN = "open"
    PAUSED = "paused"
    CLOSED = "closed"


def duration_words(seconds: float | None) -> str:
    """Seconds as "1 h 04 min", "12 min 05 s" or "42 s" ("–" for none)."""
    if seconds is None:
        return "–"
    total = int(round(seconds))
    hours, rest = divmod(total, 3600)
    minutes, secs = divmod(rest, 60)
    if hours:
        return f"{hours} h {minutes:02d} min"
    if minutes:
        return f"{minutes} min {secs:02d} s"
    return f"{secs} s"


def ordinal(rank: int) -> str:
    """A rank as people write it, "1st", "2nd", "3rd", "4th", ... "11th", "21st": never a bare
    number, which reads like an object's label."""
    if rank < 1:
        raise ValueError(f"a rank is at least 1, got {rank}")
    suffix = "th" if 10 <= rank % 100 <= 20 else {1: "st", 2: "nd", 3: "rd"}.get(rank % 10, "th")
    return f"{rank}{suffix}"
