"""HTML pages: the shared study link, the participant's own page, the experimenter's overview."""

from __future__ import annotations

import html
from pathlib import Path
from urllib.parse import urlencode

from fastapi import APIRouter, HTTPException, Request, status
from fastapi.responses import HTMLResponse, RedirectResponse

from app import crud
from app.api.deps import AdminDep, RuntimeDep, SessionDep
from app.api.routes.admin import participant_record
from app.schemas import MAX_URL_PARAM_LENGTH, MAX_URL_PARAMS
from app.study import service

router = APIRouter(tags=["pages"], include_in_schema=False)

STATIC_DIR = Path(__file__).resolve().parents[3] / "static"
NO_INDEX = {"X-Robots-Tag": "noindex", "Cache-Control": "no-store"}


def _page(name: str, **values: str) -> str:
    text = (STATIC_DIR / name).read_text(encoding="utf-8")
    for key, value in values.items():
        text = text.replace("{{" + key + "}}", html.escape(value, quote=True))
    return text


def _url_params(request: Request) -> dict[str, str]:
    params = dict(request.query_params)
    if len(params) > MAX_URL_PARAMS:
        raise HTTPException(422, f"the link has more than {MAX_URL_PARAMS} parameters")
    too_long = [k for k, v in params.items() if len(k) > 64 or len(v) > MAX_URL_PARAM_LENGTH]
    if too_long:
        raise HTTPException(422, f"link parameters too long: {', '.join(too_long)}")
    return params


@router.get("/", response_class=HTMLResponse)
def welcome(request: Request) -> HTMLResponse:
    """The link an experimenter shares. Creates nothing: only the Start button (a POST) does."""
    params = _url_params(request)
    action = "/start" + (f"?{urlencode(params)}" if params else "")
    return HTMLResponse(_page("welcome.html", START_ACTION=action), headers=NO_INDEX)


@router.post("/start")
def start(request: Request, session: SessionDep, runtime: RuntimeDep) -> RedirectResponse:
    """Enrol a participant (keeping the link's parameters) and send them to their own page.

    A link whose PROLIFIC_PID or participant_label enrolled before resumes that participant.
    """
    participant, _created = service.enrol(
        session,
        runtime=runtime,
        url_params=_url_params(request),
        user_agent=request.headers.get("user-agent", "")[:512] or None,
    )
    return RedirectResponse(f"/study/{participant.token}", status_code=status.HTTP_303_SEE_OTHER)


@router.get("/study/{token}", response_class=HTMLResponse)
def study_page(token: str, session: SessionDep) -> HTMLResponse:
    """The participant's own page; reloading it resumes at the same step."""
    if crud.get_participant(session, token=token) is None:
        raise HTTPException(status.HTTP_404_NOT_FOUND, "unknown participant link")
    return HTMLResponse(_page("study.html", TOKEN=token), headers=NO_INDEX)


@router.get("/admin", response_class=HTMLResponse, dependencies=[AdminDep])
def admin_page(session: SessionDep) -> HTMLResponse:
    """Experimenter overview: every participant, their schedule, playbacks and rankings."""
    enrolled, completed = crud.count_participants(session)
    rows = []
    for participant in crud.list_participants(session):
        record = participant_record(participant, [])
        for trial in record["trials"]:
            ranks = "; ".join(
                f"s{r['section']}: {r['ranking']} ({r['response_time_ms']} ms)"
                for r in trial["rankings"]
            )
            plays = ", ".join(
                f"s{p['section']}" + ("" if p["ended_at"] else " (playing)") for p in trial["plays"]
            )
            rows.append(
                "<tr>"
                + "".join(
                    f"<td>{html.escape(str(v))}</td>"
                    for v in (
                        record["token"][:10] + "…",
                        record["created_at"][:19].replace("T", " "),
                        record["status"],
                        trial["setup"],
                        trial["target_id"],
                        trial["planner"],
                        plays or "-",
                        ranks or "-",
                        ", ".join(f"{k}={v}" for k, v in record["url_params"].items()) or "-",
                    )
                )
                + "</tr>"
            )
    body = "\n".join(rows) or '<tr><td colspan="9">No participants yet.</td></tr>'
    return HTMLResponse(
        _page("admin.html", ENROLLED=str(enrolled), COMPLETED=str(completed)).replace(
            "<!--ROWS-->", body
        ),
        headers=NO_INDEX,
    )
