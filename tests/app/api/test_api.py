"""The participant API and pages: step order, validation, retries, nothing stored on rejection."""

from __future__ import annotations

import html
import time

from fastapi.testclient import TestClient

from app.core.config import Settings
from app.viewer.client_page import camera_query
from tests.support.settings import ADMIN_PASSWORD

ADMIN = ("admin", ADMIN_PASSWORD)
SCREEN = {"webgl": True, "width": 1400, "height": 900}


def _admin_record(client: TestClient) -> dict:
    response = client.get("/api/admin/participants", auth=ADMIN)
    assert response.status_code == 200
    return response.json()


def _enrol(client: TestClient, **url_params: str) -> str:
    response = client.post("/api/participants", json={"url_params": url_params})
    assert response.status_code == 201, response.text
    return response.json()["token"]


def _state(client: TestClient, token: str) -> dict:
    return client.get(f"/api/participants/{token}").json()


def _answer(client: TestClient, token: str, value: dict, **extra) -> dict:
    step = _state(client, token)["step"]["index"]
    response = client.post(
        f"/api/participants/{token}/answers", json={"step": step, "value": value, **extra}
    )
    assert response.status_code == 201, response.text
    return response.json()


def _to_first_play(client: TestClient, token: str) -> None:
    _answer(client, token, {"agree": True})
    _answer(client, token, SCREEN)
    _answer(client, token, {})


def _play_until_rank(client: TestClient, token: str) -> dict:
    """Play the current section; returns the state of the step after it."""
    step = _state(client, token)["step"]
    body = {"trial": step["trial"], "section": step["section"]}
    response = client.post(f"/api/participants/{token}/play", json=body)
    assert response.status_code == 202, response.text
    deadline = time.monotonic() + 20
    while True:
        state = _state(client, token)
        if state["step"]["index"] != step["index"]:
            return state
        assert time.monotonic() < deadline
        time.sleep(0.02)


def test_welcome_page_creates_nothing_and_keeps_link_parameters(client: TestClient) -> None:
    page = client.get("/?PROLIFIC_PID=p1&STUDY_ID=s1")
    assert page.status_code == 200
    assert 'method="post"' in page.text
    assert 'action="/start?PROLIFIC_PID=p1&amp;STUDY_ID=s1"' in page.text
    assert _admin_record(client)["enrolled"] == 0


def test_start_creates_a_participant_with_their_whole_schedule(client: TestClient) -> None:
    response = client.post("/start?PROLIFIC_PID=p1&SESSION_ID=x", follow_redirects=False)
    assert response.status_code == 303
    location = response.headers["location"]
    token = location.rsplit("/", 1)[1]
    assert location == f"/study/{token}" and len(token) >= 32
    page = client.get(location)
    # The 3D view opens at the camera of the first table (the practice's block).
    camera = camera_query(client.app.state.services.runtime.definition.camera_of("uncluttered"))  # type: ignore[attr-defined]
    assert page.status_code == 200
    assert f'src="/viewer/{token}{html.escape(camera)}"' in page.text
    (participant,) = _admin_record(client)["participants"]
    assert participant["url_params"] == {"PROLIFIC_PID": "p1", "SESSION_ID": "x"}
    trials = participant["trials"]
    assert [(t["block"], t["target_id"], t["planner"]) for t in trials] == [
        ("uncluttered", 4, "straight_line"),  # the practice trial comes first
        ("uncluttered", 2, "straight_line"),
    ]


def test_the_same_external_id_resumes_instead_of_enrolling_twice(client: TestClient) -> None:
    first = client.post("/start?PROLIFIC_PID=same", follow_redirects=False).headers["location"]
    again = client.post("/start?PROLIFIC_PID=same", follow_redirects=False).headers["location"]
    assert first == again
    api = client.post("/api/participants", json={"url_params": {"PROLIFIC_PID": "same"}})
    assert api.status_code == 200 and first.endswith(api.json()["token"])
    label = client.post("/api/participants", json={"url_params": {"participant_label": "L1"}})
    assert label.status_code == 201
    assert _admin_record(client)["enrolled"] == 2


def test_too_many_link_parameters_are_refused(client: TestClient) -> None:
    query = "&".join(f"p{i}=x" for i in range(25))
    response = client.post(f"/start?{query}", follow_redirects=False)
    assert response.status_code == 422
    assert "more than 20" in response.json()["detail"]
    assert _admin_record(client)["enrolled"] == 0


