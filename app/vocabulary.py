"""The study's words, each defined once: participant statuses, activities and kinds, step kinds,
event kinds, playback states and milestones, block-order policies, the experimenter's study
states. StrEnums, so they compare equal to (and store as) their text."""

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


class Activity(StrEnum):
    """How recently a participant in progress was seen (by their page's last poll)."""

    ONLINE = "online"
    IDLE = "idle"
    STALLED = "stalled"


class StepKind(StrEnum):
    """What a step of the participant's sequence is (stored as an answer's kind), and what
    page their state reports: DECLINED is the page after declining consent, in no sequence."""

    CONSENT = "consent"
    CHECK = "check"  # WebGL and window size
    INSTRUCTIONS = "instructions"
    PLAY = "play"  # watch a section of a trial's motion
    RANK = "rank"  # rank the objects after a section
    QUESTION = "question"
    DEMOGRAPHICS = "demographics"
    DONE = "done"
    DECLINED = "declined"


class EventKind(StrEnum):
    """What happened to a participant, as their event log (and the events export) names it."""

    ENROLLED = "enrolled"
    RESUMED_BY_LINK = "resumed_by_link"
    RESUMED_BY_EXPERIMENTER_LINK = "resumed_by_experimenter_link"
    RESUME_LINK_MADE = "resume_link_made"
    DECLINED = "declined"
    COMPLETED = "completed"
    EXCLUDED = "excluded"
    INCLUDED = "included"
    PLAYBACK_REQUESTED = "playback_requested"
    PLAYBACK_STARTED = "playback_started"
    PLAYBACK_ENDED = "playback_ended"
    PLAYBACK_ABORTED = "playback_aborted"
    PLAYBACK_INTERRUPTED = "playback_interrupted"
    VIEWER_ATTACHED = "viewer_attached"
    VIEWER_DETACHED = "viewer_detached"
    OBJECT_CLICKED = "object_clicked"
    CAMERA_CHANGED = "camera_changed"


class MilestoneKind(StrEnum):
    """What the player reports of a section it plays: started, ended, or aborted."""

    STARTED = "started"
    ENDED = "ended"
    ABORTED = "aborted"


# The event each milestone is logged as.
MILESTONE_EVENTS = {
    MilestoneKind.STARTED: EventKind.PLAYBACK_STARTED,
    MilestoneKind.ENDED: EventKind.PLAYBACK_ENDED,
    MilestoneKind.ABORTED: EventKind.PLAYBACK_ABORTED,
}


class PlaybackState(StrEnum):
    """What the participant's 3D view is doing at a play step, as the page's state reports it."""

    IDLE = "idle"  # not requested (or cleared by a restart): the page offers Play
    WAITING_FOR_VIEWER = "waiting_for_viewer"
    PLAYING = "playing"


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
