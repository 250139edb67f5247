"""The experimenter package on hand-built databases: funnel, balance, paging, exclusion,
erasure, study control; and the dashboard pages and API that show and do them."""

from __future__ import annotations

from datetime import datetime, timedelta
from typing import Any

import pytest
from fastapi.testclient import TestClient
from sqlalchemy import func, select

from app import crud
from app.core.db import Database
from app.experimenter import actions, overview, participants, records
from app.models import (
    Answer,
    AuditEntry,
    Event,
    Participant,
    Ranking,
    SectionPlay,
    Trial,
    utcnow,
)
from app.study.assignment import block_orders
from app.study.definition_loader import load_definition
from app.study.runtime import StudyRuntime
from tests.support.admin_session import csrf_token, sign_in, signed_link
from tests.support.bot import advance_to_first_play
from tests.support.settings import ADMIN_PASSWORD

ADMIN = ("admin", ADMIN_PASSWORD)
NOW = datetime(2026, 12, 15, 12, 0, tzinfo=utcnow().tzinfo)
ONLINE_S, STALLED_S = 180.0, 1800.0
ALL_TABLES = (Participant, Trial, SectionPlay, Ranking, Answer, Event)


def _db(client: TestClient) -> Database:
    return client.app.state.services.db  # type: ignore[attr-defined,no-any-return]


def _runtime(client: TestClient) -> StudyRuntime:
    return client.app.state.services.runtime  # type: ignore[attr-defined,no-any-return]


def _add(
    db: Database,
    *,
    kind: str = "live",
    status: str = "in_progress",
    step: int = 0,
    seen_ago_s: float = 10.0,
    started_ago_s: float = 3600.0,
    duration_s: float | None = None,
    excluded: bool = False,
    external_id: str | None = None,
    block_order: tuple[str, ...] = ("uncluttered",),
) -> str:
    """A participant as the study would have stored them, with one trial."""
    token = f"t{abs(hash((kind, status, step, seen_ago_s, external_id, utcnow()))):x}"
    with db.write() as session:
        pid = crud.create_participant(
            session,
            token=token,
            seed=1,
            study_hash="h",
            trials=[
                {
                    "position": 0,
                    "block": "uncluttered",
                    "target_id": 2,
                    "planner": "straight_line",
                    "is_practice": False,
                }
            ],  # fmt: skip
            block_order=list(block_order),
            kind=kind,
            external_id=external_id,
            url_params={},
            user_agent=None,
        )
        participant = session.get(Participant, pid)
        assert participant is not None
        participant.status = status
        participant.step_index = step
        participant.created_at = NOW - timedelta(seconds=started_ago_s)
        participant.last_seen_at = NOW - timedelta(seconds=seen_ago_s)
        participant.step_started_at = participant.last_seen_at
        if duration_s is not None:
            participant.completed_at = participant.created_at + timedelta(seconds=duration_s)
        if excluded:
            participant.excluded_at = NOW
            participant.exclusion_reason = "test"
    return token


def _funnels(db: Database) -> dict[str, overview.Funnel]:
    with db.read() as session:
        found = overview.funnels(session, now=NOW, online_s=ONLINE_S, stalled_s=STALLED_S)
    return {f.kind: f for f in found}


def test_funnel_counts_a_hand_built_study(client: TestClient) -> None:
    db = _db(client)
    _add(db, step=0)  # enrolled, not consented, online
    _add(db, step=3, seen_ago_s=60)  # consented, online
    _add(db, step=3, seen_ago_s=600)  # idle
    _add(db, step=5, seen_ago_s=7200)  # stalled
    _add(db, status="declined", step=0)
    _add(db, status="completed", step=20, duration_s=900)
    _add(db, status="completed", step=20, duration_s=1200, excluded=True)
    _add(db, kind="pilot", status="completed", step=20, duration_s=100)
    _add(db, kind="simulated", step=4)
    funnels = _funnels(db)
    live = funnels["live"]
    assert (live.enrolled, live.consented, live.declined) == (7, 4, 1)
    assert (live.online, live.idle, live.stalled) == (2, 1, 1)
    assert (live.completed, live.excluded) == (1, 1)
    assert (funnels["pilot"].completed, funnels["simulated"].online) == (1, 1)
    assert funnels["all"].enrolled == 9 and funnels["all"].completed == 2
    assert list(funnels) == ["all", "live", "pilot", "simulated"]


