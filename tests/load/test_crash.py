"""SIGKILL the server while participants are mid-study, restart it, let them resume.

Every answer the server acknowledged is stored exactly once, no schedule changes, nobody is stuck.
"""

from __future__ import annotations

import threading
import time

from app.simulate.crowd import CrowdReport, crowd
from app.simulate.walker import ParticipantRun
from tests.load.stored import check_acknowledged, read_stored

CRASH_PARTICIPANTS = 16
KILLS = 3
SECONDS_BETWEEN_KILLS = 3.0
DEADLINE_S = 300.0


def test_killed_servers_lose_nothing(backend_url: str, server_factory) -> None:  # type: ignore[no-untyped-def]
    server = server_factory(backend_url)
    server.start()
    result: dict[str, tuple[list[ParticipantRun], CrowdReport]] = {}

    def walk() -> None:
        result["crowd"] = crowd(
            server.base_url,
            CRASH_PARTICIPANTS,
            url_params=lambda i: {"participant_label": f"crash-{i}"},  # a retried start resumes
            deadline_s=DEADLINE_S,
        )

    walkers = threading.Thread(target=walk)
    walkers.start()
    schedules: list[dict[str, list]] = []
    for _ in range(KILLS):
        time.sleep(SECONDS_BETWEEN_KILLS)
        assert walkers.is_alive(), "the participants finished before every kill"
        schedules.append({t: s.schedule for t, s in read_stored(backend_url).items()})
        server.kill()
        time.sleep(0.3)
        server.start()
    walkers.join(timeout=DEADLINE_S)
    assert not walkers.is_alive(), "somebody got stuck"
    runs, report = result["crowd"]
    server.stop()
    print(f"\n{backend_url.split(':')[0]} with {KILLS} kills: {report.line()}")
    assert report.errors == ()
    assert report.finished == CRASH_PARTICIPANTS
    assert report.no_response > 0, "the kills should have cut some requests off"
    assert report.status_5xx == 0
    stored = read_stored(backend_url)
    acknowledged = check_acknowledged(runs, stored)
    print(f"acknowledged {acknowledged} submissions, stored {acknowledged} (exactly once each)")
    assert acknowledged == CRASH_PARTICIPANTS * (9 * 2 + 5)
    final = {token: entry.schedule for token, entry in stored.items()}
    for snapshot in schedules:
        for token, schedule in snapshot.items():
            if schedule:  # enrolled by then
                assert final[token] == schedule, f"{token}: the schedule changed"
    assert server.starts == KILLS + 1
