"""Bad and abusive input: body limits, strict types, nothing echoed, rate limits, required ids,
a busy database, security headers, and no client addresses stored."""

from __future__ import annotations

import re
import sqlite3
from collections.abc import Iterator
from pathlib import Path
from typing import NoReturn

import httpx
import pytest
from fastapi.testclient import TestClient
from sqlalchemy.exc import OperationalError

from app.core import db as db_module
from app.core.config import Settings
from app.core.ratelimit import RateLimiter
from app.core.security import DOCS_CSP, PAGE_CSP, VIEWER_CSP
from app.main import create_app
from tests.support.live import LiveServer
from tests.support.settings import ADMIN_PASSWORD

ADMIN = ("admin", ADMIN_PASSWORD)
LIMIT = 64 * 1024


def _enrolled(client: TestClient) -> int:
    return client.get("/api/admin/participants", auth=ADMIN).json()["enrolled"]


def _token(client: TestClient) -> str:
    response = client.post("/api/participants", json={})
    assert response.status_code == 201, response.text
    return response.json()["token"]


def test_a_body_over_the_limit_is_413_before_it_is_read(client: TestClient) -> None:
    huge = {"url_params": {"a": "x" * 5_000_000}}
    response = client.post("/api/participants", json=huge)
    assert response.status_code == 413
    assert response.json() == {
        "detail": f"the request body is larger than the limit of {LIMIT} bytes"
    }
    token = _token(client)
    draft = client.post(
        f"/api/participants/{token}/draft",
        content=b'{"ranking": [' + b"1," * 3_000_000 + b"1]}",
        headers={"content-type": "application/json"},
    )
    assert draft.status_code == 413
    assert _enrolled(client) == 1  # only the participant enrolled for the draft


def test_a_chunked_body_is_counted_as_it_arrives(client: TestClient) -> None:
    def chunks() -> Iterator[bytes]:
        yield b'{"url_params": {"a": "'
        for _ in range(100):
            yield b"x" * 1000
        yield b'"}}'

    response = client.post(
        "/api/participants", content=chunks(), headers={"content-type": "application/json"}
    )
    assert response.status_code == 413
    assert "limit of 65536 bytes" in response.json()["detail"]
    assert _enrolled(client) == 0


def test_validation_errors_never_echo_the_input(client: TestClient) -> None:
    token = _token(client)
    big = "x" * 60_000
    for path, body in [
        (f"/api/participants/{token}/answers", {"step": big, "value": {}}),
        (f"/api/participants/{token}/rankings", {"trial": 0, "section": 1, "ranking": [big]}),
        ("/api/participants", {"url_params": {"a": big}}),
        ("/api/participants", {"unknown": big}),
    ]:
        response = client.post(path, json=body)
        assert response.status_code == 422, (path, response.text[:200])
        assert len(response.content) < 1000 and "xxxx" not in response.text
        problems = response.json()["detail"]
        assert problems and all(set(p) == {"loc", "msg", "type"} for p in problems)


def test_the_json_enrolment_applies_the_links_limits(client: TestClient) -> None:
    for params, message in [
        ({f"p{i}": "v" for i in range(21)}, "at most 20 items"),
        ({"a" * 65: "v"}, "at most 64 characters"),
        ({"PROLIFIC_PID": "v" * 201}, "at most 200 characters"),
        ({"": "v"}, "at least 1 character"),
    ]:
        response = client.post("/api/participants", json={"url_params": params})
        assert response.status_code == 422
        assert message in response.json()["detail"][0]["msg"]
        assert response.json()["detail"][0]["loc"][:2] == ["body", "url_params"]
    refused = client.post("/api/participants", json={"url_params": {"PROLIFIC_PID": 5}})
    assert refused.status_code == 422
    assert _enrolled(client) == 0


def test_ids_and_positions_must_be_integers(client: TestClient) -> None:
    token = _token(client)
    for body in [
        {"trial": 0, "section": 1, "ranking": ["1", "2", "3", "4", "5"]},
        {"trial": "0", "section": 1, "ranking": [1, 2, 3, 4, 5]},
        {"trial": 0, "section": 1.0, "ranking": [1, 2, 3, 4, 5]},
        {"trial": 0, "section": 1, "ranking": [True, 2, 3, 4, 5]},
    ]:
        response = client.post(f"/api/participants/{token}/rankings", json=body)
        assert response.status_code == 422, body
    answer = client.post(f"/api/participants/{token}/answers", json={"step": "0", "value": {}})
    assert answer.status_code == 422
    state = client.get(f"/api/participants/{token}").json()
    assert state["step"]["index"] == 0


