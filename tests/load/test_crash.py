"""SIGKILL the server while participants are mid-study, restart it, let them resume.

Every answer the server acknowledged is stored exactly once, no schedule changes, nobody is stuck.
"""

from __future__ import annotations

import threading

from app.simulate.crowd import CrowdReport, crowd
from app.simulate.walker import ParticipantRun, Walker
from tests.support.checkpoints import Checkpoints, held
from tests.support.load import ServerFactory
from tests.support.stored import check_acknowledged, read_stored

CRASH_PARTICIPANTS = 16
# The crowd waits before these of its 18 rankings for the test to kill the server: however fast
# or slow the machine, every kill comes mid-study.
KILL_CHECKPOINTS = (3, 8, 13)
KILLS = len(KILL_CHECKPOINTS)
DEADLINE_S = 300.0


def test_killed_servers_lose_nothing(backend_url: str, server_factory: ServerFactory) -> None:
    server = server_factory(backend_url)
    server.start()
    checkpoints = Checkpoints(KILL_CHECKPOINTS, CRASH_PARTICIPANTS)
    result: dict[str, tuple[list[ParticipantRun], CrowdReport]] = {}

    def walk() -> None:
        result["crowd"] = crowd(
            server.base_url,
            CRASH_PARTICIPANTS,
            url_params=lambda i: {"participant_label": f"crash-{i}"},  # a retried start resumes
            deadline_s=DEADLINE_S,
            walker=held(Walker, checkpoints),
        )

    walkers = threading.Thread(target=walk)
    walkers.start()
    schedules: list[dict[str, list]] = []
    try:
        for k in range(KILLS):
            checkpoints.wait_until_held(k)
            schedules.append({t: s.schedule for t, s in read_stored(backend_url).items()})
            if k < KILLS - 1:
                # A kill in the thick of it: once the released crowd is sending again.
                sent = checkpoints.requests_started()
                checkpoints.release(k)
                checkpoints.wait_for_requests(more_than=sent)
                server.kill()
            else:
                # A kill the crowd runs into: released onto a dead server, its requests fail
                # (and are retried) until the server is back.
                server.kill()
                checkpoints.release(k)
                checkpoints.wait_for_a_failed_request()
            server.start()
    finally:
        checkpoints.release_all()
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
