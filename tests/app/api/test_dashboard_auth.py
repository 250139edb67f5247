"""Sign-in, sign-out, CSRF and the rate limit; no admin route is reachable without a sign-in."""

from __future__ import annotations

import logging
import re
from collections.abc import Iterator
from typing import Any

import pytest
from fastapi.routing import APIRoute, APIWebSocketRoute
from fastapi.testclient import TestClient
from pydantic import SecretStr
from starlette.routing import Mount
from starlette.websockets import WebSocketDisconnect

from app.core.auth import COOKIE_NAME
from app.core.config import Settings
from app.main import create_app
from tests.support.admin_session import csrf_token, sign_in
from tests.support.settings import ADMIN_PASSWORD

ADMIN = ("admin", ADMIN_PASSWORD)
PUBLIC_ADMIN_ROUTES = {("GET", "/admin/login"), ("POST", "/admin/login")}


def _enrol(client: TestClient, **params: str) -> str:
    response = client.post("/api/participants", json={"url_params": params})
    assert response.status_code == 201, response.text
    return response.json()["token"]


def _routes(routes: list[Any]) -> Iterator[Any]:
    """Every route, also inside included routers (FastAPI >= 0.168 includes them lazily)."""
    for route in routes:
        included = getattr(route, "original_router", None)
        if included is not None:
            yield from _routes(included.routes)
        else:
            assert hasattr(route, "path"), f"a route the walk cannot read: {route!r}"
            yield route


def _admin_routes(client: TestClient) -> list[tuple[str, str]]:
    """(method, path) of every route with /admin in its path (pages, API, 3D frames)."""
    found = []
    for route in _routes(client.app.routes):  # type: ignore[attr-defined]
        if isinstance(route, Mount):
            continue
        path = route.path
        if "/admin" not in path:
            continue
        if isinstance(route, APIWebSocketRoute):
            found.append(("WEBSOCKET", path))
            continue
        assert isinstance(route, APIRoute), f"unexpected route type at {path}"
        found.extend((method, path) for method in sorted(route.methods - {"HEAD"}))
    return found


def _fill(path: str, token: str) -> str:
    path = path.replace("{token}", token).replace("{trial}", "0")
    return re.sub(r"\{[^}]+\}", "x", path)


def test_every_admin_route_refuses_without_sign_in(client: TestClient) -> None:
    token = _enrol(client)
    routes = _admin_routes(client)
    assert len(routes) >= 15, routes  # the walk sees the dashboard and the API
    intruders = {
        "nothing": {},
        "participant token as Bearer": {"Authorization": f"Bearer {token}"},
        "participant token as cookie": {"Cookie": f"{COOKIE_NAME}={token}"},
    }
    for method, path in routes:
        if (method, path) in PUBLIC_ADMIN_ROUTES:
            continue
        url = _fill(path, token)
        for who, headers in intruders.items():
            if method == "WEBSOCKET":
                with pytest.raises(WebSocketDisconnect):  # refused at the handshake
                    with client.websocket_connect(url, headers=headers) as ws:
                        ws.receive()
                continue
            response = client.request(method, url, headers=headers, follow_redirects=False)
            if not path.startswith("/admin"):  # the API, and the dashboard's 3D frames
                assert response.status_code == 401, (method, path, who, response.status_code)
            else:
                assert response.status_code == 303, (method, path, who, response.status_code)
                assert response.headers["location"].startswith("/admin/login")
        if method != "WEBSOCKET":  # the token as a Basic password is no key either
            basic = client.request(method, url, auth=("admin", token), follow_redirects=False)
            # (refused, or once the wrong passwords add up, held back by the rate limit)
            assert basic.status_code in (401, 303, 429), (method, path, basic.status_code)


def test_sign_in_sets_a_strict_http_only_cookie_with_an_expiry(client: TestClient) -> None:
    response = sign_in(client, next_path="/admin/participants")
    assert response.status_code == 303
    assert response.headers["location"] == "/admin/participants"
    cookie = next(
        value
        for name, value in response.headers.multi_items()
        if name == "set-cookie" and value.startswith(COOKIE_NAME + "=")
    )
    assert "HttpOnly" in cookie and "SameSite=strict" in cookie and "Max-Age=43200" in cookie
    assert "Secure" not in cookie  # plain http here
    assert client.get("/admin").status_code == 200


def test_cookies_are_secure_behind_https(settings: Settings) -> None:
    https = settings.model_copy(update={"public_url": "https://study.example.org"})
    with TestClient(create_app(https), base_url="https://testserver") as client:
        response = sign_in(client)
        assert response.status_code == 303
        assert "Secure" in response.headers["set-cookie"]


def test_wrong_password_is_refused_with_a_message(client: TestClient) -> None:
    response = sign_in(client, password="not it")
    assert response.status_code == 401
    assert "Wrong password." in response.text
    assert client.get("/admin", follow_redirects=False).status_code == 303


def test_sign_in_never_redirects_off_the_dashboard(client: TestClient) -> None:
    for target in ("//evil.example/admin", "https://evil.example/", "/study/x"):
        client.cookies.clear()
        response = sign_in(client, next_path=target)
        assert response.headers["location"] == "/admin", target


def test_sign_in_form_token_is_required(client: TestClient) -> None:
    client.get("/admin/login")
    response = client.post(
        "/admin/login", data={"password": ADMIN_PASSWORD, "login_token": "forged"}
    )
    assert response.status_code == 403
    assert client.get("/admin", follow_redirects=False).status_code == 303


