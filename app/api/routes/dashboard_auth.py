"""The dashboard's sign-in and sign-out pages."""

from __future__ import annotations

import secrets
from typing import Annotated

from fastapi import APIRouter, Form, Request, status
from fastapi.responses import HTMLResponse, RedirectResponse, Response

from app.api.deps import (
    AdminPageDep,
    DatabaseDep,
    PageCsrfDep,
    SettingsDep,
    SignerDep,
    admin_password,
    retry_after,
    sign_in_failed,
    sign_in_wait_s,
    signed_in,
)
from app.api.templating import NO_STORE, render
from app.core.auth import COOKIE_NAME, COOKIE_PATH, password_matches
from app.core.config import Settings
from app.models import utcnow

router = APIRouter(prefix="/admin", tags=["dashboard"], include_in_schema=False)

LOGIN_COOKIE = "study_login"  # double-submit token of the sign-in form (there is no session yet)
LOGIN_COOKIE_MAX_AGE_S = 3600
MAX_PASSWORD_LENGTH = 1000


def _safe_next(next_path: str | None) -> str:
    """Only a dashboard path of this server (never //host or a full URL) is followed."""
    if next_path and next_path.startswith("/admin") and not next_path.startswith("//"):
        return next_path
    return "/admin"


def _login_page(
    request: Request,
    settings: Settings,
    *,
    next_path: str,
    problem: str | None = None,
    status_code: int = 200,
) -> HTMLResponse:
    token = secrets.token_urlsafe(24)
    response = render(
        request,
        "login.html",
        next_path=_safe_next(next_path),
        problem=problem,
        login_token=token,
        status_code=status_code,
    )
    response.set_cookie(
        LOGIN_COOKIE,
        token,
        max_age=LOGIN_COOKIE_MAX_AGE_S,
        path="/admin/login",
        httponly=True,
        samesite="strict",
        secure=settings.secure_cookies,
    )
    return response


@router.get("/login", response_model=None)
async def login_form(
    request: Request,
    settings: SettingsDep,
    signer: SignerDep,
    db: DatabaseDep,
    next: str | None = None,
) -> Response:
    """The sign-in form (a signed-in experimenter goes straight on)."""
    admin_password(settings)
    if await signed_in(request, signer, db) is not None:
        return RedirectResponse(_safe_next(next), status_code=status.HTTP_303_SEE_OTHER)
    return _login_page(request, settings, next_path=next or "/admin")


@router.post("/login", response_model=None)
def login(
    request: Request,
    settings: SettingsDep,
    signer: SignerDep,
    password: Annotated[str, Form(max_length=MAX_PASSWORD_LENGTH)] = "",
    next: Annotated[str, Form(max_length=2000)] = "/admin",
    login_token: Annotated[str, Form(max_length=100)] = "",
) -> Response:
    """Check the password (rate-limited per client, constant time); set the session cookie."""
    expected = admin_password(settings)
    wait = sign_in_wait_s(request)
    if wait > 0:
        seconds = retry_after(wait)
        response = _login_page(
            request,
            settings,
            next_path=next,
            problem=f"Too many wrong passwords from this network. Try again in {seconds} s.",
            status_code=status.HTTP_429_TOO_MANY_REQUESTS,
        )
        response.headers["Retry-After"] = str(seconds)
        return response
    cookie_token = request.cookies.get(LOGIN_COOKIE, "")
    if not cookie_token or not secrets.compare_digest(cookie_token, login_token):
        return _login_page(
            request,
            settings,
            next_path=next,
            problem="The sign-in form had expired. Please enter the password again.",
            status_code=status.HTTP_403_FORBIDDEN,
        )
    if not password_matches(password, expected):
        sign_in_failed(request)
        return _login_page(
            request,
            settings,
            next_path=next,
            problem="Wrong password.",
            status_code=status.HTTP_401_UNAUTHORIZED,
        )
    _session, value = signer.issue(now=utcnow())
    signed_in = RedirectResponse(
        _safe_next(next), status_code=status.HTTP_303_SEE_OTHER, headers=NO_STORE
    )
    signed_in.set_cookie(
        COOKIE_NAME,
        value,
        max_age=signer.max_age_s,
        path=COOKIE_PATH,
        httponly=True,
        samesite="strict",
        secure=settings.secure_cookies,
    )
    signed_in.delete_cookie(LOGIN_COOKIE, path="/admin/login")
    return signed_in


def _signed_out() -> Response:
    response = RedirectResponse("/admin/login", status_code=status.HTTP_303_SEE_OTHER)
    response.delete_cookie(COOKIE_NAME, path=COOKIE_PATH)
    return response


@router.post("/logout", dependencies=[PageCsrfDep])
def logout(session: AdminPageDep, signer: SignerDep) -> Response:
    """End the session: its cookie is refused from now on, by every process, and deleted."""
    signer.sign_out(session, now=utcnow())
    return _signed_out()


@router.post("/logout-everywhere", dependencies=[PageCsrfDep])
def logout_everywhere(session: AdminPageDep, signer: SignerDep) -> Response:
    """End every dashboard sign-in (every browser, every process), this one included."""
    signer.sign_out_everywhere(now=utcnow())
    return _signed_out()
