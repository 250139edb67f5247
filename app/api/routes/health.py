"""Operations: a health check for load balancers, container runtimes and monitoring."""

from __future__ import annotations

from fastapi import APIRouter, status
from fastapi.responses import JSONResponse
from pydantic import BaseModel, Field
from sqlalchemy import text
from sqlalchemy.exc import SQLAlchemyError

from app.api.deps import DatabaseDep, RuntimeDep
from app.core.db import DatabaseBusy

router = APIRouter(tags=["operations"])


class Health(BaseModel):
    status: str
    database: str
    study_hash: str = Field(
        description="Content hash of the study definition served (as stamped on participants)"
    )


@router.get(
    "/healthz",
    response_model=Health,
    responses={503: {"model": Health, "description": "The database cannot be reached."}},
)
async def healthz(db: DatabaseDep, runtime: RuntimeDep) -> Health | JSONResponse:
    """200 while the server can read its database, 503 otherwise; and which study it serves."""
    study_hash = runtime.definition.hash

    def check() -> None:
        with db.read() as session:
            session.execute(text("SELECT 1"))

    try:
        await db.run(check)
    except (SQLAlchemyError, DatabaseBusy) as exc:
        body = Health(status="unavailable", database=type(exc).__name__, study_hash=study_hash)
        return JSONResponse(body.model_dump(), status_code=status.HTTP_503_SERVICE_UNAVAILABLE)
    return Health(status="ok", database="ok", study_hash=study_hash)
