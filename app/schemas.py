"""Request and response bodies of the REST API."""

from __future__ import annotations

from datetime import datetime
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, StringConstraints

MAX_URL_PARAMS = 20
MAX_URL_PARAM_NAME_LENGTH = 64
MAX_URL_PARAM_LENGTH = 200
# Request bodies: every field has its exact type (a ranking of "1", "2" is refused, not read
# as numbers), and unknown fields are errors.
REQUEST = ConfigDict(extra="forbid", strict=True)
# Bounds of the numbers a request may carry (far beyond any study; they keep every value within
# the database's integer columns).
MAX_TRIAL = 10_000
MAX_SECTION = 100
MAX_STEP = 100_000
MAX_OBJECT_ID = 2**31 - 1
ObjectId = Annotated[int, Field(ge=0, le=MAX_OBJECT_ID)]


def check_url_params(params: dict[str, str]) -> dict[str, str]:
    """The study link's parameters within the limits (the form's check; the API's schema
    states the same limits, so its errors name the parameter)."""
    if len(params) > MAX_URL_PARAMS:
        raise ValueError(f"the link has more than {MAX_URL_PARAMS} parameters ({len(params)})")
    if any(
        not 0 < len(name) <= MAX_URL_PARAM_NAME_LENGTH or len(value) > MAX_URL_PARAM_LENGTH
        for name, value in params.items()
    ):
        raise ValueError(  # (which one is not repeated back: the link is not ours)
            f"the link has a parameter with an empty or too long name (over "
            f"{MAX_URL_PARAM_NAME_LENGTH} characters) or value (over {MAX_URL_PARAM_LENGTH})"
        )
    return params


class ErrorItem(BaseModel):
    """One problem of a request: where (`loc`) and what (`msg`). The input is never echoed."""

    loc: list[str | int]
    msg: str
    type: str


class ErrorOut(BaseModel):
    """Every error response: a readable message, or a list of problems for a malformed body."""

    detail: str | list[ErrorItem]


class SubmissionConflictOut(ErrorOut):
    """A ranking or answer for a step already answered otherwise: what is stored is kept."""

    stored: dict[str, Any] | None = Field(
        default=None,
        description="The stored ranking or answer of that step (as the 200/201 body gives it).",
    )


SUBMISSION_CONFLICT: dict[int | str, dict[str, Any]] = {
    409: {
        "model": SubmissionConflictOut,
        "description": (
            "Valid, but not what the current step allows; for a step already answered (also "
            "with the same idempotency key and another body), the stored answer is in `stored`."
        ),
    }
}


def error_responses(*statuses: int) -> dict[int | str, dict[str, Any]]:
    """OpenAPI entries for these error statuses, all with the ErrorOut body."""
    descriptions = {
        400: "The request is malformed.",
        401: "Sign-in required.",
        403: "Not allowed for this link.",
        404: "Unknown participant token.",
        409: "Valid, but not what the participant's current step allows.",
        413: "The request body is larger than the limit.",
        422: "The body does not validate, or the answer is not valid for the step.",
        429: "Too many requests from this client; retry after the time in Retry-After.",
        503: "Busy or closed for now; nothing was stored and the request may be retried.",
    }
    return {code: {"model": ErrorOut, "description": descriptions[code]} for code in statuses}


UrlParamName = Annotated[str, StringConstraints(min_length=1, max_length=MAX_URL_PARAM_NAME_LENGTH)]
UrlParamValue = Annotated[str, StringConstraints(max_length=MAX_URL_PARAM_LENGTH)]


class EnrolRequest(BaseModel):
    model_config = REQUEST

    url_params: dict[UrlParamName, UrlParamValue] = Field(
        default_factory=dict,
        max_length=MAX_URL_PARAMS,
        description=(
            f"Recruitment parameters from the study link (kept verbatim; at most {MAX_URL_PARAMS}"
            f", names up to {MAX_URL_PARAM_NAME_LENGTH} and values up to {MAX_URL_PARAM_LENGTH}"
            " characters)."
        ),
    )
    resume_key: str | None = Field(
        default=None,
        min_length=16,
        max_length=128,
        pattern=r"^[A-Za-z0-9_-]+$",
        description=(
            "A secret of the client's choosing, sent again to resume by the link's external id "
            "(a retried enrolment); without it the resume cookie serves (a browser's)."
        ),
    )