def test_durations_and_dropouts_leave_out_excluded_and_other_kinds(client: TestClient) -> None:
    db, runtime = _db(client), _runtime(client)
    for seconds in (600, 900, 1200, 3000):
        _add(db, status="completed", step=20, duration_s=seconds)
    _add(db, status="completed", step=20, duration_s=5, excluded=True)
    _add(db, kind="pilot", status="completed", step=20, duration_s=5)
    _add(db, step=5, seen_ago_s=7200)
    _add(db, step=5, seen_ago_s=7200)
    _add(db, status="declined")
    _add(db, kind="simulated", step=5, seen_ago_s=7200)  # other kinds stop elsewhere too
    _add(db, kind="pilot", step=3, seen_ago_s=7200)
    _add(db, kind="simulated", status="declined")
    _add(db, kind="simulated", status="completed", step=20, duration_s=5)
    with db.read() as session:
        durations = overview.durations(session)
        drops = overview.dropouts(
            session, steps=runtime.steps, n_practice=runtime.pages.n_practice,
            n_trials=runtime.pages.n_trials, now=NOW, stalled_s=STALLED_S,
        )  # fmt: skip
    assert durations.n == 4 and durations.median_s == pytest.approx(1050)
    assert durations.q1_s == pytest.approx(825) and durations.q3_s == pytest.approx(1650)
    assert [(d.step_index, d.stalled, d.declined) for d in drops] == [(0, 0, 1), (5, 2, 0)]
    assert drops[0].words == "consent"


def test_balance_counts_completed_live_participants_and_names_the_next_order(
    client: TestClient,
) -> None:
    db, runtime = _db(client), _runtime(client)
    orders = [tuple(b.name for b in runtime.definition.blocks)]
    with db.read() as session:
        empty = overview.balance(
            session, definition=runtime.definition, now=NOW, stalled_s=STALLED_S
        )
    assert all(b.next_candidate and b.completed == 0 for b in empty)
    _add(db, status="completed", block_order=orders[0])
    _add(db, status="completed", block_order=orders[0], excluded=True)  # not counted
    _add(db, kind="pilot", status="completed", block_order=orders[0])  # not counted
    _add(db, step=3, block_order=orders[0])  # in progress
    with db.read() as session:
        (row, *_rest) = overview.balance(
            session, definition=runtime.definition, now=NOW, stalled_s=STALLED_S
        )
    assert (row.order, row.completed, row.in_progress) == (orders[0], 1, 1)


def test_the_next_order_counts_those_in_progress_and_a_stall_frees_a_place(
    client: TestClient,
) -> None:
    db, paper = _db(client), load_definition(None)  # two blocks, counterbalanced
    first, second = block_orders(paper)

    def marked() -> set[tuple[str, ...]]:
        with db.read() as session:
            rows = overview.balance(session, definition=paper, now=NOW, stalled_s=STALLED_S)
        return {row.order for row in rows if row.next_candidate}

    _add(db, step=3, block_order=first)  # in progress, nobody completed yet: a launch
    assert marked() == {second}
    _add(db, status="completed", block_order=second)
    assert marked() == {first, second}  # one each
    _add(db, step=4, block_order=second, seen_ago_s=2 * STALLED_S, started_ago_s=3 * STALLED_S)
    assert marked() == {first, second}  # the stalled one holds no place
    _add(db, step=2, block_order=second)
    assert marked() == {first}


def _page(db: Database, runtime: StudyRuntime, **query: Any) -> participants.ParticipantPage:
    with db.read() as session:
        return participants.participants_page(
            session, participants.ParticipantQuery(**query), steps=runtime.steps,
            n_practice=runtime.pages.n_practice, n_trials=runtime.pages.n_trials, now=NOW,
            online_s=ONLINE_S, stalled_s=STALLED_S,
        )  # fmt: skip