def test_unknown_tokens_are_404(client: TestClient) -> None:
    page = client.get("/study/nope")  # a page for the person who followed the link
    assert page.status_code == 404 and "This study link is not known" in page.text
    assert client.get("/api/participants/nope").status_code == 404
    response = client.post("/api/participants/nope/play", json={"trial": 0, "section": 1})
    assert response.status_code == 404
    assert response.json()["detail"] == "unknown participant token"


def test_the_study_starts_with_consent(client: TestClient) -> None:
    state = _state(client, _enrol(client))
    assert state["step"] == {
        "index": 0,
        "kind": "consent",
        "trial": None,
        "section": None,
        "item": None,
    }
    assert state["page"]["text"] == "Test consent."
    assert state["title"] == "Test study"
    assert state["trial"] is None and state["n_trials"] == 1


def test_declining_consent_ends_the_study_with_its_own_code(client: TestClient) -> None:
    token = _enrol(client)
    _answer(client, token, {"agree": False})
    state = _state(client, token)
    assert state["status"] == "declined" and state["step"]["kind"] == "declined"
    assert state["page"]["code"] == "TEST-DECLINED"
    later = client.post(f"/api/participants/{token}/answers", json={"step": 1, "value": SCREEN})
    assert later.status_code == 409 and "declined" in later.json()["detail"]


def test_the_browser_check_refuses_small_windows_and_no_webgl(client: TestClient) -> None:
    token = _enrol(client)
    _answer(client, token, {"agree": True})
    url = f"/api/participants/{token}/answers"
    small = client.post(
        url, json={"step": 1, "value": {"webgl": True, "width": 800, "height": 500}}
    )
    assert small.status_code == 422 and "at least 1000 x 600" in small.json()["detail"]
    no_gl = client.post(url, json={"step": 1, "value": {**SCREEN, "webgl": False}})
    assert no_gl.status_code == 422 and "WebGL" in no_gl.json()["detail"]
    assert _state(client, token)["step"]["kind"] == "check"
    odd = client.post(url, json={"step": 1, "value": {**SCREEN, "software_gl": "yes"}})
    assert odd.status_code == 422 and "'software_gl' must be true or false" in odd.text
    assert _state(client, token)["step"]["kind"] == "check"
    fine = client.post(url, json={"step": 1, "value": {**SCREEN, "software_gl": True}})
    assert fine.status_code == 201 and fine.json()["value"]["software_gl"] is True
    assert _state(client, token)["step"]["kind"] == "instructions"


def test_steps_out_of_order_are_409_and_store_nothing(client: TestClient) -> None:
    token = _enrol(client)
    skip = client.post(f"/api/participants/{token}/answers", json={"step": 2, "value": {}})
    assert skip.status_code == 409 and "at step 0" in skip.json()["detail"]
    early = client.post(
        f"/api/participants/{token}/rankings",
        json={"trial": 0, "section": 1, "ranking": [1, 2, 3, 4, 5]},
    )
    assert early.status_code == 409
    play = client.post(f"/api/participants/{token}/play", json={"trial": 0, "section": 1})
    assert play.status_code == 409 and "'consent'" in play.json()["detail"]
    (participant,) = _admin_record(client)["participants"]
    assert participant["step_index"] == 0
    assert participant["trials"][0]["plays"] == [] and participant["trials"][0]["rankings"] == []


def test_a_retried_answer_is_stored_once(client: TestClient) -> None:
    token = _enrol(client)
    body = {"step": 0, "value": {"agree": True}, "idempotency_key": "retry-key-1"}
    first = client.post(f"/api/participants/{token}/answers", json=body)
    again = client.post(f"/api/participants/{token}/answers", json=body)
    assert first.status_code == 201 and again.status_code == 200
    assert again.json() == first.json()
    changed = client.post(
        f"/api/participants/{token}/answers", json={"step": 0, "value": {"agree": False}}
    )
    assert changed.status_code == 409 and "was given already" in changed.json()["detail"]
    assert changed.json()["stored"] == first.json()  # what is kept, for the page to show
    assert _state(client, token)["step"]["kind"] == "check"


def test_the_same_key_with_another_answer_is_refused_with_the_stored_one(
    client: TestClient,
) -> None:
    token = _enrol(client)
    url = f"/api/participants/{token}/answers"
    first = client.post(
        url, json={"step": 0, "value": {"agree": True}, "idempotency_key": "answer-key-1"}
    )
    assert first.status_code == 201
    other = client.post(
        url, json={"step": 0, "value": {"agree": False}, "idempotency_key": "answer-key-1"}
    )
    assert other.status_code == 409
    assert "idempotency key already stored another answer" in other.json()["detail"]
    assert other.json()["stored"] == first.json()
    broken = client.post(
        url, json={"step": 0, "value": {"nonsense": 1}, "idempotency_key": "answer-key-1"}
    )
    assert broken.status_code == 409 and broken.json()["stored"] == first.json()
    (participant,) = _admin_record(client)["participants"]
    assert participant["status"] != "declined"  # the first answer stands


