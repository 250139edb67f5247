"""What a participant does in their 3D view is stored as events, objects named by label."""

from __future__ import annotations

from fastapi.testclient import TestClient

from app.study.viewer_events import ViewerEventLog
from tests.support.admin_session import sign_in


def test_a_click_is_logged_with_the_label_of_the_object(client: TestClient) -> None:
    token = client.post("/api/participants", json={}).json()["token"]
    state = client.app.state.services  # type: ignore[attr-defined]
    log = ViewerEventLog(
        db=state.db, picks=state.picks, label_of=lambda t, i: "H" if (t, i) == (token, 8) else None
    )
    log.pick(token, 8)
    log.pick(token, 9)  # not on the table shown: no label, the id only
    sign_in(client)
    page = client.get(f"/admin/participants/{token}").text
    assert 'H <span class="muted small">(object id 8)</span>' in page
    assert "&#34;object&#34;: 9" in page or '"object": 9' in page
    assert state.picks.recent(token) == [(1, 8), (2, 9)]  # the page gets both


def test_the_app_looks_labels_up_in_the_table_shown(client: TestClient) -> None:
    token = client.post("/api/participants", json={}).json()["token"]
    state = client.app.state.services  # type: ignore[attr-defined]
    layout = state.runtime.layouts["uncluttered"]
    first = layout.objects[0]
    log = state.viewer_log
    assert log.label_of(token, first.id) == first.label
    assert log.label_of(token, 999) is None
