"""Why a participant's request is refused; the API maps each to its HTTP status."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any


class StepConflict(Exception):
    """The request is valid but not what the participant's current step allows (HTTP 409)."""


class SubmissionConflict(StepConflict):
    """A ranking or answer for a step already answered with something else: the stored one
    stays, and is sent back with the refusal (HTTP 409 with `stored`)."""

    def __init__(self, message: str, *, stored: Mapping[str, Any]) -> None:
        super().__init__(message)
        self.stored = dict(stored)


class InvalidAnswer(Exception):
    """The answer itself is malformed for this step (HTTP 422)."""


class EnrolmentRefused(Exception):
    """This link may not enrol anyone (HTTP 403), e.g. it lacks the required external id."""

    title = "This study link is incomplete"


class NotEnrolling(EnrolmentRefused):
    """The study takes nobody new now: paused, closed, or its quota is reached (HTTP 403)."""

    def __init__(self, message: str, *, title: str) -> None:
        super().__init__(message)
        self.title = title


class AlreadyStarted(Exception):
    """The link's external id has started the study in another browser (HTTP 409): only that
    browser resumes; nothing of the first participant is given away."""

    title = "This id has already started the study"


class ResumeLinkInvalid(Exception):
    """A resume link that is unknown, used or expired (HTTP 404)."""

    title = "This link does not work any more"
