"""The experimenter's sign-in: one password, a signed session cookie, a CSRF token per session.

The cookie holds a signed, timestamped {session id, CSRF token}; nothing is stored server-side
except the ids of sessions signed out before they expired (per process). The signing key is
STUDY_SECRET_KEY, or a random one per process (sessions then end when the server restarts).
"""

from __future__ import annotations

import secrets
import threading
import time
from dataclasses import dataclass

from itsdangerous import BadSignature, SignatureExpired, URLSafeTimedSerializer

COOKIE_NAME = "study_admin"
COOKIE_PATH = "/"
SALT = "study-admin-session"
SESSION_ID_BYTES = 16
CSRF_BYTES = 24
CSRF_FIELD = "csrf_token"  # the hidden field of every state-changing form
CSRF_HEADER = "x-csrf-token"  # the same token for scripts that post JSON with the cookie


@dataclass(frozen=True)
class AdminSession:
    """A signed-in experimenter's session."""

    session_id: str
    csrf_token: str


def password_matches(given: str, expected: str) -> bool:
    """Constant-time comparison of the typed password with the configured one."""
    return secrets.compare_digest(given.encode("utf-8"), expected.encode("utf-8"))


class SessionSigner:
    """Issues and checks session cookies; remembers sign-outs until the sessions would expire."""

    def __init__(self, secret_key: str, *, max_age_s: int) -> None:
        if not secret_key:
            raise ValueError("secret_key must not be empty")
        if max_age_s <= 0:
            raise ValueError("max_age_s must be positive")
        self.max_age_s = max_age_s
        self._serializer = URLSafeTimedSerializer(secret_key, salt=SALT)
        self._lock = threading.Lock()
        self._signed_out: dict[str, float] = {}  # session id -> when it would expire anyway

    def issue(self) -> tuple[AdminSession, str]:
        """A new session and its cookie value."""
        session = AdminSession(
            session_id=secrets.token_urlsafe(SESSION_ID_BYTES),
            csrf_token=secrets.token_urlsafe(CSRF_BYTES),
        )
        value = self._serializer.dumps({"sid": session.session_id, "csrf": session.csrf_token})
        return session, value

    def check(self, cookie: str | None) -> AdminSession | None:
        """The session of a cookie value, or None (missing, forged, expired or signed out)."""
        if not cookie:
            return None
        try:
            data = self._serializer.loads(cookie, max_age=self.max_age_s)
        except (BadSignature, SignatureExpired):
            return None
        if not isinstance(data, dict):
            return None
        sid, csrf = data.get("sid"), data.get("csrf")
        if not isinstance(sid, str) or not isinstance(csrf, str):
            return None
        with self._lock:
            if sid in self._signed_out:
                return None
        return AdminSession(session_id=sid, csrf_token=csrf)

    def sign_out(self, session: AdminSession) -> None:
        """Refuse this session from now on (its cookie stays valid nowhere else)."""
        now = time.monotonic()
        with self._lock:
            self._signed_out = {s: t for s, t in self._signed_out.items() if t > now}
            self._signed_out[session.session_id] = now + self.max_age_s


def csrf_matches(session: AdminSession, given: str | None) -> bool:
    """Whether a form's or header's CSRF token is the session's."""
    return given is not None and secrets.compare_digest(
        given.encode("utf-8"), session.csrf_token.encode("utf-8")
    )
