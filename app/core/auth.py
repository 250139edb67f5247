"""The experimenter's sign-in: one password, a signed session cookie, a CSRF token per session.

The cookie holds a signed, timestamped {session id, CSRF token}. Every sign-in is also kept in
the database (the session id's hash and when it expires, `SessionStore`), so a sign-out, or
"sign out everywhere", holds across restarts and for every process that shares the key. The
signing key is STUDY_SECRET_KEY, or a random one per process (sessions then end when the server
restarts).
"""

from __future__ import annotations

import hashlib
import secrets
from dataclasses import dataclass
from datetime import datetime, timedelta
from typing import Protocol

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

    @property
    def key(self) -> str:
        """What the database keeps of the session: its id's hash, never the id."""
        return session_key(self.session_id)


def session_key(session_id: str) -> str:
    return hashlib.sha256(session_id.encode("utf-8")).hexdigest()


def password_matches(given: str, expected: str) -> bool:
    """Constant-time comparison of the typed password with the configured one."""
    return secrets.compare_digest(given.encode("utf-8"), expected.encode("utf-8"))


class SessionStore(Protocol):
    """Where sign-ins live (the database's admin_sessions table, shared by every process)."""

    def add(self, key: str, *, created_at: datetime, expires_at: datetime) -> None: ...

    def is_live(self, key: str, *, now: datetime) -> bool: ...

    def revoke(self, key: str, *, now: datetime) -> None: ...

    def revoke_all(self, *, now: datetime) -> int: ...


class SessionSigner:
    """Issues and checks session cookies; sign-ins and sign-outs are kept in `store`."""

    def __init__(self, secret_key: str, *, max_age_s: int, store: SessionStore) -> None:
        if not secret_key:
            raise ValueError("secret_key must not be empty")
        if max_age_s <= 0:
            raise ValueError("max_age_s must be positive")
        self.max_age_s = max_age_s
        self.store = store
        self._serializer = URLSafeTimedSerializer(secret_key, salt=SALT)

    def issue(self, *, now: datetime) -> tuple[AdminSession, str]:
        """A new session (recorded in the store) and its cookie value."""
        session = AdminSession(
            session_id=secrets.token_urlsafe(SESSION_ID_BYTES),
            csrf_token=secrets.token_urlsafe(CSRF_BYTES),
        )
        self.store.add(
            session.key, created_at=now, expires_at=now + timedelta(seconds=self.max_age_s)
        )
        value = self._serializer.dumps({"sid": session.session_id, "csrf": session.csrf_token})
        return session, value

    def check(self, cookie: str | None, *, now: datetime) -> AdminSession | None:
        """The session of a cookie value, or None (missing, forged, expired or signed out)."""
        session = self._verify(cookie)
        if session is None or not self.store.is_live(session.key, now=now):
            return None
        return session

    def _verify(self, cookie: str | None) -> AdminSession | None:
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
        return AdminSession(session_id=sid, csrf_token=csrf)

    def sign_out(self, session: AdminSession, *, now: datetime) -> None:
        """Refuse this session from now on, in every process."""
        self.store.revoke(session.key, now=now)

    def sign_out_everywhere(self, *, now: datetime) -> int:
        """Refuse every session signed in until now (this one too); how many were live."""
        return self.store.revoke_all(now=now)


def csrf_matches(session: AdminSession, given: str | None) -> bool:
    """Whether a form's or header's CSRF token is the session's."""
    return given is not None and secrets.compare_digest(
        given.encode("utf-8"), session.csrf_token.encode("utf-8")
    )
