"""The dashboard's messages after an action come from a fixed set (app/api/flash.py)."""

from __future__ import annotations

import pytest
from fastapi.testclient import TestClient

from app.api.flash import MESSAGES, redirect_done
from tests.support.admin_session import csrf_token, sign_in


def test_an_action_redirects_to_a_message_by_name(client: TestClient) -> None:
    sign_in(client)
    done = client.post(
        "/admin/study/control",
        data={"state": "paused", "quota": "40", "csrf_token": csrf_token(client)},
        follow_redirects=False,
    )
    assert done.headers["location"] == "/admin/study?done=study_control_quota&state=paused&quota=40"
    assert "The study is paused, quota 40." in client.get(done.headers["location"]).text


@pytest.mark.parametrize(
    "query",
    [
        "flash=Your+account+is+locked.+Call++1-555-0100",  # the old free text
        "done=Your+account+is+locked",
        "done=erased&rows=call+us",
        "done=erased&rows=-1",
        "done=erased&rows=1234567890",
        "done=study_control&state=hacked",
        "done=erased",  # a value missing
    ],
)
def test_a_crafted_link_puts_no_words_on_a_page(client: TestClient, query: str) -> None:
    sign_in(client)
    page = client.get(f"/admin/study?{query}").text
    assert 'class="flash"' not in page
    assert "locked" not in page and "call us" not in page and "hacked" not in page


def test_messages_are_made_with_their_values_only() -> None:
    assert (
        redirect_done("/admin", "erased", rows=3).headers["location"] == "/admin?done=erased&rows=3"
    )
    with pytest.raises(KeyError, match="no dashboard message"):
        redirect_done("/admin", "anything")
    with pytest.raises(ValueError, match="takes"):
        redirect_done("/admin", "erased")
    assert all(message.endswith(".") for message in MESSAGES.values())
