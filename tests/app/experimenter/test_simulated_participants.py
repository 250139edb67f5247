"""Simulated participants: enrolled from the study's signed simulated link, deleted all at
once (dashboard, API)."""

from __future__ import annotations

from fastapi.testclient import TestClient
from sqlalchemy import func, select

from app.core.db import Database
from app.experimenter.actions import ERASED_TABLES
from app.models import Answer, AuditEntry, Event, Participant, Ranking, SectionPlay, Trial
from tests.support.admin_session import csrf_token, sign_in, signed_link
from tests.support.bot import walk
from tests.support.settings import ADMIN_PASSWORD

ADMIN = ("admin", ADMIN_PASSWORD)


def _db(client: TestClient) -> Database:
    return client.app.state.services.db  # type: ignore[attr-defined,no-any-return]


def _rows_by_kind(db: Database) -> dict[str, dict[str, int]]:
    """Rows of every participant table, per kind of the participant they belong to."""
    by_trial = Participant.id == Trial.participant_id
    queries = {
        "participants": select(Participant.kind, func.count()),
        "trials": select(Participant.kind, func.count()).join(Trial, by_trial),
        "section_plays": select(Participant.kind, func.count())
        .join(Trial, by_trial)
        .join(SectionPlay, SectionPlay.trial_id == Trial.id),
        "rankings": select(Participant.kind, func.count())
        .join(Trial, by_trial)
        .join(Ranking, Ranking.trial_id == Trial.id),
        "answers": select(Participant.kind, func.count()).join(
            Answer, Answer.participant_id == Participant.id
        ),
        "events": select(Participant.kind, func.count()).join(
            Event, Event.participant_id == Participant.id
        ),
    }
    counts: dict[str, dict[str, int]] = {}
    with db.read() as session:
        for table, query in queries.items():
            for kind, n in session.execute(query.group_by(Participant.kind)):
                counts.setdefault(kind, dict.fromkeys(queries, 0))[table] = n
        for model in (Participant, Trial, SectionPlay, Ranking, Answer, Event):  # no orphans
            total = session.scalar(select(func.count()).select_from(model))
            assert total == sum(c[model.__tablename__] for c in counts.values())
    return counts


def _study_with_every_kind(client: TestClient) -> dict[str, dict[str, int]]:
    """A simulated participant who completed, one who consented (enrolled by the welcome page's
    Start button), a pilot and live ones with answers; the rows per kind."""
    simulated = signed_link(client, "simulated")
    walk(client, url_params=simulated)  # the walk also enrols a live participant
    started = client.post("/start", params=simulated, follow_redirects=False)
    tokens = [started.headers["location"].removeprefix("/study/")]
    for params in (signed_link(client, "pilot"), {"PROLIFIC_PID": "real-1"}):
        tokens.append(client.post("/api/participants", json={"url_params": params}).json()["token"])
    for token in tokens:
        answer = {"step": 0, "value": {"agree": True}}
        assert client.post(f"/api/participants/{token}/answers", json=answer).status_code == 201
    before = _rows_by_kind(_db(client))
    assert before["simulated"]["participants"] == 2 and before["simulated"]["rankings"] == 4
    assert before["simulated"]["answers"] == 6 and before["simulated"]["section_plays"] == 6
    assert set(before) == {"live", "pilot", "simulated"}
    return before