def test_the_rate_limiter_refills_over_time() -> None:
    now = [0.0]
    limiter = RateLimiter(6, burst=2, clock=lambda: now[0])  # one every 10 s
    assert limiter.acquire("a") == 0.0 and limiter.acquire("a") == 0.0
    assert limiter.acquire("a") == pytest.approx(10.0)
    assert limiter.acquire("b") == 0.0  # per client
    now[0] = 10.0
    assert limiter.acquire("a") == 0.0
    assert limiter.acquire("a") > 0
    with pytest.raises(ValueError, match="per_minute"):
        RateLimiter(0)
    with pytest.raises(ValueError, match="burst"):
        RateLimiter(5, burst=0)


def test_enrolment_is_rate_limited_per_client(settings: Settings) -> None:
    limited = settings.model_copy(update={"enrol_rate_per_minute": 3.0})
    with TestClient(create_app(limited)) as client:
        assert [client.post("/api/participants", json={}).status_code for _ in range(3)] == [
            201,
            201,
            201,
        ]
        refused = client.post("/api/participants", json={})
        assert refused.status_code == 429
        assert int(refused.headers["retry-after"]) >= 1
        assert "please wait" in refused.json()["detail"]
        page = client.post("/start", follow_redirects=False)
        assert page.status_code == 429 and "Please wait a moment" in page.text
        assert client.get("/api/admin/participants", auth=ADMIN).json()["enrolled"] == 3


def test_a_required_external_id_stops_incomplete_links(settings: Settings) -> None:
    strict = settings.model_copy(update={"require_external_id": "PROLIFIC_PID"})
    with TestClient(create_app(strict)) as client:
        welcome = client.get("/?STUDY_ID=s1")
        assert welcome.status_code == 403 and "has no PROLIFIC_PID" in welcome.text
        assert 'method="post"' not in welcome.text
        assert client.post("/start", follow_redirects=False).status_code == 403
        refused = client.post("/api/participants", json={"url_params": {"participant_label": "x"}})
        assert refused.status_code == 403 and "PROLIFIC_PID" in refused.json()["detail"]
        ok = client.post("/api/participants", json={"url_params": {"PROLIFIC_PID": "p1"}})
        assert ok.status_code == 201
        assert client.get("/?PROLIFIC_PID=p1").status_code == 200
        assert _enrolled(client) == 1
    with pytest.raises(ValueError, match="parameter name"):
        Settings(require_external_id="no spaces allowed")


