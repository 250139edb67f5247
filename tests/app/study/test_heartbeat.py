"""The page's polls are the heartbeat: written at most every HEARTBEAT_PERSIST_S per person."""

from __future__ import annotations

import pytest
from fastapi.testclient import TestClient
from sqlalchemy import select

from app.models import Participant
from app.study.heartbeat import Heartbeats


class Clock:
    def __init__(self) -> None:
        self.now = 100.0

    def __call__(self) -> float:
        return self.now


def test_a_poll_is_due_once_per_interval_and_per_participant() -> None:
    clock = Clock()
    beats = Heartbeats(every_s=30, clock=clock)
    assert beats.due("a") and not beats.due("a")
    assert beats.due("b")
    clock.now += 29.9
    assert not beats.due("a")
    clock.now += 0.2
    assert beats.due("a")
    beats.forget("a")
    assert beats.due("a")


def test_the_interval_must_be_positive() -> None:
    with pytest.raises(ValueError, match="every_s must be positive"):
        Heartbeats(every_s=0)


def test_polling_the_state_records_when_the_participant_was_seen(client: TestClient) -> None:
    token = client.post("/api/participants", json={}).json()["token"]
    db = client.app.state.services.db  # type: ignore[attr-defined]

    def seen() -> object:
        with db.read() as session:
            return session.scalar(
                select(Participant.last_seen_at).where(Participant.token == token)
            )

    enrolled_at = seen()
    client.app.state.services.heartbeats.forget(token)  # type: ignore[attr-defined]
    assert client.get(f"/api/participants/{token}").status_code == 200
    first = seen()
    assert first is not None and enrolled_at is not None and first > enrolled_at  # type: ignore[operator]
    client.get(f"/api/participants/{token}")  # within the interval: not written again
    assert seen() == first
