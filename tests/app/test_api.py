"""The participant API and pages: order of steps, validation, nothing stored on rejection."""

from __future__ import annotations

import time

from fastapi.testclient import TestClient

from tests.conftest import ADMIN_PASSWORD

ADMIN = ("admin", ADMIN_PASSWORD)


def _admin_record(client: TestClient) -> dict:
    response = client.get("/api/admin/participants", auth=ADMIN)
    assert response.status_code == 200
    return response.json()


def _enrol(client: TestClient) -> str:
    response = client.post("/api/participants", json={})
    assert response.status_code == 201, response.text
    return response.json()["token"]


def _play_until_rank(client: TestClient, token: str, section: int) -> dict:
    response = client.post(f"/api/participants/{token}/play", json={"trial": 0, "section": section})
    assert response.status_code == 202, response.text
    deadline = time.monotonic() + 20
    while True:
        state = client.get(f"/api/participants/{token}").json()
        if state["step"]["kind"] != "play":
            return state
        assert time.monotonic() < deadline
        time.sleep(0.02)


def test_welcome_page_creates_nothing_and_keeps_link_parameters(client: TestClient) -> None:
    page = client.get("/?PROLIFIC_PID=p1&STUDY_ID=s1")
    assert page.status_code == 200
    assert 'method="post"' in page.text
    assert 'action="/start?PROLIFIC_PID=p1&amp;STUDY_ID=s1"' in page.text
    assert _admin_record(client)["enrolled"] == 0


def test_start_creates_a_participant_and_redirects_to_their_page(client: TestClient) -> None:
    response = client.post("/start?PROLIFIC_PID=p1", follow_redirects=False)
    assert response.status_code == 303
    location = response.headers["location"]
    assert location.startswith("/study/")
    token = location.rsplit("/", 1)[1]
    assert len(token) >= 32
    page = client.get(location)
    assert page.status_code == 200
    assert f'src="/viewer/{token}"' in page.text
    (participant,) = _admin_record(client)["participants"]
    assert participant["token"] == token
    assert participant["url_params"] == {"PROLIFIC_PID": "p1"}
    (trial,) = participant["trials"]
    assert trial["setup"] == "uncluttered" and trial["planner"] == "straight_line"
    assert trial["target_id"] in {1, 2, 3, 4, 5}


def test_too_many_link_parameters_are_refused(client: TestClient) -> None:
    query = "&".join(f"p{i}=x" for i in range(25))
    response = client.post(f"/start?{query}", follow_redirects=False)
    assert response.status_code == 422
    assert "more than 20" in response.json()["detail"]
    assert _admin_record(client)["enrolled"] == 0


def test_unknown_tokens_are_404(client: TestClient) -> None:
    assert client.get("/study/nope").status_code == 404
    assert client.get("/api/participants/nope").status_code == 404
    response = client.post("/api/participants/nope/play", json={"trial": 0, "section": 1})
    assert response.status_code == 404
    assert response.json()["detail"] == "unknown participant token"


def test_initial_state_is_the_first_play_step(client: TestClient) -> None:
    token = _enrol(client)
    state = client.get(f"/api/participants/{token}").json()
    assert state["step"] == {"kind": "play", "trial": 0, "section": 1}
    assert state["progress"] == {"done": 0, "total": 5}
    assert [o["id"] for o in state["trial"]["objects"]] == [1, 2, 3, 4, 5]
    assert state["playback"] == "idle"


def test_steps_out_of_order_are_409_and_store_nothing(client: TestClient) -> None:
    token = _enrol(client)
    early = client.post(
        f"/api/participants/{token}/rankings",
        json={"trial": 0, "section": 1, "ranking": [1, 2, 3, 4, 5]},
    )
    assert early.status_code == 409
    assert "not 'rank' of trial 0, section 1" in early.json()["detail"]
    skip = client.post(f"/api/participants/{token}/play", json={"trial": 0, "section": 2})
    assert skip.status_code == 409
    (participant,) = _admin_record(client)["participants"]
    assert participant["trials"][0]["plays"] == []
    assert participant["trials"][0]["rankings"] == []