def test_wrong_passwords_are_rate_limited_per_client(client: TestClient) -> None:
    for _ in range(5):
        assert sign_in(client, password="guess").status_code == 401
    limited = sign_in(client)  # even the right password waits now
    assert limited.status_code == 429
    assert "Too many wrong passwords" in limited.text
    assert int(limited.headers["retry-after"]) >= 1
    assert client.get("/admin", follow_redirects=False).status_code == 303


def test_the_password_is_never_logged(client: TestClient, caplog: pytest.LogCaptureFixture) -> None:
    with caplog.at_level(logging.DEBUG):
        sign_in(client, password="a-wrong-secret-guess")
        sign_in(client)
    text = "\n".join(record.getMessage() for record in caplog.records)
    assert ADMIN_PASSWORD not in text and "a-wrong-secret-guess" not in text


def test_sign_out_needs_csrf_and_ends_the_session(client: TestClient) -> None:
    sign_in(client)
    cookie = client.cookies.get(COOKIE_NAME)
    assert client.post("/admin/logout", data={"csrf_token": "wrong"}).status_code == 403
    token = csrf_token(client)
    response = client.post("/admin/logout", data={"csrf_token": token}, follow_redirects=False)
    assert response.status_code == 303
    assert client.get("/admin", follow_redirects=False).status_code == 303
    # The old cookie, replayed, is refused too.
    client.cookies.set(COOKIE_NAME, cookie)
    assert client.get("/admin", follow_redirects=False).status_code == 303


def test_forms_without_the_csrf_token_change_nothing(client: TestClient) -> None:
    token = _enrol(client)
    sign_in(client)
    for data in (
        {"reason": "x", "confirm": "yes"},
        {"reason": "x", "confirm": "yes", "csrf_token": "bad"},
    ):
        response = client.post(f"/admin/participants/{token}/exclude", data=data)
        assert response.status_code == 403
        assert "did not come from the dashboard" in response.text
    record = client.get("/api/admin/participants").json()["participants"][0]
    assert record["excluded"] is False


def test_api_writes_with_the_cookie_need_the_csrf_header(client: TestClient) -> None:
    sign_in(client)
    body = {"state": "paused", "quota": None}
    assert client.put("/api/admin/study/control", json=body).status_code == 403
    token = csrf_token(client)
    ok = client.put("/api/admin/study/control", json=body, headers={"X-CSRF-Token": token})
    assert ok.status_code == 200 and ok.json()["state"] == "paused"


def test_scripts_use_http_basic_without_csrf(client: TestClient) -> None:
    response = client.put("/api/admin/study/control", json={"state": "closed"}, auth=ADMIN)
    assert response.status_code == 200 and response.json()["state"] == "closed"
    assert client.get("/api/admin/study/control", auth=ADMIN).json()["state"] == "closed"


def test_wrong_basic_passwords_are_rate_limited_like_the_sign_in_form(client: TestClient) -> None:
    statuses = [
        client.get("/api/admin/participants", auth=("admin", f"guess-{i}")).status_code
        for i in range(8)
    ]
    assert statuses[:5] == [401] * 5 and set(statuses[5:]) == {429}
    limited = client.get("/api/admin/participants", auth=ADMIN)  # even the right one waits
    assert limited.status_code == 429 and int(limited.headers["retry-after"]) >= 1
    assert "too many wrong passwords" in limited.json()["detail"]
    assert sign_in(client).status_code == 429  # one limit: the form refuses too


def test_wrong_sign_ins_also_hold_back_http_basic(client: TestClient) -> None:
    for _ in range(5):
        assert sign_in(client, password="guess").status_code == 401
    client.cookies.clear()
    assert client.get("/api/admin/participants", auth=ADMIN).status_code == 429


def test_a_sign_out_holds_in_every_process_sharing_the_key(settings: Settings) -> None:
    keyed = settings.model_copy(update={"secret_key": SecretStr("one-key-for-both")})
    with TestClient(create_app(keyed)) as one, TestClient(create_app(keyed)) as other:
        sign_in(one)
        cookie = one.cookies.get(COOKIE_NAME)
        other.cookies.set(COOKIE_NAME, cookie)
        assert other.get("/admin", follow_redirects=False).status_code == 200  # one key, one db
        one.post("/admin/logout", data={"csrf_token": csrf_token(one)})
        assert other.get("/admin", follow_redirects=False).status_code == 303


def test_sign_out_everywhere_ends_every_sign_in(client: TestClient, settings: Settings) -> None:
    sign_in(client)
    first = client.cookies.get(COOKIE_NAME)
    client.cookies.clear()
    sign_in(client)
    assert "2 browser(s) signed in now" in client.get("/admin/study").text
    assert client.post("/admin/logout-everywhere", data={"csrf_token": "wrong"}).status_code == 403
    ended = client.post(
        "/admin/logout-everywhere", data={"csrf_token": csrf_token(client)}, follow_redirects=False
    )
    assert ended.status_code == 303 and ended.headers["location"] == "/admin/login"
    for cookie in (first, client.cookies.get(COOKIE_NAME) or ""):
        client.cookies.set(COOKIE_NAME, cookie)
        assert client.get("/admin", follow_redirects=False).status_code == 303
    client.cookies.clear()
    sign_in(client)  # a new sign-in works again
    assert "1 browser(s) signed in now" in client.get("/admin/study").text
