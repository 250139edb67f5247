"""HTML pages: the shared study link and the participant's own page."""

from __future__ import annotations

import html
from collections.abc import Mapping
from pathlib import Path
from urllib.parse import urlencode

from fastapi import APIRouter, HTTPException, Request, status
from fastapi.responses import HTMLResponse, RedirectResponse

from app import crud
from app.api.deps import (
    DatabaseDep,
    RuntimeDep,
    SettingsDep,
    enrol_wait_s,
    too_many_enrolments,
)
from app.models import utcnow
from app.schemas import check_url_params
from app.study import enrolment
from app.study.errors import EnrolmentRefused, NotEnrolling
from app.vocabulary import ParticipantKind

router = APIRouter(tags=["pages"], include_in_schema=False)

STATIC_DIR = Path(__file__).resolve().parents[3] / "static"
NO_INDEX = {"X-Robots-Tag": "noindex", "Cache-Control": "no-store"}


def _page(name: str, **values: str) -> str:
    text = (STATIC_DIR / name).read_text(encoding="utf-8")
    for key, value in values.items():
        text = text.replace("{{" + key + "}}", html.escape(value, quote=True))
    return text


def _notice(
    title: str, message: str, status_code: int, headers: Mapping[str, str] | None = None
) -> HTMLResponse:
    """A plain page that explains why the study cannot go on from this link right now."""
    return HTMLResponse(
        _page("notice.html", TITLE=title, MESSAGE=message),
        status_code=status_code,
        headers={**NO_INDEX, **(headers or {})},
    )


def _url_params(request: Request) -> dict[str, str]:
    try:
        return check_url_params(dict(request.query_params))
    except ValueError as exc:
        raise HTTPException(422, str(exc)) from exc


INCOMPLETE_LINK = "This study link is incomplete"


@router.get("/", response_class=HTMLResponse)
async def welcome(request: Request, settings: SettingsDep, db: DatabaseDep) -> HTMLResponse:
    """The link an experimenter shares. Creates nothing: only the Start button (a POST) does."""
    params = _url_params(request)
    if enrolment.kind_of(params) == ParticipantKind.LIVE:

        def check() -> None:
            with db.read() as session:
                external_id = enrolment.external_id_of(params, settings.require_external_id)
                if external_id is not None and crud.get_participant_row_by_external_id(
                    session, external_id=external_id
                ):
                    return  # a returning participant resumes whatever the study's state
                enrolment.check_enrolling(
                    session, quota_seen_after=settings.stalled_before(utcnow())
                )

        try:
            await db.run(check)
        except NotEnrolling as exc:
            return _notice(exc.title, f"{str(exc)[0].upper()}{str(exc)[1:]}.", 403)
    required = settings.require_external_id
    if required and not params.get(required, "").strip():
        return _notice(
            INCOMPLETE_LINK,
            f"The link you followed has no {required}. Please open the study from the "
            "recruitment platform's page, so that your participation can be credited.",
            status.HTTP_403_FORBIDDEN,
        )
    action = "/start" + (f"?{urlencode(params)}" if params else "")
    return HTMLResponse(_page("welcome.html", START_ACTION=action), headers=NO_INDEX)


@router.post("/start", response_model=None)
async def start(
    request: Request, db: DatabaseDep, runtime: RuntimeDep, settings: SettingsDep
) -> RedirectResponse | HTMLResponse:
    """Enrol a participant (keeping the link's parameters) and send them to their own page.

    A link whose PROLIFIC_PID or participant_label enrolled before resumes that participant.
    """
    params = _url_params(request)
    wait = enrol_wait_s(request)
    if wait > 0:
        error = too_many_enrolments(wait)
        return _notice(
            "Please wait a moment",
            f"{error.detail[0].upper()}{error.detail[1:]}.",
            429,
            headers=error.headers,
        )
    user_agent = request.headers.get("user-agent", "")[:512] or None

    def write() -> tuple[str, bool]:
        with db.write() as session:
            return enrolment.enrol(
                session,
                runtime=runtime,
                url_params=params,
                user_agent=user_agent,
                require_param=settings.require_external_id,
                quota_seen_after=settings.stalled_before(utcnow()),
            )

    try:
        token, _created = await db.run(write)
    except EnrolmentRefused as exc:
        return _notice(exc.title, f"{str(exc)[0].upper()}{str(exc)[1:]}.", 403)
    return RedirectResponse(f"/study/{token}", status_code=status.HTTP_303_SEE_OTHER)


@router.get("/study/{token}", response_class=HTMLResponse)
async def study_page(token: str, db: DatabaseDep) -> HTMLResponse:
    """The participant's own page; reloading it resumes at the same step."""

    def known() -> bool:
        with db.read() as session:
            return crud.get_participant_row(session, token=token) is not None

    if not await db.run(known):
        raise HTTPException(status.HTTP_404_NOT_FOUND, "unknown participant link")
    return HTMLResponse(_page("study.html", TOKEN=token), headers=NO_INDEX)