def test_the_dashboard_deletes_every_simulated_participant_and_nobody_else(
    client: TestClient,
) -> None:
    before = _study_with_every_kind(client)
    sign_in(client)
    assert "2 simulated participant(s)" in client.get("/admin/study").text
    pilot_page = client.get("/admin/pilot").text
    assert "holds 2 simulated participants" in pilot_page and "Delete simulated" in pilot_page
    response = client.post(
        "/admin/erase-simulated",
        data={"csrf_token": csrf_token(client), "confirm": "yes"},
        follow_redirects=False,
    )
    assert response.status_code == 303
    rows = sum(before["simulated"].values())
    page = client.get(response.headers["location"]).text
    assert f"2 simulated participant(s) deleted ({rows} rows)." in page
    assert "Delete simulated" not in page  # none left to delete
    assert "holds 0 simulated participants" in client.get("/admin/pilot").text
    after = _rows_by_kind(_db(client))
    assert "simulated" not in after
    assert after == {kind: before[kind] for kind in ("live", "pilot")}
    with _db(client).read() as session:
        (entry,) = session.scalars(select(AuditEntry))
    assert entry.action == "erased_simulated"
    assert entry.detail == {"rows": before["simulated"]}


def test_the_dashboards_deletion_needs_its_csrf_token_and_the_confirmation(
    client: TestClient,
) -> None:
    before = _study_with_every_kind(client)
    sign_in(client)
    forged = client.post("/admin/erase-simulated", data={"csrf_token": "x", "confirm": "yes"})
    assert forged.status_code == 403
    unconfirmed = client.post("/admin/erase-simulated", data={"csrf_token": csrf_token(client)})
    assert unconfirmed.status_code == 422 and "confirmation" in unconfirmed.text
    client.cookies.clear()
    signed_out = client.post(
        "/admin/erase-simulated", data={"confirm": "yes"}, follow_redirects=False
    )
    assert signed_out.status_code == 303
    assert signed_out.headers["location"].startswith("/admin/login")
    assert _rows_by_kind(_db(client)) == before


def test_the_admin_api_deletes_the_simulated_kind_in_one_call(client: TestClient) -> None:
    before = _study_with_every_kind(client)
    assert client.delete("/api/admin/participants", params={"kind": "simulated"}).status_code == 401
    for kind in ("live", "pilot", "everyone"):
        refused = client.delete("/api/admin/participants", params={"kind": kind}, auth=ADMIN)
        assert refused.status_code == 422 and "one by one" in refused.json()["detail"]
    missing = client.delete("/api/admin/participants", auth=ADMIN)
    assert missing.status_code == 422
    sign_in(client)  # the dashboard's cookie alone is no key for a write
    assert client.delete("/api/admin/participants", params={"kind": "simulated"}).status_code == 403
    assert _rows_by_kind(_db(client)) == before
    response = client.delete(
        "/api/admin/participants",
        params={"kind": "simulated"},
        headers={"X-CSRF-Token": csrf_token(client)},
    )
    assert response.status_code == 200, response.text
    body = response.json()
    assert body["kind"] == "simulated" and body["deleted"] == 2
    assert body["rows"] == before["simulated"] and set(body["rows"]) == set(ERASED_TABLES)
    assert _rows_by_kind(_db(client)) == {kind: before[kind] for kind in ("live", "pilot")}
    client.cookies.clear()
    again = client.delete("/api/admin/participants", params={"kind": "simulated"}, auth=ADMIN)
    assert again.status_code == 200 and again.json()["deleted"] == 0
    with _db(client).read() as session:  # the call that deleted nothing logged nothing
        assert session.scalar(select(func.count()).select_from(AuditEntry)) == 1


def test_one_participants_record_by_token(client: TestClient) -> None:
    simulated = signed_link(client, "simulated")
    run = walk(client, url_params=simulated)
    record = client.get(f"/api/admin/participants/{run.token}", auth=ADMIN)
    assert record.status_code == 200
    body = record.json()
    assert body["token"] == run.token and body["kind"] == "simulated"
    assert body["status"] == "completed" and body["url_params"] == simulated
    listed = client.get("/api/admin/participants", auth=ADMIN).json()["participants"]
    assert body == next(p for p in listed if p["token"] == run.token)
    unknown = client.get("/api/admin/participants/not-a-token", auth=ADMIN)
    assert (
        unknown.status_code == 404 and unknown.json()["detail"] == "no participant has this token"
    )
    assert client.get(f"/api/admin/participants/{run.token}").status_code == 401
