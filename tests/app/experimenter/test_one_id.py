"""One id: the export's participant_id (P00021, from the participant's stored row id) is what
the dashboard's list, participant page and replay page show, what its search finds, and what
the erasure form takes."""

from __future__ import annotations

import csv
from pathlib import Path

import pytest
from fastapi.testclient import TestClient
from sqlalchemy import select

from app.core.db import Database
from app.experimenter import actions
from app.experimenter.export import write_export
from app.experimenter.pseudonym import key_of_pseudonym, pseudonym_of
from app.models import Participant
from tests.support.admin_session import sign_in
from tests.support.bot import walk


def _ids(db: Database) -> dict[str, str]:
    """token -> pseudonym, from the stored row ids."""
    with db.read() as session:
        rows = session.execute(select(Participant.token, Participant.id)).all()
    return {token: pseudonym_of(number) for token, number in rows}


@pytest.mark.parametrize(
    ("text", "number"),
    [("P00021", 21), ("p00021", 21), (" P00021 ", 21), ("P100000", 100000), ("p21", None),
     ("P0021", None), ("00021", None), ("PP00021", None), ("P00021x", None), ("", None),
     ("PROLIFIC_PID:5f3", None)],
)  # fmt: skip
def test_a_pseudonym_names_a_row_id(text: str, number: int | None) -> None:
    assert key_of_pseudonym(text) == number
    if number is not None:
        assert key_of_pseudonym(pseudonym_of(number)) == number


def test_the_dashboard_and_the_export_know_a_person_by_the_same_id(
    client: TestClient, tmp_path: Path
) -> None:
    run = walk(client, url_params={"PROLIFIC_PID": "pp-77"})
    walk(client)
    db = client.app.state.services.db  # type: ignore[attr-defined]
    write_export(db, client.app.state.services.runtime, tmp_path / "out")  # type: ignore[attr-defined]
    with (tmp_path / "out" / "participants.csv").open(encoding="utf-8") as f:
        exported = {row["participant_id"] for row in csv.DictReader(f)}
    ids = _ids(db)
    assert exported == set(ids.values())
    mine = ids[run.token]
    sign_in(client)
    listing = client.get("/admin/participants").text
    assert all(f"<code>{pseudonym}</code>" in listing for pseudonym in ids.values())
    for search in (mine, mine.lower(), f" {mine} "):
        found = client.get("/admin/participants", params={"search": search})
        assert "1 participant(s) match" in found.text, search
        assert f'href="/admin/participants/{run.token}"' in found.text
    assert (
        "0 participant(s) match"
        in client.get("/admin/participants", params={"search": "P99999"}).text
    )
    page = client.get(f"/admin/participants/{run.token}").text
    assert f"<h1>Participant <code>{mine}</code>" in page
    assert f"<title>Participant {mine}" in page
    replay = client.get(f"/admin/participants/{run.token}/replay/1")
    assert replay.status_code == 200 and f"What participant <code>{mine}</code>" in replay.text


def test_the_erasure_form_takes_the_participant_id(client: TestClient) -> None:
    run = walk(client)
    db = client.app.state.services.db  # type: ignore[attr-defined]
    mine = _ids(db)[run.token]
    with db.read() as session:
        assert actions.find_token(session, token_or_external_id=mine) == run.token
        assert actions.find_token(session, token_or_external_id=mine.lower()) == run.token
        with pytest.raises(actions.ParticipantNotFound, match="participant id"):
            actions.find_token(session, token_or_external_id="P99999")
    with db.write() as session:  # an external id that reads as someone's participant id
        other = session.scalars(select(Participant).where(Participant.token != run.token)).first()
        assert other is not None
        other.external_id = f"participant_label:{mine}"
    with db.read() as session, pytest.raises(actions.ActionRefused, match="several"):
        actions.find_token(session, token_or_external_id=mine)