class Enrolled(BaseModel):
    token: str
    study_url: str
    viewer_url: str


class PlayRequest(BaseModel):
    model_config = REQUEST

    trial: int = Field(
        ge=0, le=MAX_TRIAL, description="Trial position in the participant's schedule."
    )
    section: int = Field(ge=1, le=MAX_SECTION, description="Section number, counting from 1.")


IdempotencyKey = Field(
    default=None,
    min_length=8,
    max_length=64,
    pattern=r"^[A-Za-z0-9_-]+$",
    description="Chosen by the page per step; a retry with the same key is stored once.",
)
ClientTime = Field(
    default=None, ge=0, le=24 * 3600 * 1000, description="Time the page measured, if any."
)


class RankingRequest(BaseModel):
    model_config = REQUEST

    trial: int = Field(ge=0, le=MAX_TRIAL)
    section: int = Field(ge=1, le=MAX_SECTION)
    ranking: list[ObjectId] = Field(
        description="Object ids (integers), rank 1 (first guess) first; distinct, one per rank.",
        min_length=1,
        max_length=100,
    )
    client_response_time_ms: int | None = ClientTime
    idempotency_key: str | None = IdempotencyKey


class AnswerRequest(BaseModel):
    model_config = REQUEST

    step: int = Field(
        ge=0, le=MAX_STEP, description="Index of the step being answered (the current one)."
    )
    value: dict[str, Any] = Field(
        default_factory=dict,
        description=(
            "consent: {agree}; check: {webgl, width, height}; instructions: {}; "
            "question/demographics: {question id: answer}"
        ),
    )
    client_response_time_ms: int | None = ClientTime
    idempotency_key: str | None = IdempotencyKey


class AnswerOut(BaseModel):
    step: int
    kind: str
    value: dict[str, Any]
    submitted_at: datetime
    response_time_ms: int


class DraftRequest(BaseModel):
    model_config = REQUEST

    ranking: list[ObjectId | None] = Field(
        description="Object ids ranked so far, rank 1 first; null for a rank left empty (the "
        "ranks after it keep their numbers).",
        max_length=100,
    )


class RankingOut(BaseModel):
    model_config = ConfigDict(from_attributes=True)

    trial: int
    section: int
    ranking: list[int]
    submitted_at: datetime
    response_time_ms: int


class StepOut(BaseModel):
    index: int
    kind: str = Field(description="consent, check, instructions, play, rank, question, ...")
    trial: int | None
    section: int | None
    item: str | None


class ObjectOut(BaseModel):
    id: int
    label: str
    name: str
    color: str


class TrialOut(BaseModel):
    position: int
    is_practice: bool
    number: int = Field(description="1-based number among the analysed trials")
    objects: list[ObjectOut]


class ProgressOut(BaseModel):
    done: int
    total: int


class ParticipantState(BaseModel):
    token: str
    title: str = Field(description="The study's title, shown on every page")
    status: str = Field(description="in_progress, declined or completed")
    step: StepOut
    progress: ProgressOut
    n_trials: int
    n_sections: int
    ranking_size: int
    trial: TrialOut | None
    page: dict[str, Any] | None = Field(description="Texts and questions of the current step")
    playback: str = Field(description="idle, waiting_for_viewer or playing")
    viewers: int = Field(description="3D views of this participant currently attached")
    picks: list[list[int]] = Field(description="[sequence, object id] of recent 3D clicks")
    completed: bool


# -- The experimenter's API (/api/admin) ------------------------------------------------------


class AdminAnswerOut(BaseModel):
    step: int
    kind: str
    item: str | None
    value: dict[str, Any]
    submitted_at: datetime
    response_time_ms: int


class AdminPlayOut(BaseModel):
    section: int
    requested_at: datetime
    started_at: datetime | None
    ended_at: datetime | None


