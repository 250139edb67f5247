"""Resuming by a link's external id: only the browser (or API client) that enrolled it.

Knowing someone's PROLIFIC_PID or participant_label gives nothing: another browser gets a polite
409 and no token. The experimenter can move a participant to a new device with a one-time link.
"""

from __future__ import annotations

import re
from datetime import timedelta

import httpx
from fastapi.testclient import TestClient
from sqlalchemy import update

from app.core.config import Settings
from app.main import create_app
from app.models import Participant, utcnow
from app.study.enrolment import RESUME_COOKIE
from tests.support.admin_session import csrf_token, sign_in
from tests.support.settings import ADMIN_PASSWORD

ADMIN = ("admin", ADMIN_PASSWORD)
KEY = "resume-key-of-the-first-client"


def _token_of(start_response: httpx.Response) -> str:
    assert start_response.status_code == 303, start_response.text[:300]
    return str(start_response.headers["location"].rsplit("/", 1)[1])


def _close(client: TestClient) -> None:
    closed = client.put("/api/admin/study/control", json={"state": "closed"}, auth=ADMIN)
    assert closed.status_code == 200


def test_an_api_client_resumes_only_with_its_own_key(client: TestClient) -> None:
    body = {"url_params": {"participant_label": "bob"}, "resume_key": KEY}
    first = client.post("/api/participants", json=body)
    assert first.status_code == 201
    assert client.post("/api/participants", json=body).json()["token"] == first.json()["token"]
    client.cookies.clear()
    for other in ({"url_params": {"participant_label": "bob"}}, {**body, "resume_key": "x" * 20}):
        taken = client.post("/api/participants", json=other)
        assert taken.status_code == 409, taken.text
        assert "already started the study in another browser" in taken.json()["detail"]
        assert first.json()["token"] not in taken.text
    _close(client)  # a closed study: still nothing for the wrong key, a resume for the right one
    assert (
        client.post("/api/participants", json={**body, "resume_key": "y" * 20}).status_code == 409
    )
    assert client.post("/api/participants", json=body).status_code == 200


def test_ids_are_compared_exactly(client: TestClient) -> None:
    tokens = set()
    for label in ("bob", " bob", "bob ", "Bob"):
        response = client.post(
            "/api/participants", json={"url_params": {"participant_label": label}}
        )
        assert response.status_code == 201, label  # four people, not one resumed four times
        tokens.add(response.json()["token"])
    assert len(tokens) == 4
    record = client.get("/api/admin/participants", auth=ADMIN).json()
    assert sorted(p["external_id"] for p in record["participants"]) == sorted(
        f"participant_label:{label}" for label in ("bob", " bob", "bob ", "Bob")
    )


def test_another_browser_with_the_same_link_gets_a_polite_page(settings: Settings) -> None:
    link = "participant_label=P001"
    with TestClient(create_app(settings)) as first, TestClient(create_app(settings)) as other:
        welcome = first.get(f"/?{link}")
        assert welcome.status_code == 200 and RESUME_COOKIE in welcome.headers["set-cookie"]
        assert "HttpOnly" in welcome.headers["set-cookie"]
        assert "samesite=lax" in welcome.headers["set-cookie"].lower()
        token = _token_of(first.post(f"/start?{link}", follow_redirects=False))
        assert _token_of(first.post(f"/start?{link}", follow_redirects=False)) == token

        # The other browser shares the database, not the cookie.
        for response in (
            other.get(f"/?{link}"),
            other.post(f"/start?{link}", follow_redirects=False),
        ):
            assert response.status_code == 409
            assert "This id has already started the study" in response.text
            assert "continue in the browser where you began" in response.text
            assert token not in response.text and "location" not in response.headers
        _close(first)
        assert other.post(f"/start?{link}", follow_redirects=False).status_code == 409
        assert _token_of(first.post(f"/start?{link}", follow_redirects=False)) == token


def test_a_resume_link_moves_the_participant_to_a_new_browser(settings: Settings) -> None:
    link = "PROLIFIC_PID=5f1e2d3c"
    app = create_app(settings)
    with TestClient(app) as first, TestClient(app) as new, TestClient(app) as admin:
        token = _token_of(first.post(f"/start?{link}", follow_redirects=False))
        assert new.post(f"/start?{link}", follow_redirects=False).status_code == 409
        sign_in(admin)
        made = admin.post(
            f"/admin/participants/{token}/resume-link",
            data={"csrf_token": csrf_token(admin, f"/admin/participants/{token}")},
        )
        assert made.status_code == 200 and "works once, for 24 hours" in made.text
        shown = re.search(r'value="http://[^/]+(/resume/[^"]+)"', made.text)
        assert shown, made.text[:300]
        resume_url = shown.group(1)
        page = new.get(resume_url)  # a link preview would stop here: nothing used up
        assert page.status_code == 200 and f'action="{resume_url}"' in page.text
        moved = new.post(resume_url, follow_redirects=False)
        assert _token_of(moved) == token
        # From now on the platform's link resumes in the new browser, not the old one.
        assert _token_of(new.post(f"/start?{link}", follow_redirects=False)) == token
        assert first.post(f"/start?{link}", follow_redirects=False).status_code == 409
        for used in (new.get(resume_url), new.post(resume_url, follow_redirects=False)):
            assert used.status_code == 404 and "works once" in used.text  # used up
        events = admin.get(f"/admin/participants/{token}").text
        assert "resume_link_made" in events and "resumed_by_experimenter_link" in events


def test_a_resume_link_expires(settings: Settings) -> None:
    with TestClient(create_app(settings)) as client:
        token = client.post("/api/participants", json={}).json()["token"]
        sign_in(client)
        made = client.post(
            f"/admin/participants/{token}/resume-link",
            data={"csrf_token": csrf_token(client, f"/admin/participants/{token}")},
        )
        shown = re.search(r'value="http://[^/]+(/resume/[^"]+)"', made.text)
        assert shown, made.text[:300]
        resume_url = shown.group(1)
        db = client.app.state.services.db  # type: ignore[attr-defined]
        with db.write() as session:
            session.execute(
                update(Participant).values(resume_code_expires_at=utcnow() - timedelta(seconds=1))
            )
        assert client.get(resume_url).status_code == 404
        assert client.post(resume_url, follow_redirects=False).status_code == 404
        assert client.get("/resume/" + "x" * 40).status_code == 404  # never made
        assert client.get("/resume/" + "x" * 500).status_code == 404  # nonsense
