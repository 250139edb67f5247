"""The experimenter's dashboard pages: overview, participants, a participant, the study.

Thin routes: the reading and doing is in app/experimenter; every page needs a sign-in and
every form POST its CSRF token; each action redirects back with a message (post/redirect/get).
"""

from __future__ import annotations

from datetime import UTC, date, datetime, time
from typing import Annotated, Any
from urllib.parse import urlencode

from fastapi import APIRouter, Form, HTTPException, Query, Request, status
from fastapi.responses import HTMLResponse, PlainTextResponse, RedirectResponse

from app import crud
from app.api.deps import (
    AdminPageDep,
    DatabaseDep,
    LinkKeyDep,
    PageCsrfDep,
    RuntimeDep,
    SettingsDep,
    overview_now,
    run_erasure,
    run_write,
)
from app.api.flash import flash_text, redirect_done
from app.api.templating import render
from app.core.db import Database
from app.experimenter import actions, overview, participants, records, study_info
from app.models import utcnow
from app.study import enrolment
from app.study.runtime import StudyRuntime
from app.vocabulary import ParticipantKind, ParticipantStatus, StudyState

router = APIRouter(prefix="/admin", tags=["dashboard"], include_in_schema=False)

MAX_FORM_TEXT = 500


@router.get("", response_class=HTMLResponse)
async def overview_page(
    request: Request,
    session: AdminPageDep,
    db: DatabaseDep,
    runtime: RuntimeDep,
    settings: SettingsDep,
) -> HTMLResponse:
    """The funnel, block-order balance, durations and drop-outs; refreshes itself."""

    def read() -> tuple[overview.Overview, actions.Control]:
        with db.read() as s:
            summary = overview_now(s, runtime=runtime, settings=settings)
            return summary, actions.get_control(s)

    summary, control = await db.run(read)
    return render(
        request,
        "overview.html",
        session=session,
        nav="overview",
        summary=summary,
        control=control,
        settings=settings,
        flash=flash_text(request),
    )


def _day(value: str | None, *, end: bool) -> datetime | None:
    if not value:
        return None
    try:
        day = date.fromisoformat(value)
    except ValueError as exc:
        raise HTTPException(422, "dates are written YYYY-MM-DD, e.g. 2026-12-21") from exc
    return datetime.combine(day, time.max if end else time.min, tzinfo=UTC)


def _participant_query(
    status_filter: str | None,
    kind: str | None,
    excluded: str | None,
    activity: str | None,
    search: str | None,
    started_from: str | None,
    started_to: str | None,
    sort: str,
    order: str,
    page: int,
    per_page: int,
) -> participants.ParticipantQuery:
    if excluded not in (None, "", "yes", "no"):
        raise HTTPException(422, "excluded must be yes, no or empty")
    if order not in ("asc", "desc"):
        raise HTTPException(422, "order must be asc or desc")
    try:
        return participants.ParticipantQuery(
            status=status_filter or None,
            kind=kind or None,
            excluded=None if not excluded else excluded == "yes",
            activity=activity or None,
            search=search or None,
            started_from=_day(started_from, end=False),
            started_to=_day(started_to, end=True),
            sort=sort,
            descending=order == "desc",
            page=page,
            per_page=per_page,
        )
    except ValueError as exc:
        raise HTTPException(422, str(exc)) from exc