class AdminRankingOut(BaseModel):
    section: int
    ranking: list[int] = Field(description="Object ids, rank 1 first")
    submitted_at: datetime
    response_time_ms: int
    client_response_time_ms: int | None


class AdminTrialOut(BaseModel):
    position: int
    is_practice: bool
    block: str
    target_id: int
    planner: str
    plays: list[AdminPlayOut]
    rankings: list[AdminRankingOut]


class AdminParticipantOut(BaseModel):
    token: str
    kind: str = Field(description="live, pilot or simulated")
    status: str = Field(description="in_progress, declined or completed")
    external_id: str | None = Field(description='"PARAMETER:value", e.g. "PROLIFIC_PID:..."')
    block_order: list[str]
    seed: int
    study_hash: str
    url_params: dict[str, Any]
    step_index: int
    created_at: datetime
    completed_at: datetime | None
    last_seen_at: datetime | None
    excluded: bool
    exclusion_reason: str | None
    answers: list[AdminAnswerOut]
    trials: list[AdminTrialOut]


class AdminParticipantList(BaseModel):
    enrolled: int = Field(description="All participants")
    completed: int = Field(description="Participants who completed the study")
    total: int = Field(description="Participants in the list without paging (= enrolled)")
    offset: int
    limit: int
    participants: list[AdminParticipantOut] = Field(description="Newest first")


class FunnelOut(BaseModel):
    kind: str = Field(description='"all", live, pilot or simulated')
    enrolled: int
    consented: int
    declined: int
    online: int
    idle: int
    stalled: int
    completed: int
    excluded: int


class OrderBalanceOut(BaseModel):
    order: list[str]
    completed: int
    in_progress: int
    next_candidate: bool


class DurationsOut(BaseModel):
    n: int
    median_s: float | None
    q1_s: float | None
    q3_s: float | None


class DropOutOut(BaseModel):
    step_index: int
    words: str
    stalled: int
    declined: int


class OverviewOut(BaseModel):
    at: datetime
    funnels: list[FunnelOut]
    balance: list[OrderBalanceOut]
    block_order_policy: str
    durations: DurationsOut
    dropouts: list[DropOutOut]


class ReasonRequest(BaseModel):
    model_config = REQUEST

    reason: str = Field(min_length=1, max_length=500, description="Kept with the participant")


class ErasureOut(BaseModel):
    rows: dict[str, int] = Field(description="Rows deleted, per table")


class KindErasureOut(BaseModel):
    kind: str = Field(description="The kind of participant deleted (simulated)")
    deleted: int = Field(description="Participants deleted")
    rows: dict[str, int] = Field(description="Rows deleted, per table")


class ControlOut(BaseModel):
    state: str = Field(description="open, paused or closed")
    quota: int | None = Field(description="Live participants (completed + in progress) allowed")
    updated_at: datetime | None


class ControlRequest(BaseModel):
    model_config = REQUEST

    state: Literal["open", "paused", "closed"]
    quota: int | None = Field(default=None, ge=1, le=1_000_000)


class CompletersOut(BaseModel):
    external_ids: list[str] = Field(
        description="The platform ids (without the parameter name) of completed live "
        "participants, excluded ones left out, oldest completion first"
    )


class PlaybackOut(BaseModel):
    """How fast this server plays sections, and how much motion a participant watches."""

    playback_speed: float = Field(description="STUDY_PLAYBACK_SPEED: 1 is real time.")
    motion_seconds: float = Field(
        description="Seconds of motion one participant watches at real time (every section "
        "of every trial once, practice included)."
    )
    seconds_per_participant: float = Field(
        description="motion_seconds at this server's speed: the least a participant takes."
    )


class SignedLinksOut(BaseModel):
    """Signed links for pilots and simulated participants, and their link parameters."""

    pilot_url: str
    simulated_url: str
    pilot: dict[str, str] = Field(description="The link parameter of a pilot (e.g. for the API).")
    simulated: dict[str, str] = Field(description="The link parameter of a simulated participant.")