def test_participants_are_paged_sorted_and_filtered(client: TestClient) -> None:
    db, runtime = _db(client), _runtime(client)
    for i in range(120):
        _add(db, started_ago_s=10_000 - i, external_id=f"PROLIFIC_PID:p{i:03d}")
    _add(db, kind="pilot", status="completed", duration_s=50, external_id="PROLIFIC_PID:pilot1")
    first = _page(db, runtime, per_page=50)
    assert first.total == 121 and first.pages == 3 and len(first.rows) == 50
    last = _page(db, runtime, per_page=50, page=3)
    assert len(last.rows) == 21
    seen = {r.token for p in (1, 2, 3) for r in _page(db, runtime, per_page=50, page=p).rows}
    assert len(seen) == 121  # pages neither overlap nor skip
    past = _page(db, runtime, per_page=50, page=99)  # past the last page: the last page
    assert past.query.page == 3 and {r.token for r in past.rows} == {r.token for r in last.rows}
    assert _page(db, runtime, status="declined", page=5).query.page == 1  # none match
    oldest = _page(db, runtime, sort="started", descending=False, per_page=25).rows[0]
    assert oldest.external_id == "PROLIFIC_PID:p000"
    pilots = _page(db, runtime, kind="pilot")
    assert pilots.total == 1 and pilots.rows[0].flags == ("pilot",)
    assert _page(db, runtime, search="p11").total == 10  # p110..p119
    assert _page(db, runtime, search="%").total == 0  # wildcards are literal
    assert _page(db, runtime, status="completed").rows[0].progress == "completed"
    _add(db, step=4, seen_ago_s=7200, started_ago_s=9000)  # stalled
    _add(db, step=4, seen_ago_s=600)  # idle
    assert _page(db, runtime, activity="stalled").total == 1
    assert _page(db, runtime, activity="idle").total == 1
    assert _page(db, runtime, activity="online").total == 120  # completed people are not
    by_duration = _page(db, runtime, sort="duration", descending=False, per_page=25).rows[0]
    assert by_duration.duration_s == pytest.approx(50)


@pytest.mark.parametrize(
    ("query", "message"),
    [
        ({"status": "busy"}, "status must be one of"),
        ({"kind": "robot"}, "kind must be one of"),
        ({"sort": "token"}, "sort must be one of"),
        ({"activity": "asleep"}, "activity must be one of"),
        ({"page": 0}, "page must be at least 1"),
        ({"per_page": 501}, "per_page must be one of 25, 50, 100, 250, 500"),
        ({"per_page": 7}, "per_page must be one of"),
        ({"search": "x" * 200}, "search must be at most"),
        ({"started_from": NOW, "started_to": NOW - timedelta(days=1)}, "must not be after"),
    ],
)
def test_bad_participant_queries_say_what_is_wrong(query: dict[str, Any], message: str) -> None:
    with pytest.raises(ValueError, match=message):
        participants.ParticipantQuery(**query)


def test_exclusion_flags_keeps_the_data_and_leaves_the_balance(client: TestClient) -> None:
    db = _db(client)
    token = _add(db, status="completed", block_order=("uncluttered",))
    with db.read() as session:
        assert crud.completed_block_orders(session, kind="live") == {("uncluttered",): 1}
    with db.write() as session:
        actions.exclude(session, token=token, reason="ranked everything in 1 s")
    with db.read() as session:
        assert crud.completed_block_orders(session, kind="live") == {}
        participant = session.scalars(select(Participant).where(Participant.token == token)).one()
        assert participant.exclusion_reason == "ranked everything in 1 s"
        kinds = list(
            session.scalars(select(Event.kind).where(Event.participant_id == participant.id))
        )
    assert "excluded" in kinds
    with db.write() as session, pytest.raises(actions.ActionRefused, match="already excluded"):
        actions.exclude(session, token=token, reason="again")
    with db.write() as session:
        actions.include(session, token=token, reason="checked: fine")
    with db.read() as session:
        assert crud.completed_block_orders(session, kind="live") == {("uncluttered",): 1}
    for bad, message in (("", "give a reason"), ("x" * 501, "at most 500")):
        with db.write() as session, pytest.raises(actions.ActionRefused, match=message):
            actions.exclude(session, token=token, reason=bad)


