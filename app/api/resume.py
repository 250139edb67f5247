"""The browser's resume secret: a cookie set at the welcome page or the first enrolment.

Only the browser that enrolled a link's external id resumes it (app/study/enrolment.py); this
is how a browser carries its secret. HttpOnly (no script reads it), SameSite=Lax (sent when the
participant follows the platform's link, not with another site's forms), Secure over https.
"""

from __future__ import annotations

from fastapi import Request, Response

from app.core.config import Settings
from app.study.enrolment import RESUME_COOKIE, RESUME_COOKIE_MAX_AGE_S, new_resume_secret

MAX_SECRET_LENGTH = 128


def resume_secret(request: Request) -> tuple[str, bool]:
    """The browser's resume secret, and whether it is new (then `keep_resume_secret` it)."""
    secret = request.cookies.get(RESUME_COOKIE, "")
    if 16 <= len(secret) <= MAX_SECRET_LENGTH:
        return secret, False
    return new_resume_secret(), True


def keep_resume_secret(response: Response, secret: str, settings: Settings) -> None:
    """Give the browser its resume secret to keep."""
    response.set_cookie(
        RESUME_COOKIE,
        secret,
        max_age=RESUME_COOKIE_MAX_AGE_S,
        path="/",
        httponly=True,
        samesite="lax",
        secure=settings.secure_cookies,
    )
