"""The dashboard's Pilot page: power simulations against sample size, and the simulated crowd.

A simulation starts from a form (CSRF-protected) as its own process and stores its result; the
page lists the stored ones and shows the chosen one as a table and a figure (a PNG route).
"""

from __future__ import annotations

import asyncio
from pathlib import Path
from typing import Annotated

from fastapi import APIRouter, Form, HTTPException, Request, status
from fastapi.responses import HTMLResponse, RedirectResponse, Response

from app.api.deps import AdminPageDep, DatabaseDep, PageCsrfDep, PowerJobsDep, RuntimeDep
from app.api.flash import flash_text, redirect_done
from app.api.templating import NO_STORE, render
from app.experimenter import actions
from app.experimenter.power.compare import compare_power
from app.experimenter.power.figure import power_png
from app.experimenter.power.options import (
    DEFAULT_NS,
    DEFAULT_OBSERVER,
    DEFAULT_RUNS,
    MAX_N,
    MAX_RUNS,
    OBSERVERS,
)
from app.experimenter.power.result import PowerResult
from app.experimenter.power.runs import StoredPower, load_power, stored_power
from app.experimenter.power.studies import SERVED_STUDY, study_files, study_label
from app.experimenter.power.text import effect_sign
from app.study.definition_loader import load_definition

router = APIRouter(prefix="/admin", tags=["dashboard"], include_in_schema=False)

MAX_SIZES = 12  # sample sizes per simulation


def parse_sizes(text: str) -> list[int]:
    """Sample sizes from the form ("10 20 40" or "10, 20, 40"); ValueError saying what is
    wrong."""
    parts = text.replace(",", " ").split()
    if not parts:
        raise ValueError("give at least one sample size, e.g. 10 20 40 80")
    if len(parts) > MAX_SIZES:
        raise ValueError(f"give at most {MAX_SIZES} sample sizes")
    sizes = []
    for part in parts:
        if not part.isdigit():
            raise ValueError("each sample size is a whole number of participants")
        size = int(part)
        if not 2 <= size <= MAX_N:
            raise ValueError(f"sample sizes must lie in 2..{MAX_N}, got {size}")
        sizes.append(size)
    if len(set(sizes)) != len(sizes):
        raise ValueError("each sample size once, please")
    return sorted(sizes)


@router.get("/pilot", response_class=HTMLResponse)
async def pilot_page(
    request: Request,
    session: AdminPageDep,
    db: DatabaseDep,
    runtime: RuntimeDep,
    jobs: PowerJobsDep,
    run: int | None = None,
    compare: int | None = None,
) -> HTMLResponse:
    """Stored power simulations, the chosen (else the newest) one in full, and the form;
    ``compare``: another stored simulation beside the chosen one (e.g. another study file)."""
    study_hash = runtime.definition.hash

    def read() -> tuple[list[StoredPower], PowerResult | None, PowerResult | None, int]:
        with db.read() as s:
            stored = stored_power(s, study_hash=study_hash)
            chosen = run if run is not None else (stored[0].id if stored else None)
            result = load_power(s, run_id=chosen) if chosen is not None else None
            other = load_power(s, run_id=compare) if compare is not None else None
            return stored, result, other, actions.count_simulated(s)

    stored, result, other, simulated = await db.run(read)
    if run is not None and result is None:
        raise HTTPException(404, f"there is no power simulation {run}")
    chosen_id = run if run is not None else (stored[0].id if stored else None)
    if compare is not None and other is None:
        raise HTTPException(404, f"there is no power simulation {compare} to compare with")
    if compare is not None and (result is None or compare == chosen_id):
        raise HTTPException(
            status.HTTP_422_UNPROCESSABLE_CONTENT,
            "choose two different stored simulations to compare",
        )
    comparison = compare_power(result, other) if result and other else None
    files = study_files(runtime.definition.source)
    shown_file = result.extra.get("study_file") if result else None
    shown = next(
        (key for key, path in files.items() if shown_file and path == Path(shown_file).resolve()),
        SERVED_STUDY,
    )
    job = jobs.status()
    flash = flash_text(request)
    if flash is not None and not job.running:  # "started": not once it has finished
        flash = None
    # The form keeps the values of the simulation shown (the one just run), else the defaults.
    form = {
        "sizes": " ".join(str(n) for n in (result.ns if result else DEFAULT_NS)),
        "runs": result.runs if result else DEFAULT_RUNS,
        "seed": result.seed if result else 0,
        "observer": result.observer if result else DEFAULT_OBSERVER,
        "study": shown,
    }
    return render(
        request,
        "pilot.html",
        session=session,
        nav="pilot",
        flash=flash,
        stored=stored,
        result=result,
        chosen_id=chosen_id,
        job=job,
        simulated=simulated,
        observers=list(OBSERVERS),
        form=form,
        max_runs=MAX_RUNS,
        study_hash=study_hash,
        study_files=[(key, study_label(path)) for key, path in files.items()],
        study_label=study_label,
        served_study=SERVED_STUDY,
        compare_id=compare,
        comparison=comparison,
        effect_sign=effect_sign(result) if result is not None else "",
    )