def _counts(db: Database) -> dict[str, int]:
    with db.read() as session:
        return {
            t.__tablename__: session.scalar(select(func.count()).select_from(t)) or 0
            for t in ALL_TABLES
        }


def test_erasure_removes_every_row_and_keeps_an_anonymous_audit_entry(
    client: TestClient,
) -> None:
    sign_in(client)
    db = _db(client)
    keep = _add(db, external_id="PROLIFIC_PID:keep")
    token = client.post("/api/participants", json={"url_params": {"PROLIFIC_PID": "gone1"}}).json()[
        "token"
    ]
    client.post(f"/api/participants/{token}/answers", json={"step": 0, "value": {"agree": True}})
    before = _counts(db)
    response = client.post(
        "/admin/erase", data={"csrf_token": csrf_token(client), "who": "gone1", "confirm": "yes"},
        follow_redirects=False,
    )  # fmt: skip
    assert response.status_code == 303
    after = _counts(db)
    assert after["participants"] == before["participants"] - 1
    with db.read() as session:
        assert session.scalar(select(func.count()).where(Participant.token == token)) == 0
        (entry,) = session.scalars(select(AuditEntry).where(AuditEntry.action == "erased"))
        assert entry.detail["rows"]["participants"] == 1 and entry.detail["rows"]["answers"] == 1
        text = str(entry.detail)
    assert token not in text and "gone1" not in text
    # Nothing of the erased participant is left anywhere; the other one is untouched.
    assert all(after[name] < before[name] for name in ("trials", "answers", "events"))
    assert client.get(f"/admin/participants/{keep}").status_code == 200
    assert client.get(f"/admin/participants/{token}").status_code == 404


def test_erasure_by_an_unknown_id_or_unconfirmed_changes_nothing(client: TestClient) -> None:
    sign_in(client)
    _add(_db(client), external_id="PROLIFIC_PID:a")
    before = _counts(_db(client))
    csrf = csrf_token(client)
    unknown = client.post(
        "/admin/erase", data={"csrf_token": csrf, "who": "nobody", "confirm": "yes"}
    )
    assert unknown.status_code == 404 and "no participant has this" in unknown.text
    unconfirmed = client.post("/admin/erase", data={"csrf_token": csrf, "who": "a"})
    assert unconfirmed.status_code == 422 and "confirmation" in unconfirmed.text
    assert _counts(_db(client)) == before


def test_a_refused_action_has_the_same_status_in_the_api_and_the_dashboard(
    client: TestClient,
) -> None:
    token = client.post("/api/participants", json={}).json()["token"]
    body = {"reason": "ranked everything in 1 s"}
    path = f"/participants/{token}/exclude"
    assert client.post(f"/api/admin{path}", json=body, auth=ADMIN).status_code == 204
    again = client.post(f"/api/admin{path}", json=body, auth=ADMIN)
    assert again.status_code == 409 and "already excluded" in again.json()["detail"]
    nobody = client.post("/api/admin/participants/nobody/exclude", json=body, auth=ADMIN)
    assert nobody.status_code == 404
    sign_in(client)
    form = {"csrf_token": csrf_token(client), "confirm": "yes", **body}
    page = client.post(f"/admin{path}", data=form)
    assert page.status_code == 409 and "already excluded" in page.text
    assert page.headers["content-type"].startswith("text/html")  # the dashboard's problem page
    assert client.post("/admin/participants/nobody/exclude", data=form).status_code == 404


