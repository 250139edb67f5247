"""Experimenter API (HTTP Basic, user 'admin'): participants, schedules, plays and rankings."""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter

from app import crud
from app.api.deps import AdminDep, DatabaseDep
from app.models import Answer, Participant
from app.schemas import error_responses

router = APIRouter(
    prefix="/api/admin",
    tags=["admin"],
    dependencies=[AdminDep],
    responses=error_responses(401, 503),
)


def _iso(value: Any) -> str | None:
    return value.isoformat() if value is not None else None


def participant_record(participant: Participant, answers: list[Answer]) -> dict[str, Any]:
    """A participant with their schedule, playbacks, rankings and answers as plain data."""
    return {
        "token": participant.token,
        "kind": participant.kind,
        "status": participant.status,
        "external_id": participant.external_id,
        "block_order": participant.block_order,
        "seed": participant.seed,
        "study_hash": participant.study_hash,
        "url_params": participant.url_params,
        "step_index": participant.step_index,
        "created_at": _iso(participant.created_at),
        "completed_at": _iso(participant.completed_at),
        "answers": [
            {
                "step": a.step_index,
                "kind": a.kind,
                "item": a.item,
                "value": a.value,
                "submitted_at": _iso(a.submitted_at),
                "response_time_ms": a.response_time_ms,
            }
            for a in answers
        ],
        "trials": [
            {
                "position": trial.position,
                "is_practice": trial.is_practice,
                "block": trial.block,
                "target_id": trial.target_id,
                "planner": trial.planner,
                "plays": [
                    {
                        "section": play.section,
                        "requested_at": _iso(play.requested_at),
                        "started_at": _iso(play.started_at),
                        "ended_at": _iso(play.ended_at),
                    }
                    for play in trial.plays
                ],
                "rankings": [
                    {
                        "section": r.section,
                        "ranking": r.ranking,
                        "submitted_at": _iso(r.submitted_at),
                        "response_time_ms": r.response_time_ms,
                        "client_response_time_ms": r.client_response_time_ms,
                    }
                    for r in trial.rankings
                ],
            }
            for trial in participant.trials
        ],
    }


@router.get("/participants")
def list_participants(db: DatabaseDep) -> dict[str, Any]:
    """Every participant, newest first, with counts of enrolled and completed."""
    with db.read() as session:
        enrolled, completed = crud.count_participants(session)
        return {
            "enrolled": enrolled,
            "completed": completed,
            "participants": [
                participant_record(p, crud.list_answers(session, participant_id=p.id))
                for p in crud.list_participants(session)
            ],
        }