@router.get("/participants", response_class=HTMLResponse)
async def participants_list(
    request: Request,
    session: AdminPageDep,
    db: DatabaseDep,
    runtime: RuntimeDep,
    settings: SettingsDep,
    status_filter: Annotated[str | None, Query(alias="status", max_length=16)] = None,
    kind: Annotated[str | None, Query(max_length=16)] = None,
    excluded: Annotated[str | None, Query(max_length=3)] = None,
    activity: Annotated[str | None, Query(max_length=8)] = None,
    search: Annotated[str | None, Query(max_length=participants.MAX_SEARCH_LENGTH)] = None,
    started_from: Annotated[str | None, Query(alias="from", max_length=10)] = None,
    started_to: Annotated[str | None, Query(alias="to", max_length=10)] = None,
    sort: Annotated[str, Query(max_length=16)] = "started",
    order: Annotated[str, Query(max_length=4)] = "desc",
    page: Annotated[int, Query(ge=1, le=1_000_000)] = 1,
    per_page: Annotated[int, Query(ge=1, le=participants.PER_PAGE_MAX)] = (
        participants.PER_PAGE_DEFAULT
    ),
) -> HTMLResponse:
    """Participants, paginated, sortable and filterable."""
    query = _participant_query(
        status_filter, kind, excluded, activity, search, started_from, started_to, sort, order,
        page, per_page,
    )  # fmt: skip

    def read() -> participants.ParticipantPage:
        with db.read() as s:
            return participants.participants_page(
                s,
                query,
                steps=runtime.steps,
                n_practice=runtime.pages.n_practice,
                n_trials=runtime.pages.n_trials,
                now=utcnow(),
                online_s=settings.online_minutes * 60,
                stalled_s=settings.stalled_minutes * 60,
            )

    result = await db.run(read)
    filters = {
        "status": status_filter or "",
        "kind": kind or "",
        "excluded": excluded or "",
        "activity": activity or "",
        "search": search or "",
        "from": started_from or "",
        "to": started_to or "",
        "per_page": per_page,
    }
    return render(
        request,
        "participants.html",
        session=session,
        nav="participants",
        result=result,
        filters=filters,
        base_query={k: v for k, v in filters.items() if v},
        sort=sort,
        order=order,
        statuses=list(ParticipantStatus),
        kinds=list(ParticipantKind),
        sort_keys=participants.SORT_KEYS,
        activities=participants.ACTIVITIES,
        per_page_choices=participants.PER_PAGE_CHOICES,
        flash=flash_text(request),
    )


async def _detail(
    db: Database, runtime: StudyRuntime, token: str, camera: bool
) -> records.ParticipantDetail:
    def read() -> records.ParticipantDetail | None:
        with db.read() as s:
            return records.participant_detail(
                s, runtime=runtime, token=token, show_camera_events=camera
            )

    detail = await db.run(read)
    if detail is None:
        raise HTTPException(status.HTTP_404_NOT_FOUND, "no participant has this token")
    return detail


@router.get("/participants/{token}", response_class=HTMLResponse)
async def participant_page(
    request: Request,
    token: str,
    session: AdminPageDep,
    db: DatabaseDep,
    runtime: RuntimeDep,
    camera: bool = False,
) -> HTMLResponse:
    """One participant: schedule, plays, rankings, answers, browser check, events."""
    detail = await _detail(db, runtime, token, camera)
    return render(
        request,
        "participant.html",
        session=session,
        nav="participants",
        p=detail,
        show_camera=camera,
        flash=flash_text(request),
    )


def _confirmed(confirm: str | None) -> None:
    if confirm != "yes":
        raise HTTPException(422, "tick the confirmation box to do this")


@router.post("/participants/{token}/exclude", dependencies=[PageCsrfDep])
async def exclude_participant(
    token: str,
    session: AdminPageDep,
    db: DatabaseDep,
    reason: Annotated[str, Form(max_length=MAX_FORM_TEXT)] = "",
    confirm: Annotated[str | None, Form(max_length=3)] = None,
) -> RedirectResponse:
    """Exclude a participant (kept in the data, flagged; out of analysis and balance)."""
    _confirmed(confirm)
    await run_write(db, lambda s: actions.exclude(s, token=token, reason=reason))
    return redirect_done(f"/admin/participants/{token}", "excluded")


@router.post("/participants/{token}/resume-link", dependencies=[PageCsrfDep])
async def resume_link(
    request: Request,
    token: str,
    session: AdminPageDep,
    db: DatabaseDep,
    runtime: RuntimeDep,
    settings: SettingsDep,
) -> HTMLResponse:
    """A one-time link for a participant who changed device (shown once: only its hash is
    kept)."""
    code = await run_write(db, lambda s: actions.make_resume_link(s, token=token))
    return render(
        request,
        "resume_link.html",
        session=session,
        nav="participants",
        token=token,
        link=f"{settings.base_url}/resume/{code}",
        hours=enrolment.RESUME_LINK_HOURS,
    )