def test_pause_and_close_refuse_new_live_participants_only(client: TestClient) -> None:
    first = client.post("/api/participants", json={"url_params": {"PROLIFIC_PID": "r1"}})
    assert first.status_code == 201
    for state, words in (("paused", "paused"), ("closed", "closed")):
        assert (
            client.put("/api/admin/study/control", json={"state": state}, auth=ADMIN).status_code
            == 200
        )
        refused = client.post("/api/participants", json={"url_params": {"PROLIFIC_PID": "new"}})
        assert refused.status_code == 403 and words in refused.json()["detail"]
        page = client.get("/")
        assert page.status_code == 403 and words in page.text
        again = client.post("/api/participants", json={"url_params": {"PROLIFIC_PID": "r1"}})
        assert again.status_code == 200  # a returning participant resumes
        unsigned = client.post("/api/participants", json={"url_params": {"pilot": "1"}})
        assert unsigned.status_code == 403 and words in unsigned.json()["detail"]  # a live one
        pilot = client.post("/api/participants", json={"url_params": signed_link(client, "pilot")})
        assert pilot.status_code == 201
        simulated_link = signed_link(client, "simulated")
        simulated = client.post("/api/participants", json={"url_params": simulated_link})
        assert simulated.status_code == 201
        assert client.get("/", params=simulated_link).status_code == 200
    client.put("/api/admin/study/control", json={"state": "open"}, auth=ADMIN)
    assert client.post("/api/participants", json={}).status_code == 201
    kinds = [
        p["kind"] for p in client.get("/api/admin/participants", auth=ADMIN).json()["participants"]
    ]
    assert kinds == ["live", "simulated", "pilot", "simulated", "pilot", "live"]  # newest first


def test_the_quota_counts_completed_and_in_progress_live_participants(
    client: TestClient,
) -> None:
    db = _db(client)
    _add(db, status="completed", seen_ago_s=1)
    _add(db, step=3, seen_ago_s=1)  # in progress (seen just now in real time: see below)
    _add(db, step=3, seen_ago_s=10 * 86400 * 365)  # stalled long ago: does not count
    _add(db, status="completed", excluded=True)  # excluded: does not count
    with db.write() as session:  # the hand-built times are around NOW; make them current
        session.execute(
            Participant.__table__.update()
            .where(Participant.last_seen_at > NOW - timedelta(days=1))
            .values(last_seen_at=utcnow())
        )
    assert (
        client.put(
            "/api/admin/study/control", json={"state": "open", "quota": 3}, auth=ADMIN
        ).status_code
        == 200
    )
    assert client.post("/api/participants", json={}).status_code == 201  # the third
    full = client.post("/api/participants", json={})
    assert full.status_code == 403 and "all the participants it needs" in full.json()["detail"]
    assert client.post("/api/participants", json={"url_params": {"pilot": "1"}}).status_code == 403
    pilot = client.post("/api/participants", json={"url_params": signed_link(client, "pilot")})
    assert pilot.status_code == 201
    bad = client.put("/api/admin/study/control", json={"state": "open", "quota": 0}, auth=ADMIN)
    assert bad.status_code == 422


def test_completers_are_listed_without_the_parameter_name(client: TestClient) -> None:
    db = _db(client)
    _add(db, status="completed", duration_s=10, external_id="PROLIFIC_PID:aaa")
    _add(db, status="completed", duration_s=20, external_id="PROLIFIC_PID:bbb", excluded=True)
    _add(db, status="in_progress", external_id="PROLIFIC_PID:ccc")
    _add(db, kind="pilot", status="completed", duration_s=5, external_id="PROLIFIC_PID:ddd")
    assert client.get("/api/admin/completers", auth=ADMIN).json() == {"external_ids": ["aaa"]}
    sign_in(client)
    download = client.get("/admin/completers.txt")
    assert download.text == "aaa\n"
    assert "attachment" in download.headers["content-disposition"]


def test_a_participants_record_names_objects_by_label(client: TestClient) -> None:
    runtime = _runtime(client)
    token = client.post("/api/participants", json={}).json()["token"]
    advance_to_first_play(client, token)
    with _db(client).read() as session:
        detail = records.participant_detail(session, runtime=runtime, token=token)
    assert detail is not None
    assert detail.check == {"webgl": True, "width": 1400, "height": 900}
    assert detail.progress.startswith("practice") or detail.progress.startswith("motion 1 of")
    layout = runtime.layouts[detail.trials[0].block]
    ranked = records.ranked_objects(
        layout, [o.id for o in layout.objects][:2], detail.trials[0].target_id
    )
    assert [r.label for r in ranked] == [o.label for o in layout.objects][:2]
    sign_in(client)
    page = client.get(f"/admin/participants/{token}")
    assert page.status_code == 200 and "1400 × 900 px" in page.text
    assert detail.trials[0].target_label in page.text
    # The scripted participant's check does not say how its browser draws WebGL.
    assert "3D drawn in software</dt><dd>not reported</dd>" in page.text
    software = client.post("/api/participants", json={}).json()["token"]
    screen = {"webgl": True, "width": 1400, "height": 900, "software_gl": True}
    for step, value in enumerate(({"agree": True}, screen)):
        client.post(f"/api/participants/{software}/answers", json={"step": step, "value": value})
    shown = client.get(f"/admin/participants/{software}").text
    assert "3D drawn in software</dt><dd>yes: no multisampling" in shown


