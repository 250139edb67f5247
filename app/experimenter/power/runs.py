"""The stored power simulations (``crud.power_runs``), as the Pilot page lists and shows them."""

from __future__ import annotations

import math
from dataclasses import dataclass

from sqlalchemy.orm import Session

from app import crud
from app.experimenter.power.result import PowerResult
from app.experimenter.power.studies import study_label


@dataclass(frozen=True)
class StoredPower:
    """A stored power simulation, as the page lists it."""

    id: int
    created_at: object
    observer: str
    ns: tuple[int, ...]
    runs: int
    seed: int
    seconds: float
    current_study: bool  # run on the study the server runs now
    study: str = ""  # its study file (study_label), "" when the result does not say


def stored_power(session: Session, *, study_hash: str, limit: int = 20) -> list[StoredPower]:
    """The latest stored power simulations, newest first."""
    return [
        StoredPower(
            id=row.id,
            created_at=row.created_at,
            observer=row.observer,
            ns=tuple(row.result.get("ns", ())),
            runs=row.runs,
            seed=row.seed,
            seconds=float(row.result.get("seconds", math.nan)),
            current_study=row.study_hash == study_hash,
            study=study_label(row.result["study_file"]) if row.result.get("study_file") else "",
        )
        for row in crud.power_runs(session, limit=limit)
    ]


def load_power(session: Session, *, run_id: int) -> PowerResult | None:
    """One stored power simulation's result, or None if there is no such run."""
    row = crud.get_power_run(session, run_id=run_id)
    return None if row is None else PowerResult.from_dict(row.result)