def test_a_busy_database_is_503_and_stores_nothing(
    settings: Settings, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(db_module, "SQLITE_BUSY_TIMEOUT_MS", 200)
    with TestClient(create_app(settings)) as client:
        token = _token(client)
        path = settings.database_url.removeprefix("sqlite:///")
        other = sqlite3.connect(path, isolation_level=None)  # another process, say a backup
        other.execute("BEGIN IMMEDIATE")
        try:
            body = {"step": 0, "value": {"agree": True}, "idempotency_key": "busy-test-key"}
            busy = client.post(f"/api/participants/{token}/answers", json=body)
            assert busy.status_code == 503
            assert busy.headers["retry-after"] == "1"
            assert "nothing was stored" in busy.json()["detail"]
            assert client.get(f"/api/participants/{token}").json()["step"]["index"] == 0
        finally:
            other.execute("ROLLBACK")
            other.close()
        retried = client.post(f"/api/participants/{token}/answers", json=body)
        assert retried.status_code == 201


def test_healthz_checks_the_database(client: TestClient) -> None:
    study_hash = client.app.state.services.runtime.definition.hash  # type: ignore[attr-defined]
    assert len(study_hash) >= 16
    assert client.get("/healthz").json() == {
        "status": "ok",
        "database": "ok",
        "study_hash": study_hash,
    }

    def broken() -> NoReturn:  # what the read() context raises when the disk fails
        raise OperationalError("SELECT 1", {}, Exception("disk I/O error"))

    client.app.state.services.db.read = broken  # type: ignore[attr-defined]
    response = client.get("/healthz")
    assert response.status_code == 503
    assert response.json() == {
        "status": "unavailable",
        "database": "OperationalError",
        "study_hash": study_hash,
    }


def test_every_response_carries_the_security_headers(client: TestClient) -> None:
    token = _token(client)
    for path in ["/", f"/study/{token}", f"/api/participants/{token}", "/healthz", "/nowhere"]:
        headers = client.get(path).headers
        assert headers["content-security-policy"] == PAGE_CSP, path
        assert headers["x-frame-options"] == "DENY"
        assert headers["x-content-type-options"] == "nosniff"
        assert headers["referrer-policy"] == "no-referrer"
    assert "frame-ancestors 'none'" in PAGE_CSP
    assert "frame-ancestors 'self'" in VIEWER_CSP
    over = client.post("/api/participants", content=b"x" * (LIMIT + 1))
    assert over.status_code == 413 and over.headers["x-content-type-options"] == "nosniff"
    assert "strict-transport-security" not in headers  # plain http


def test_api_answers_with_participant_data_are_never_cached(client: TestClient) -> None:
    enrolled = client.post("/api/participants", json={"url_params": {"PROLIFIC_PID": "p-1"}})
    token = enrolled.json()["token"]
    answers = [
        enrolled,
        client.get(f"/api/participants/{token}"),
        client.post(
            f"/api/participants/{token}/answers", json={"step": 0, "value": {"agree": True}}
        ),
        client.get("/api/participants/unknown-token"),
        client.get("/api/admin/participants", auth=("admin", ADMIN_PASSWORD)),
        client.get("/api/admin/participants"),  # 401
    ]
    for response in answers:
        assert response.headers["cache-control"] == "no-store", response.request.url


def test_hsts_when_participants_come_over_https(settings: Settings) -> None:
    https = settings.model_copy(update={"public_url": "https://study.example.org"})
    with TestClient(create_app(https), base_url="https://testserver") as client:
        for path in ("/", "/healthz", "/api/participants/x", "/admin/login"):
            assert client.get(path).headers["strict-transport-security"] == "max-age=31536000"


def test_no_client_address_is_stored(
    settings: Settings, tmp_path: Path, live_server: LiveServer
) -> None:
    proxied = {"X-Forwarded-For": "203.0.113.7", "User-Agent": "test-browser"}
    with httpx.Client(base_url=live_server()) as http:
        start = http.post("/start?PROLIFIC_PID=p9", headers=proxied, follow_redirects=False)
        assert start.status_code == 303
        token = start.headers["location"].rsplit("/", 1)[1]
        enrolled = http.post("/api/participants", json={}, headers=proxied)
        assert enrolled.status_code == 201
        step = {"step": 0, "value": {"agree": True}}
        assert http.post(f"/api/participants/{token}/answers", json=step).status_code == 201
    stored = Path(settings.database_url.removeprefix("sqlite:///"))
    everything = b"".join(p.read_bytes() for p in stored.parent.glob(stored.name + "*"))
    assert b"test-browser" in everything  # the database was read
    assert b"203.0.113.7" not in everything and b"127.0.0.1" not in everything


def test_the_api_docs_are_served_from_this_server_alone(client: TestClient) -> None:
    for path in ("/docs", "/redoc"):
        page = client.get(path)
        assert page.status_code == 200
        csp = page.headers["content-security-policy"]
        assert csp == DOCS_CSP and "http" not in csp and "'unsafe-inline'" not in csp.split(";")[1]
        assert "<script>" not in page.text  # no inline script
        linked = re.findall(r'(?:src|href)="([^"]+)"', page.text)
        assert linked and all(url.startswith("/") and not url.startswith("//") for url in linked)
        for url in linked:
            asset = client.get(url)
            assert asset.status_code == 200 and len(asset.content) > 200, url
    assert client.get("/openapi.json").json()["info"]["title"] == "Legible motion study"


def test_errors_do_not_repeat_names_or_values_the_client_chose(client: TestClient) -> None:
    chosen = "<b>call-us-now</b>"
    for path, body in [
        ("/api/participants", {"url_params": {chosen: "x" * 300}}),
        ("/api/participants", {chosen: 1}),
        (f"/api/participants/{_token(client)}/answers", {"step": 0, "value": {}, chosen: 2}),
    ]:
        response = client.post(path, json=body)
        assert response.status_code == 422
        assert "call-us-now" not in response.text, response.text
        assert all(
            part == "(a name in the request)" or isinstance(part, int) or part.isidentifier()
            for problem in response.json()["detail"]
            for part in problem["loc"]
        )
    page = client.post(f"/start?{chosen}={'v' * 300}", follow_redirects=False)
    assert page.status_code == 422 and "call-us-now" not in page.text
