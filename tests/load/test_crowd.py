"""A crowd at once: no 5xx, every acknowledged submission stored exactly once, nobody stuck."""

from __future__ import annotations

from app.simulate.crowd import crowd
from tests.support.load import PARTICIPANTS, ServerFactory
from tests.support.stored import check_acknowledged, read_stored

DEADLINE_S = 240.0


def test_a_crowd_walks_the_study_at_once(backend_url: str, server_factory: ServerFactory) -> None:
    with server_factory(backend_url) as server:
        runs, report = crowd(
            server.base_url,
            PARTICIPANTS,
            url_params=lambda i: {"participant_label": f"crowd-{i}"},
            deadline_s=DEADLINE_S,
        )
    print(f"\n{backend_url.split(':')[0]}: {report.line()}")
    assert report.errors == ()
    assert report.status_5xx == 0
    assert report.no_response == 0
    assert report.finished == PARTICIPANTS, "somebody got stuck"
    stored = read_stored(backend_url)
    assert len({run.token for run in runs}) == PARTICIPANTS
    # The load study: 9 motions (8 and the practice) ranked twice each, and 5 answer pages.
    assert check_acknowledged(runs, stored) == PARTICIPANTS * (9 * 2 + 5)