@router.post("/participants/{token}/include", dependencies=[PageCsrfDep])
async def include_participant(
    token: str,
    session: AdminPageDep,
    db: DatabaseDep,
    reason: Annotated[str, Form(max_length=MAX_FORM_TEXT)] = "",
    confirm: Annotated[str | None, Form(max_length=3)] = None,
) -> RedirectResponse:
    """Include an excluded participant again."""
    _confirmed(confirm)
    await run_write(db, lambda s: actions.include(s, token=token, reason=reason))
    return redirect_done(f"/admin/participants/{token}", "included")


@router.post("/erase", dependencies=[PageCsrfDep])
async def erase_participant(
    session: AdminPageDep,
    db: DatabaseDep,
    who: Annotated[str, Form(max_length=200)] = "",
    confirm: Annotated[str | None, Form(max_length=3)] = None,
) -> RedirectResponse:
    """Delete every row of one participant, found by token or external id (GDPR erasure)."""
    _confirmed(confirm)

    def erase(s: Any) -> actions.Erasure:
        return actions.erase(s, token=actions.find_token(s, token_or_external_id=who))

    erasure = await run_erasure(db, erase)
    rows = sum(erasure.rows.values())
    return redirect_done("/admin/study", "erased", rows=rows)


@router.post("/erase-simulated", dependencies=[PageCsrfDep])
async def erase_simulated(
    session: AdminPageDep,
    db: DatabaseDep,
    confirm: Annotated[str | None, Form(max_length=3)] = None,
) -> RedirectResponse:
    """Delete every simulated participant with all their rows, in one transaction."""
    _confirmed(confirm)
    erasure = await run_erasure(db, actions.erase_simulated)
    rows = sum(erasure.rows.values())
    return redirect_done(
        "/admin/study", "erased_simulated", participants=erasure.rows["participants"], rows=rows
    )


@router.get("/study", response_class=HTMLResponse)
async def study_page(
    request: Request,
    session: AdminPageDep,
    db: DatabaseDep,
    runtime: RuntimeDep,
    settings: SettingsDep,
    link_key: LinkKeyDep,
) -> HTMLResponse:
    """Study control, the definition with its hash, layouts with xi, completers, audit log."""

    def read() -> tuple[actions.Control, list[str], list[Any], int, int]:
        with db.read() as s:
            return (
                actions.get_control(s),
                actions.completer_external_ids(s),
                actions.audit_log(s),
                actions.count_simulated(s),
                crud.count_dashboard_sessions(s, now=utcnow()),
            )

    control, completers, audit, simulated, sign_ins = await db.run(read)
    pilot = enrolment.signed_link_params(link_key, ParticipantKind.PILOT)
    return render(
        request,
        "study.html",
        session=session,
        nav="study",
        control=control,
        completers=completers,
        audit=audit,
        simulated=simulated,
        sign_ins=sign_ins,
        pilot_url=f"{settings.base_url}/?{urlencode(pilot)}",
        states=list(StudyState),
        info=study_info.describe(runtime),
        flash=flash_text(request),
    )


@router.post("/study/control", dependencies=[PageCsrfDep])
async def set_study_control(
    session: AdminPageDep,
    db: DatabaseDep,
    state: Annotated[str, Form(max_length=16)],
    quota: Annotated[str, Form(max_length=10)] = "",
) -> RedirectResponse:
    """Open, pause or close the study, and set or clear the live quota."""
    quota_value: int | None = None
    if quota.strip():
        if not quota.strip().isdigit():
            raise HTTPException(422, "the quota must be a whole number, or empty for none")
        quota_value = int(quota)
    control = await run_write(db, lambda s: actions.set_control(s, state=state, quota=quota_value))
    if control.quota:
        return redirect_done(
            "/admin/study", "study_control_quota", state=control.state, quota=control.quota
        )
    return redirect_done("/admin/study", "study_control", state=control.state)


@router.get("/completers.txt", response_class=PlainTextResponse)
async def completers_file(session: AdminPageDep, db: DatabaseDep) -> PlainTextResponse:
    """External ids of completed live participants (not excluded), one per line."""

    def read() -> list[str]:
        with db.read() as s:
            return actions.completer_external_ids(s)

    ids = await db.run(read)
    return PlainTextResponse(
        "".join(f"{i}\n" for i in ids),
        headers={
            "Content-Disposition": 'attachment; filename="completed-external-ids.txt"',
            "Cache-Control": "no-store",
        },
    )
