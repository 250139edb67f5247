"""Signing in to the dashboard the way a browser does (form token, then the password)."""

from __future__ import annotations

import re

import httpx
from fastapi.testclient import TestClient

from tests.support.settings import ADMIN_PASSWORD

LOGIN_TOKEN = re.compile(r'name="login_token" value="([^"]+)"')
CSRF = re.compile(r'name="csrf_token" value="([^"]+)"')


def sign_in(
    client: TestClient | httpx.Client, password: str = ADMIN_PASSWORD, next_path: str = "/admin"
) -> httpx.Response:
    """GET the sign-in form, POST it; the response (a 303 on success) is not followed."""
    form = client.get("/admin/login", params={"next": next_path})
    match = LOGIN_TOKEN.search(form.text)
    assert match, form.text[:500]
    return client.post(
        "/admin/login",
        data={"password": password, "next": next_path, "login_token": match.group(1)},
        follow_redirects=False,
    )


def csrf_token(client: TestClient | httpx.Client, page: str = "/admin") -> str:
    """The session's CSRF token, as a signed-in page carries it."""
    match = CSRF.search(client.get(page).text)
    assert match, "the page has no CSRF token (not signed in?)"
    return match.group(1)


def signed_link(client: TestClient | httpx.Client, kind: str) -> dict[str, str]:
    """The study's signed link parameter of a pilot or simulated participant (admin API)."""
    links = client.get("/api/admin/study/signed-links", auth=("admin", ADMIN_PASSWORD))
    assert links.status_code == 200, links.text
    return dict(links.json()[kind])