def test_the_same_key_with_another_ranking_is_refused_with_the_stored_one(
    client: TestClient,
) -> None:
    token = _enrol(client)
    _to_first_play(client, token)
    _play_until_rank(client, token)
    url = f"/api/participants/{token}/rankings"
    body = {"trial": 0, "section": 1, "ranking": [3, 1, 2, 5, 4], "idempotency_key": "rank-key-1"}
    first = client.post(url, json=body)
    assert first.status_code == 201
    assert client.post(url, json=body).json() == first.json()  # same key, same body: 200
    other = client.post(url, json={**body, "ranking": [1, 2, 3, 4, 5]})
    assert other.status_code == 409
    assert "idempotency key already stored another ranking" in other.json()["detail"]
    assert other.json()["stored"] == first.json()
    fresh_key = client.post(
        url, json={**body, "ranking": [1, 2, 3, 4, 5], "idempotency_key": "rank-key-2"}
    )
    assert fresh_key.status_code == 409 and fresh_key.json()["stored"]["ranking"] == [3, 1, 2, 5, 4]
    (participant,) = _admin_record(client)["participants"]
    assert [r["ranking"] for r in participant["trials"][0]["rankings"]] == [[3, 1, 2, 5, 4]]


def test_rankings_are_validated_with_clear_messages(client: TestClient) -> None:
    token = _enrol(client)
    _to_first_play(client, token)
    state = _play_until_rank(client, token)
    assert state["step"]["kind"] == "rank" and state["trial"]["is_practice"]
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
    assert (
        wrong_trial.status_code == 422 and "trial 3 does not exist" in wrong_trial.json()["detail"]
    )
    (participant,) = _admin_record(client)["participants"]
    assert participant["trials"][0]["rankings"] == []


def test_a_ranking_is_stored_with_server_times(client: TestClient) -> None:
    token = _enrol(client)
    _to_first_play(client, token)
    _play_until_rank(client, token)
    response = client.post(
        f"/api/participants/{token}/rankings",
        json={
            "trial": 0,
            "section": 1,
            "ranking": [3, 1, 2, 5, 4],
            "client_response_time_ms": 1234,
            "idempotency_key": "rank-key-123",
        },
    )
    assert response.status_code == 201
    assert response.json()["response_time_ms"] >= 0
    state = _state(client, token)
    assert (state["step"]["kind"], state["step"]["section"]) == ("play", 2)
    (participant,) = _admin_record(client)["participants"]
    (stored,) = participant["trials"][0]["rankings"]
    assert stored["client_response_time_ms"] == 1234
    (play,) = participant["trials"][0]["plays"]
    assert play["started_at"] <= play["ended_at"] <= stored["submitted_at"]


def test_drafts_are_only_taken_while_ranking(client: TestClient) -> None:
    token = _enrol(client)
    assert client.post(f"/api/participants/{token}/draft", json={"ranking": [1]}).status_code == 409
    _to_first_play(client, token)
    _play_until_rank(client, token)
    assert (
        client.post(f"/api/participants/{token}/draft", json={"ranking": [2, 1]}).status_code == 204
    )
    bad = client.post(f"/api/participants/{token}/draft", json={"ranking": [42]})
    assert bad.status_code == 422 and "unknown object ids [42]" in bad.json()["detail"]


def test_a_draft_keeps_its_empty_ranks(client: TestClient) -> None:
    """Badges are numbered as the lists: [-, 2, 4, 1, -] badges 2 "#2", 4 "#3", 1 "#4"."""
    token = _enrol(client)
    _to_first_play(client, token)
    _play_until_rank(client, token)
    draft = {"ranking": [None, 2, 4, 1, None]}
    assert client.post(f"/api/participants/{token}/draft", json=draft).status_code == 204
    assert client.app.state.services.hub.ranking(token) == (None, 2, 4, 1, None)  # type: ignore[attr-defined]
    twice = {"ranking": [None, 2, 2]}
    assert client.post(f"/api/participants/{token}/draft", json=twice).status_code == 422
    too_long = {"ranking": [None] * 6}
    assert client.post(f"/api/participants/{token}/draft", json=too_long).status_code == 422


