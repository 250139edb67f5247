"""Request and response bodies of the REST API."""

from __future__ import annotations

from datetime import datetime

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


class RankingRequest(BaseModel):
    model_config = ConfigDict(extra="forbid")

    trial: int = Field(ge=0)
    section: int = Field(ge=1)
    ranking: list[int] = Field(
        description="Object ids, rank 1 (first guess) first; distinct, one per rank."
    )
    client_response_time_ms: int | None = Field(
        default=None, ge=0, le=24 * 3600 * 1000, description="Time the page measured, if any."
    )


class RankingOut(BaseModel):
    model_config = ConfigDict(from_attributes=True)

    trial: int
    section: int
    ranking: list[int]
    submitted_at: datetime
    response_time_ms: int


class StepOut(BaseModel):
    kind: str
    trial: int | None
    section: int | None


class ObjectOut(BaseModel):
    id: int
    label: str
    color: str


class TrialOut(BaseModel):
    position: int
    objects: list[ObjectOut]


class ProgressOut(BaseModel):
    done: int
    total: int


class ParticipantState(BaseModel):
    token: str
    step: StepOut
    progress: ProgressOut
    n_trials: int
    n_sections: int
    ranking_size: int
    trial: TrialOut | None
    playback: str = Field(description="idle, waiting_for_viewer or playing")
    viewers: int = Field(description="3D views of this participant currently attached")
    completed: bool
