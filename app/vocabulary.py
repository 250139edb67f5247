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


def ordinal(rank: int) -> str:
    """A rank as people write it, "1st", "2nd", "3rd", "4th", ... "11th", "21st": never a bare
    number, which reads like an object's label."""
    if rank < 1:
        raise ValueError(f"a rank is at least 1, got {rank}")
    suffix = "th" if 10 <= rank % 100 <= 20 else {1: "st", 2: "nd", 3: "rd"}.get(rank % 10, "th")
    return f"{rank}{suffix}"
