"""A launch: many enrol at once before anyone completes, and the block orders stay balanced
(participants in progress hold their order's place; two enrolments cannot take one place)."""

from __future__ import annotations

import asyncio
import json
from collections import Counter

import aiohttp
from sqlalchemy import create_engine, select
from sqlalchemy.orm import Session

from app.models import Participant
from tests.support.load import ServerFactory

LAUNCH = 40  # as a recruitment platform's launch: all within a second


async def _enrol(base_url: str, n: int) -> list[int]:
    """n enrolments sent at once; their HTTP statuses."""
    async with aiohttp.ClientSession(base_url) as http:

        async def one(i: int) -> int:
            body = {"url_params": {"participant_label": f"launch-{i}-{n}"}}
            async with http.post("/api/participants", json=body) as response:
                return response.status

        return list(await asyncio.gather(*(one(i) for i in range(n))))


def _orders(database_url: str) -> Counter[tuple[str, ...]]:
    engine = create_engine(database_url)
    try:
        with Session(engine) as session:
            stored = session.scalars(select(Participant.block_order)).all()
    finally:
        engine.dispose()
    return Counter(tuple(json.loads(o) if isinstance(o, str) else o) for o in stored)


def test_forty_at_once_get_twenty_of_each_order_and_the_next_one_the_21st(
    backend_url: str,
    server_factory: ServerFactory,
) -> None:
    with server_factory(backend_url) as server:
        assert asyncio.run(_enrol(server.base_url, LAUNCH)) == [201] * LAUNCH
        after_launch = _orders(backend_url)
        assert asyncio.run(_enrol(server.base_url, 1)) == [201]
        after_one_more = _orders(backend_url)
    assert sorted(after_launch.values()) == [LAUNCH // 2, LAUNCH // 2]
    assert sorted(after_one_more.values()) == [LAUNCH // 2, LAUNCH // 2 + 1]
