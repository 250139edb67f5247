"""How every error reaches the client: one status per refusal, on every router.

The API answers JSON {"detail": ...} with a readable message and nothing echoed back; the
dashboard's forms and links get a page that says what went wrong, with the same status.
"""

from __future__ import annotations

import logging
from typing import Any
from urllib.parse import urlencode

from fastapi import FastAPI, Request
from fastapi.exception_handlers import http_exception_handler
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse, RedirectResponse, Response
from pydantic_core import to_jsonable_python
from starlette.exceptions import HTTPException as StarletteHTTPException

from app.api.deps import SignInRequired, services_of, signed_in
from app.api.templating import render
from app.core.db import DatabaseBusy
from app.experimenter.actions import ActionRefused, ParticipantNotFound
from app.study.errors import (
    AlreadyStarted,
    EnrolmentRefused,
    InvalidAnswer,
    ResumeLinkInvalid,
    StepConflict,
    SubmissionConflict,
)

log = logging.getLogger(__name__)

BUSY_RETRY_AFTER_S = 1
DASHBOARD_PREFIX = "/admin/"
# The domain's refusals, whose messages are written for the person who asked, and their
# statuses. A subclass not listed takes its nearest listed base's.
REFUSALS: dict[type[Exception], int] = {
    StepConflict: 409,
    AlreadyStarted: 409,
    ResumeLinkInvalid: 404,
    InvalidAnswer: 422,
    EnrolmentRefused: 403,
    ActionRefused: 409,
    ParticipantNotFound: 404,
}

# Where a problem is: the request's parts, then the API's own field names. Any other name in a
# location is one the client sent (a link parameter, an unknown field) and is not repeated back.
REQUEST_PARTS = frozenset({"body", "query", "path", "header", "cookie"})
SENT_NAME = "(a name in the request)"


def refusal_status(exc: Exception) -> int:
    """The HTTP status of a refusal: its own class's in REFUSALS, else its nearest base's."""
    return next(REFUSALS[kind] for kind in type(exc).__mro__ if kind in REFUSALS)


def schema_names(app: FastAPI) -> frozenset[str]:
    """Every field and parameter name of the API's OpenAPI schema."""
    schema = app.openapi()
    names = set(REQUEST_PARTS)
    for component in schema.get("components", {}).get("schemas", {}).values():
        names.update(component.get("properties", {}))
    for operations in schema.get("paths", {}).values():
        for operation in operations.values():
            names.update(p["name"] for p in operation.get("parameters", []) if "name" in p)
    return frozenset(names)


def _problems(exc: RequestValidationError, known: frozenset[str]) -> list[dict[str, Any]]:
    """Pydantic's errors without the input (and its context), which may be megabytes long, and
    without any name the client chose."""
    return [
        {
            "loc": [
                part if isinstance(part, int) else str(part) if str(part) in known else SENT_NAME
                for part in error["loc"]
            ],
            "msg": str(error["msg"])[:300],
            "type": str(error["type"]),
        }
        for error in exc.errors()[:20]
    ]


def _is_dashboard_page(request: Request) -> bool:
    return request.url.path.startswith(DASHBOARD_PREFIX) and request.method in ("GET", "POST")


async def _problem_page(request: Request, *, message: str, status_code: int) -> Response:
    """The dashboard's page for a refused form or link, with a way back."""
    path = request.url.path
    back = "/admin" if request.method == "GET" else path.rsplit("/", 1)[0] or "/admin"
    services = services_of(request)
    session = await signed_in(request, services.signer, services.db)
    return render(
        request,
        "problem.html",
        session=session,
        heading="That did not work",
        message=message,
        back=request.headers.get("referer") or back,
        status_code=status_code,
    )


def add_error_handlers(app: FastAPI) -> None:
    """Every error is a readable message with its status, and nothing echoed back."""

    known: list[frozenset[str]] = []  # the schema's names, read at the first malformed request

    @app.exception_handler(RequestValidationError)
    async def _malformed(_request: Request, exc: RequestValidationError) -> JSONResponse:
        if not known:
            known.append(schema_names(app))
        return JSONResponse({"detail": _problems(exc, known[0])}, status_code=422)

    async def _refused(request: Request, exc: Exception) -> Response:
        code = refusal_status(exc)
        if _is_dashboard_page(request):
            return await _problem_page(request, message=str(exc), status_code=code)
        body: dict[str, Any] = {"detail": str(exc)}
        if isinstance(exc, SubmissionConflict):  # what the server kept for that step
            body["stored"] = to_jsonable_python(exc.stored)  # as the 200 body gives it
        return JSONResponse(body, status_code=code)

    for refusal in REFUSALS:
        app.add_exception_handler(refusal, _refused)

    @app.exception_handler(StarletteHTTPException)
    async def _http_error(request: Request, exc: StarletteHTTPException) -> Response:
        if _is_dashboard_page(request):
            return await _problem_page(
                request, message=str(exc.detail), status_code=exc.status_code
            )
        return await http_exception_handler(request, exc)

    @app.exception_handler(SignInRequired)
    async def _sign_in(_request: Request, exc: SignInRequired) -> RedirectResponse:
        return RedirectResponse(
            f"/admin/login?{urlencode({'next': exc.next_path})}",
            status_code=303,
            headers={"Cache-Control": "no-store"},
        )

    @app.exception_handler(DatabaseBusy)
    async def _busy(_request: Request, exc: DatabaseBusy) -> JSONResponse:
        log.warning("database busy, request refused for a retry: %s", exc)
        return JSONResponse(
            {"detail": "the study is busy right now; nothing was stored, please try again"},
            status_code=503,
            headers={"Retry-After": str(BUSY_RETRY_AFTER_S)},
        )