def test_dashboard_pages_render_and_bad_filters_are_explained(client: TestClient) -> None:
    _add(_db(client), status="completed", duration_s=100)
    sign_in(client)
    for path, text in (
        ("/admin", "Funnel"),
        ("/admin/participants?sort=duration&order=asc&kind=live", "1 participant(s) match"),
        ("/admin/study", "Audit log"),
    ):
        response = client.get(path)
        assert response.status_code == 200 and text in response.text, path
        assert response.headers["cache-control"] == "no-store"
    bad = client.get("/admin/participants?from=yesterday")
    assert bad.status_code == 422 and "YYYY-MM-DD" in bad.text
    bad_sort = client.get("/admin/participants?sort=nope")
    assert bad_sort.status_code == 422 and "sort must be one of" in bad_sort.text


def test_api_lists_participants_a_page_at_a_time(client: TestClient) -> None:
    for _ in range(5):
        _add(_db(client))
    page = client.get("/api/admin/participants?limit=2&offset=1", auth=ADMIN).json()
    assert (page["enrolled"], page["total"], page["limit"], page["offset"]) == (5, 5, 2, 1)
    assert len(page["participants"]) == 2
    assert client.get("/api/admin/participants?limit=0", auth=ADMIN).status_code == 422
    assert client.get("/api/admin/participants?colour=red", auth=ADMIN).status_code == 422
    summary = client.get("/api/admin/overview", auth=ADMIN).json()
    assert summary["funnels"][0]["kind"] == "all" and summary["funnels"][0]["enrolled"] == 5


def test_steps_read_in_words_and_a_trials_steps_are_one_stage() -> None:
    from app.experimenter.progress import progress_words, stage_words, step_words
    from app.study.flow import Step

    words = {"n_practice": 1, "n_trials": 30}
    assert step_words(Step("play", 12, 2), **words) == "motion 12 of 30 · section 2"
    assert step_words(Step("rank", 0, 1), **words) == "practice · ranking after section 1"
    assert step_words(Step("question", item="open"), **words) == "question 'open'"
    assert stage_words(Step("play", 12, 1), **words) == stage_words(Step("rank", 12, 2), **words)
    assert stage_words(Step("check"), **words) == "browser check"
    steps = (Step("consent"), Step("done"))
    assert progress_words(steps, 0, "declined", **words) == "declined consent"
    assert progress_words(steps, 99, "in_progress", **words) == "completion page"


def test_api_actions_say_unknown_participant_or_conflict(client: TestClient) -> None:
    token = client.post("/api/participants", json={}).json()["token"]
    body = {"reason": "test"}
    unknown = client.post("/api/admin/participants/nobody/exclude", json=body, auth=ADMIN)
    assert unknown.status_code == 404 and "no participant" in unknown.json()["detail"]
    path = f"/api/admin/participants/{token}/exclude"
    assert client.post(path, json=body, auth=ADMIN).status_code == 204
    again = client.post(path, json=body, auth=ADMIN)
    assert again.status_code == 409 and "already excluded" in again.json()["detail"]


def test_one_status_word_and_the_older_one_as_a_filter(client: TestClient) -> None:
    db = _db(client)
    _add(db, step=3)
    _add(db, status="completed")
    sign_in(client)
    for word in ("in_progress", "active", "in progress"):
        page = client.get("/admin/participants", params={"status": word})
        assert page.status_code == 200, word
        assert page.text.count("<td>in progress</td>") == 1, word
    assert "completed</td>" not in client.get("/admin/participants?status=active").text
    refused = client.get("/admin/participants", params={"status": "running"})
    assert refused.status_code == 422 and "in_progress, declined, completed" in refused.text
