"""HTML pages: the shared study link and the participant's own page."""

from __future__ import annotations

import html
from collections.abc import Mapping
from urllib.parse import urlencode

from fastapi import APIRouter, HTTPException, Request, status
from fastapi.responses import HTMLResponse, RedirectResponse

from app import crud
from app.api.deps import (
    DatabaseDep,
    LinkKeyDep,
    RuntimeDep,
    SettingsDep,
    enrol_wait_s,
    too_many_enrolments,
)
from app.api.resume import keep_resume_secret, resume_secret
from app.core.resources import STATIC_DIR
from app.models import utcnow
from app.schemas import check_url_params
from app.study import enrolment
from app.study.errors import AlreadyStarted, EnrolmentRefused, NotEnrolling, ResumeLinkInvalid
from app.study.steps import current_step
from app.viewer.client_page import camera_query
from app.vocabulary import ParticipantKind

router = APIRouter(tags=["pages"], include_in_schema=False)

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
UNKNOWN_LINK = "This study link is not known"


def _sentence(exc: Exception) -> str:
    text = str(exc)
    return f"{text[0].upper()}{text[1:]}."


@router.get("/", response_class=HTMLResponse)
async def welcome(
    request: Request, settings: SettingsDep, db: DatabaseDep, link_key: LinkKeyDep
) -> HTMLResponse:
    """The link an experimenter shares. Creates nothing: only the Start button (a POST) does.

    It gives the browser its resume secret (a cookie), so that Start, and a later visit from the
    same link, resume the participant this browser enrolled.
    """
    params = _url_params(request)
    secret, new_secret = resume_secret(request)

    def check() -> None:
        with db.read() as session:
            external_id = enrolment.external_id_of(params, settings.require_external_id)
            existing = (
                crud.get_participant_row_by_external_id(session, external_id=external_id)
                if external_id is not None
                else None
            )
            if existing is not None:
                if not enrolment.may_resume(existing, None if new_secret else secret):
                    raise AlreadyStarted(enrolment.ALREADY_STARTED)
                return  # a returning participant resumes whatever the study's state
            if enrolment.kind_of(params, link_key) == ParticipantKind.LIVE:
                enrolment.check_enrolling(session, seen_after=settings.stalled_before(utcnow()))

    try:
        await db.run(check)
    except NotEnrolling as exc:
        return _notice(exc.title, _sentence(exc), 403)
    except AlreadyStarted as exc:
        return _notice(exc.title, _sentence(exc), 409)
    required = settings.require_external_id
    if required and not params.get(required, "").strip():
        return _notice(
            INCOMPLETE_LINK,
            f"The link you followed has no {required}. Please open the study from the "
            "recruitment platform's page, so that your participation can be credited.",
            status.HTTP_403_FORBIDDEN,
        )
    action = "/start" + (f"?{urlencode(params)}" if params else "")
    page = HTMLResponse(_page("welcome.html", START_ACTION=action), headers=NO_INDEX)
    if new_secret:
        keep_resume_secret(page, secret, settings)
    return page


@router.post("/start", response_model=None)
async def start(
    request: Request,
    db: DatabaseDep,
    runtime: RuntimeDep,
    settings: SettingsDep,
    link_key: LinkKeyDep,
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
            _sentence(Exception(error.detail)),
            429,
            headers=error.headers,
        )
    user_agent = request.headers.get("user-agent", "")[:512] or None
    secret, new_secret = resume_secret(request)

    def write() -> tuple[str, bool]:
        with db.write() as session:
            return enrolment.enrol(
                session,
                runtime=runtime,
                url_params=params,
                user_agent=user_agent,
                resume_secret=secret,
                link_key=link_key,
                require_param=settings.require_external_id,
                seen_after=settings.stalled_before(utcnow()),
            )

    try:
        token, _created = await db.run(write)
    except EnrolmentRefused as exc:
        return _notice(exc.title, _sentence(exc), 403)
    except AlreadyStarted as exc:
        return _notice(exc.title, _sentence(exc), 409)
    redirect = RedirectResponse(f"/study/{token}", status_code=status.HTTP_303_SEE_OTHER)
    if new_secret:
        keep_resume_secret(redirect, secret, settings)
    return redirect


@router.get("/resume/{code}", response_class=HTMLResponse)
async def resume_page(code: str, db: DatabaseDep) -> HTMLResponse:
    """A resume link from the experimenter: a button to continue in this browser (a POST, so a
    link preview does not use it up)."""

    def valid() -> bool:
        with db.read() as session:
            return enrolment.check_resume_link(session, code=code, now=utcnow())

    if len(code) > MAX_CODE_LENGTH or not await db.run(valid):
        return _invalid_resume_link()
    return HTMLResponse(_page("resume.html", RESUME_ACTION=f"/resume/{code}"), headers=NO_INDEX)


@router.post("/resume/{code}", response_model=None)
async def resume(
    code: str, request: Request, db: DatabaseDep, settings: SettingsDep
) -> RedirectResponse | HTMLResponse:
    """Continue the study in this browser: resuming by the platform's link moves here too."""
    if len(code) > MAX_CODE_LENGTH:
        return _invalid_resume_link()
    secret, new_secret = resume_secret(request)

    def write() -> str:
        with db.write() as session:
            return enrolment.redeem_resume_link(session, code=code, secret=secret, now=utcnow())

    try:
        token = await db.run(write)
    except ResumeLinkInvalid:
        return _invalid_resume_link()
    redirect = RedirectResponse(f"/study/{token}", status_code=status.HTTP_303_SEE_OTHER)
    if new_secret:
        keep_resume_secret(redirect, secret, settings)
    return redirect


MAX_CODE_LENGTH = 64


def _invalid_resume_link() -> HTMLResponse:
    return _notice(
        ResumeLinkInvalid.title,
        "This link to continue the study is not valid (any more): it works once, for "
        f"{enrolment.RESUME_LINK_HOURS} hours. Please ask the researcher for a new one.",
        status.HTTP_404_NOT_FOUND,
    )


@router.get("/study/{token}", response_class=HTMLResponse)
async def study_page(token: str, db: DatabaseDep, runtime: RuntimeDep) -> HTMLResponse:
    """The participant's own page; reloading it resumes at the same step. Its 3D view opens
    at the camera of the table it shows now (the trial's block, else the first trial's)."""

    def block_now() -> str | None:
        with db.read() as session:
            participant = crud.get_participant_row(session, token=token)
            if participant is None:
                return None
            step = current_step(runtime, participant.step_index)
            trial = crud.get_trial(session, participant_id=participant.id, position=step.trial or 0)
            return str(trial.block) if trial is not None else ""

    block = await db.run(block_now)
    if block is None:  # a page, not the API's JSON: a person followed this link
        return _notice(
            UNKNOWN_LINK,
            "This link does not lead to a study in progress: it may be mistyped or cut short. "
            "Please open the study again from the recruitment platform's page.",
            status.HTTP_404_NOT_FOUND,
        )
    camera = runtime.definition.camera_of(block) if block else None
    return HTMLResponse(
        _page("study.html", TOKEN=token, CAMERA=camera_query(camera) if camera else ""),
        headers=NO_INDEX,
    )
