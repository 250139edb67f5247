"""Data access on a real database: completed block orders are counted per kind and order."""

from __future__ import annotations

from collections.abc import Iterator

import pytest
from alembic import command

from app import crud
from app.core.db import Database
from app.core.migrate import alembic_config, upgrade_to_head
from app.models import utcnow
from app.vocabulary import ParticipantStatus
from tests.support.databases import ON_POSTGRESQL, POSTGRES_URL


@pytest.fixture(params=["sqlite", pytest.param("postgresql", marks=ON_POSTGRESQL)])
def db(request: pytest.FixtureRequest, database_url: str) -> Iterator[Database]:
    url = database_url
    if request.param == "postgresql":
        if not POSTGRES_URL:
            pytest.skip("STUDY_TEST_POSTGRES_URL is not set")
        url = POSTGRES_URL
        command.downgrade(alembic_config(url), "base")
        upgrade_to_head(url)
    database = Database(url, pool_size=2)
    yield database
    database.dispose()


def _participant(db: Database, n: int, *, order: list[str], kind: str, done: bool) -> None:
    with db.write() as session:
        participant_id = crud.create_participant(
            session,
            token=f"token-{n}",
            seed=n,
            study_hash="h",
            trials=[],
            block_order=order,
            kind=kind,
            external_id=None,
            url_params={},
            user_agent=None,
        )
        if done:
            crud.set_participant_status(
                session,
                participant_id=participant_id,
                status=ParticipantStatus.COMPLETED,
                completed_at=utcnow(),
            )


def test_completed_block_orders_count_per_kind_and_order(db: Database) -> None:
    cases = [
        (["a", "b"], "live", True),
        (["a", "b"], "live", True),
        (["b", "a"], "live", True),
        (["b", "a"], "live", False),  # not completed
        (["b", "a"], "pilot", True),  # another kind
    ]
    for n, (order, kind, done) in enumerate(cases):
        _participant(db, n, order=order, kind=kind, done=done)
    with db.read() as session:
        assert crud.completed_block_orders(session, kind="live") == {("a", "b"): 2, ("b", "a"): 1}
        assert crud.completed_block_orders(session, kind="pilot") == {("b", "a"): 1}
        assert crud.completed_block_orders(session, kind="simulated") == {}