def test_questions_are_validated(client: TestClient) -> None:
    token = _enrol(client)
    _to_first_play(client, token)
    while _state(client, token)["step"]["kind"] in ("play", "rank"):
        state = _state(client, token)
        if state["step"]["kind"] == "play":
            _play_until_rank(client, token)
        else:
            step = state["step"]
            client.post(
                f"/api/participants/{token}/rankings",
                json={
                    "trial": step["trial"],
                    "section": step["section"],
                    "ranking": [1, 2, 3, 4, 5],
                },
            )
    state = _state(client, token)
    assert state["step"]["kind"] == "question" and state["step"]["item"] == "more_legible"
    url = f"/api/participants/{token}/answers"
    index = state["step"]["index"]
    too_long = client.post(url, json={"step": index, "value": {"more_legible": "x" * 201}})
    assert too_long.status_code == 422
    missing = client.post(url, json={"step": index, "value": {}})
    assert missing.status_code == 422
    _answer(client, token, {"more_legible": "Slower near the end."})
    demo = _state(client, token)
    assert demo["step"]["kind"] == "demographics"
    options = {q["id"]: q["options"] for q in demo["page"]["questions"]}
    assert options["handedness"][-1] == "Prefer not to say"
    bad_age = client.post(
        url, json={"step": demo["step"]["index"], "value": {"age": 7, "handedness": "Left"}}
    )
    assert bad_age.status_code == 422
    step = demo["step"]["index"]
    page = {q["id"]: q for q in demo["page"]["questions"]}
    assert page["gender"]["other_option"] == "Self-described"
    assert page["gender"]["text_id"] == "gender_text"
    for value, message in (
        ({"gender": "Woman", "gender_text": "agender"}, "for the option 'Self-described' only"),
        ({"gender": "Self-described", "gender_text": "x" * 201}, "at most 200 characters"),
        ({"gender": "Self-described", "gender_text": 5}, "in words"),
    ):
        refused = client.post(url, json={"step": step, "value": {**value, "age": 30}})
        assert refused.status_code == 422 and message in refused.text, value
    _answer(
        client,
        token,
        {"age": "Prefer not to say", "handedness": "Left", "gender": "Self-described",
         "gender_text": "  agender "},
    )  # fmt: skip
    stored = client.get("/api/admin/participants", auth=ADMIN).json()["participants"][0]
    (demographics,) = [a for a in stored["answers"] if a["kind"] == "demographics"]
    assert demographics["value"]["gender"] == "Self-described"
    assert demographics["value"]["gender_text"] == "agender"
    done = _state(client, token)
    assert done["step"]["kind"] == "done" and done["completed"]
    assert done["page"] == {"code": "TEST-CODE", "redirect_url": None}


def test_repeated_play_requests_queue_one_playback(settings: Settings) -> None:
    from app.main import create_app

    slow = settings.model_copy(update={"playback_speed": 1.0})
    with TestClient(create_app(slow)) as client:
        token = _enrol(client)
        _to_first_play(client, token)
        first = client.post(f"/api/participants/{token}/play", json={"trial": 0, "section": 1})
        second = client.post(f"/api/participants/{token}/play", json={"trial": 0, "section": 1})
        assert first.status_code == second.status_code == 202
        assert second.json()["playback"] in {"playing", "waiting_for_viewer"}
        (participant,) = _admin_record(client)["participants"]
        assert len(participant["trials"][0]["plays"]) == 1


def test_admin_api_requires_the_password(client: TestClient) -> None:
    assert client.get("/api/admin/participants").status_code == 401
    assert client.get("/api/admin/participants", auth=("admin", "wrong")).status_code == 401
    assert client.get("/api/admin/participants", auth=ADMIN).status_code == 200


def test_openapi_schema_lists_the_participant_api(client: TestClient) -> None:
    schema = client.get("/openapi.json").json()
    for path in ("/rankings", "/answers", "/draft", "/play"):
        assert f"/api/participants/{{token}}{path}" in schema["paths"]
    assert "/api/admin/participants" in schema["paths"]
    assert not any(path.startswith("/viewer") for path in schema["paths"])


def test_the_favicon_is_served(client: TestClient) -> None:
    import io

    from PIL import Image

    response = client.get("/favicon.ico")
    assert response.status_code == 200
    assert response.headers["content-type"] == "image/x-icon"
    icon = Image.open(io.BytesIO(response.content))
    assert icon.format == "ICO" and icon.size[0] >= 16
