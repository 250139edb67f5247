"""The dashboard's sign-ins kept in the database (the SessionStore of app/core/auth.py)."""

from __future__ import annotations

from datetime import datetime

from app import crud
from app.core.db import Database


class DatabaseSessions:
    """Sign-ins and sign-outs in the admin_sessions table, shared by every process."""

    def __init__(self, db: Database) -> None:
        self.db = db

    def add(self, key: str, *, created_at: datetime, expires_at: datetime) -> None:
        with self.db.write() as session:
            crud.add_dashboard_session(
                session, key=key, created_at=created_at, expires_at=expires_at
            )

    def is_live(self, key: str, *, now: datetime) -> bool:
        with self.db.read() as session:
            return crud.dashboard_session_live(session, key=key, now=now)

    def revoke(self, key: str, *, now: datetime) -> None:
        with self.db.write() as session:
            crud.revoke_dashboard_sessions(session, now=now, key=key)

    def revoke_all(self, *, now: datetime) -> int:
        with self.db.write() as session:
            return crud.revoke_dashboard_sessions(session, now=now)
