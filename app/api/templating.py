"""Jinja2 for the server-rendered pages (autoescaped), with the dashboard's shared context."""

from __future__ import annotations

from datetime import datetime
from typing import Any
from urllib.parse import urlencode

from fastapi import Request
from fastapi.responses import HTMLResponse
from fastapi.templating import Jinja2Templates

from app.api.deps import running_services
from app.core.auth import CSRF_FIELD, AdminSession
from app.core.resources import TEMPLATE_DIR
from app.experimenter.numbers import FILTERS as ANALYSIS_FILTERS
from app.vocabulary import duration_words, status_words

NO_STORE = {"X-Robots-Tag": "noindex", "Cache-Control": "no-store"}

templates = Jinja2Templates(directory=TEMPLATE_DIR)  # autoescapes .html templates


def _utc(value: datetime | None, seconds: bool = False) -> str:
    """A stored time as "2026-12-15 14:03 UTC" ("–" for none)."""
    if value is None:
        return "–"
    return value.strftime("%Y-%m-%d %H:%M:%S UTC" if seconds else "%Y-%m-%d %H:%M UTC")


def _combine_query(base: dict[str, Any], **changes: Any) -> str:
    """The page's query string with some parameters changed (for sort and page links)."""
    return urlencode({**base, **changes})


templates.env.filters["utc"] = _utc
templates.env.filters["combine_query"] = _combine_query
templates.env.filters["duration"] = duration_words
templates.env.filters["status_words"] = status_words
templates.env.globals["csrf_field"] = CSRF_FIELD
templates.env.filters.update(ANALYSIS_FILTERS)  # num, pvalue: the analysis tables


def render(
    request: Request,
    name: str,
    *,
    session: AdminSession | None = None,
    status_code: int = 200,
    **context: Any,
) -> HTMLResponse:
    """A template as an uncacheable page; `session` gives forms their CSRF token. Every page
    carries the study's title (the top bar and the window's title)."""
    services = running_services(request)
    if services is not None:
        context.setdefault("study_title", services.runtime.definition.title)
    return templates.TemplateResponse(
        request,
        name,
        {"admin_session": session, "csrf_token": session.csrf_token if session else "", **context},
        status_code=status_code,
        headers=NO_STORE,
    )