@router.post("/pilot/power", dependencies=[PageCsrfDep])
async def start_power(
    request: Request,
    session: AdminPageDep,
    runtime: RuntimeDep,
    jobs: PowerJobsDep,
    sizes: Annotated[str, Form(max_length=200)] = "",
    runs: Annotated[int, Form(ge=1, le=MAX_RUNS)] = DEFAULT_RUNS,
    seed: Annotated[int, Form(ge=0, le=2**31 - 1)] = 0,
    observer: Annotated[str, Form(max_length=64)] = DEFAULT_OBSERVER,
    study: Annotated[str, Form(max_length=200)] = SERVED_STUDY,
) -> RedirectResponse:
    """Start a power simulation (one at a time) of the served study or of one of
    ``studies/*.toml``; the page shows its progress, then its result."""
    try:
        ns = parse_sizes(sizes)
    except ValueError as exc:
        raise HTTPException(status.HTTP_422_UNPROCESSABLE_CONTENT, str(exc)) from None
    if observer not in OBSERVERS:
        raise HTTPException(
            status.HTTP_422_UNPROCESSABLE_CONTENT,
            f"unknown observer; the observers: {', '.join(OBSERVERS)}",
        )
    files = study_files(runtime.definition.source)
    if study not in files:
        raise HTTPException(
            status.HTTP_422_UNPROCESSABLE_CONTENT,
            "unknown study file; choose the served study or one of the project's studies/*.toml "
            "from the list",
        )
    try:  # a file that does not load fails here, with its reason, not in the child process
        await asyncio.to_thread(load_definition, files[study])
    except ValueError as exc:
        raise HTTPException(
            status.HTTP_422_UNPROCESSABLE_CONTENT, f"the study file does not load: {exc}"
        ) from None
    definition = None if study == SERVED_STUDY else files[study]
    started = await asyncio.to_thread(
        jobs.start,
        ns=ns,
        runs=runs,
        seed=seed,
        observer=observer,
        definition=definition,
    )
    if not started:
        raise HTTPException(status.HTTP_409_CONFLICT, "a power simulation is running already")
    return redirect_done("/admin/pilot", "power_started")


@router.get("/pilot/power/{run_id}.png")
async def power_figure(run_id: int, session: AdminPageDep, db: DatabaseDep) -> Response:
    """The power curves of a stored simulation."""

    def read() -> PowerResult | None:
        with db.read() as s:
            return load_power(s, run_id=run_id)

    result = await db.run(read)
    if result is None:
        raise HTTPException(404, f"there is no power simulation {run_id}")
    png = await asyncio.to_thread(power_png, result)
    return Response(png, media_type="image/png", headers=NO_STORE)