def test_rankings_are_validated_with_clear_messages(client: TestClient) -> None:
    token = _enrol(client)
    _play_until_rank(client, token, 1)
    url = f"/api/participants/{token}/rankings"
    cases = {
        (1, 1, 2, 3, 4): "distinct",
        (1, 2, 3, 4): "exactly 5",
        (1, 2, 3, 4, 5, 1): "exactly 5",
        (1, 2, 3, 4, 9): "unknown object ids [9]",
    }
    for ranking, message in cases.items():
        response = client.post(url, json={"trial": 0, "section": 1, "ranking": list(ranking)})
        assert response.status_code == 422, ranking
        assert message in response.json()["detail"]
    extra = client.post(url, json={"trial": 0, "section": 1, "ranking": [1, 2, 3, 4, 5], "x": 1})
    assert extra.status_code == 422
    wrong_trial = client.post(url, json={"trial": 3, "section": 1, "ranking": [1, 2, 3, 4, 5]})
    assert wrong_trial.status_code == 422
    assert "trial 3 does not exist" in wrong_trial.json()["detail"]
    (participant,) = _admin_record(client)["participants"]
    assert participant["trials"][0]["rankings"] == []


def test_a_ranking_is_stored_with_server_times(client: TestClient) -> None:
    token = _enrol(client)
    state = _play_until_rank(client, token, 1)
    assert state["step"] == {"kind": "rank", "trial": 0, "section": 1}
    response = client.post(
        f"/api/participants/{token}/rankings",
        json={
            "trial": 0,
            "section": 1,
            "ranking": [3, 1, 2, 5, 4],
            "client_response_time_ms": 1234,
        },
    )
    assert response.status_code == 201
    body = response.json()
    assert body["ranking"] == [3, 1, 2, 5, 4]
    assert body["response_time_ms"] >= 0
    state = client.get(f"/api/participants/{token}").json()
    assert state["step"] == {"kind": "play", "trial": 0, "section": 2}
    (participant,) = _admin_record(client)["participants"]
    (stored,) = participant["trials"][0]["rankings"]
    assert stored["client_response_time_ms"] == 1234
    (play,) = participant["trials"][0]["plays"]
    assert play["started_at"] <= play["ended_at"] <= stored["submitted_at"]
    different = client.post(
        f"/api/participants/{token}/rankings",
        json={"trial": 0, "section": 1, "ranking": [1, 2, 3, 4, 5]},
    )
    assert different.status_code == 409
    assert "already ranked" in different.json()["detail"]


def test_repeated_play_requests_queue_one_playback(settings) -> None:  # type: ignore[no-untyped-def]
    from app.main import create_app

    slow = settings.model_copy(update={"playback_speed": 1.0})
    with TestClient(create_app(slow)) as client:
        token = _enrol(client)
        first = client.post(f"/api/participants/{token}/play", json={"trial": 0, "section": 1})
        second = client.post(f"/api/participants/{token}/play", json={"trial": 0, "section": 1})
        assert first.status_code == second.status_code == 202
        assert second.json()["playback"] in {"playing", "waiting_for_viewer"}
        (participant,) = _admin_record(client)["participants"]
        assert len(participant["trials"][0]["plays"]) == 1


def test_admin_requires_the_password(client: TestClient) -> None:
    assert client.get("/api/admin/participants").status_code == 401
    assert client.get("/api/admin/participants", auth=("admin", "wrong")).status_code == 401
    assert client.get("/admin").status_code == 401
    page = client.get("/admin", auth=ADMIN)
    assert page.status_code == 200 and "Study overview" in page.text


def test_openapi_schema_lists_the_participant_api(client: TestClient) -> None:
    schema = client.get("/openapi.json").json()
    assert "/api/participants/{token}/rankings" in schema["paths"]
    assert "/api/admin/participants" in schema["paths"]
    assert not any(path.startswith("/viewer") for path in schema["paths"])
