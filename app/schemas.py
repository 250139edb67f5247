"""Request and response bodies of the REST API."""

from __future__ import annotations

from datetime import datetime
from typing import Any

from pydantic import BaseModel, ConfigDict, Field

MAX_URL_PARAMS = 20
MAX_URL_PARAM_LENGTH = 200


class EnrolRequest(BaseModel):
    model_config = ConfigDict(extra="forbid")

    url_params: dict[str, str] = Field(
        default_factory=dict,
        description="Recruitment parameters from the study link (kept verbatim).",
        max_length=MAX_URL_PARAMS,
    )


class Enrolled(BaseModel):
    token: str
    study_url: str
    viewer_url: str


class PlayRequest(BaseModel):
    model_config = ConfigDict(extra="forbid")

    trial: int = Field(ge=0, description="Trial position in the participant's schedule.")
    section: int = Field(ge=1, description="Section number, counting from 1.")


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
    model_config = ConfigDict(extra="forbid")

    trial: int = Field(ge=0)
    section: int = Field(ge=1)
    ranking: list[int] = Field(
        description="Object ids, rank 1 (first guess) first; distinct, one per rank."
    )
    client_response_time_ms: int | None = ClientTime
    idempotency_key: str | None = IdempotencyKey


class AnswerRequest(BaseModel):
    model_config = ConfigDict(extra="forbid")

    step: int = Field(ge=0, description="Index of the step being answered (the current one).")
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
    model_config = ConfigDict(extra="forbid")

    ranking: list[int] = Field(description="Object ids ranked so far, rank 1 first.")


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
    status: str = Field(description="active, declined or completed")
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
