"""Pilot and simulated links are signed with the study's key: nobody else can make one."""

from __future__ import annotations

import pytest
from fastapi.testclient import TestClient

from app.core.config import Settings
from app.study.assignment import assign_schedule
from app.study.enrolment import kind_of, link_signature, new_link_key, signed_link_params
from app.vocabulary import ParticipantKind
from tests.support.admin_session import sign_in, signed_link
from tests.support.settings import ADMIN_PASSWORD

ADMIN = ("admin", ADMIN_PASSWORD)


def test_only_a_link_signed_with_the_key_makes_a_pilot_or_a_simulated_participant() -> None:
    key, other = new_link_key(), new_link_key()
    assert kind_of(signed_link_params(key, "pilot"), key) == ParticipantKind.PILOT
    assert kind_of(signed_link_params(key, "simulated"), key) == ParticipantKind.SIMULATED
    for params in (
        {"pilot": "1"},
        {"simulated": "true"},
        signed_link_params(other, "pilot"),  # another study's key
        {"pilot": link_signature(key, "simulated")},  # the other kind's signature
        {},
    ):
        assert kind_of(params, key) == ParticipantKind.LIVE, params
    assert kind_of(signed_link_params(key, "pilot"), None) == ParticipantKind.LIVE
    assert link_signature(key, "pilot") != link_signature(key, "simulated")


def test_a_closed_study_takes_signed_pilots_only(client: TestClient) -> None:
    client.put("/api/admin/study/control", json={"state": "closed"}, auth=ADMIN)
    assert client.post("/start?pilot=1", follow_redirects=False).status_code == 403
    pilot = signed_link(client, "pilot")
    started = client.post("/start", params=pilot, follow_redirects=False)
    assert started.status_code == 303
    (person,) = client.get("/api/admin/participants", auth=ADMIN).json()["participants"]
    assert person["kind"] == "pilot"


def test_the_key_survives_a_restart_and_the_dashboard_shows_the_pilot_link(
    client: TestClient, settings: Settings
) -> None:
    from app.main import create_app

    links = client.get("/api/admin/study/signed-links", auth=ADMIN).json()
    assert links["pilot_url"].endswith(f"/?pilot={links['pilot']['pilot']}")
    assert client.get("/api/admin/study/signed-links").status_code == 401
    sign_in(client)
    assert links["pilot_url"] in client.get("/admin/study").text
    with TestClient(create_app(settings)) as again:  # same database: the same key
        assert again.get("/api/admin/study/signed-links", auth=ADMIN).json() == links


def test_the_playback_call_gives_the_speed_and_the_motion_a_participant_watches(
    client: TestClient,
) -> None:
    assert client.get("/api/admin/study/playback").status_code == 401
    playback = client.get("/api/admin/study/playback", auth=ADMIN).json()
    runtime = client.app.state.services.runtime  # type: ignore[attr-defined]
    # The same seconds another way: each play step's share of its motion's duration
    trials = assign_schedule(runtime.definition, 12345).trials
    expected = 0.0
    for step in runtime.steps:
        if step.kind == "play":
            trial = trials[step.trial]
            motion = runtime.motion(trial.block, trial.target_id, trial.planner)
            start, end, _, _ = motion.play_fractions(step.section)
            expected += (end - start) * float(motion.trajectory.t[-1])
    speed = client.app.state.services.settings.playback_speed  # type: ignore[attr-defined]
    assert expected > 0
    assert playback == {
        "playback_speed": speed,
        "motion_seconds": pytest.approx(expected, abs=0.01),
        "seconds_per_participant": pytest.approx(expected / speed, abs=0.01),
    }
