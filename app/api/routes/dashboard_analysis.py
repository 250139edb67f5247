"""The dashboard's Analysis page: descriptives, the paper's tests, the mixed models, figures.

The switches (a GET form) choose whose rankings count; the figures are PNGs from their own
routes with the same switches (the CSP allows images from 'self' only, no inline scripts).
Reading is one short transaction; the statistics run on a worker thread.
"""

from __future__ import annotations

import asyncio
from dataclasses import dataclass
from typing import Annotated, Any

from fastapi import APIRouter, Depends, HTTPException, Query, Request
from fastapi.responses import HTMLResponse, Response

from app.api.deps import AdminPageDep, AnalysisCacheDep, DatabaseDep, RuntimeDep
from app.api.templating import NO_STORE, render
from app.experimenter import figures
from app.experimenter.analysis import AnalysisResult, Selection
from app.experimenter.analysis_cache import AnalysisCache, data_version
from app.experimenter.dataset import load_frames
from app.experimenter.report import analyse_study
from app.experimenter.selection import command, people_of, query
from app.experimenter.tables import empty_note
from app.study.runtime import StudyRuntime

router = APIRouter(prefix="/admin", tags=["dashboard"], include_in_schema=False)

Switch = Annotated[bool, Query()]


def _selection(
    pilots: Switch = False,
    simulated: Switch = False,
    excluded: Switch = False,
    incomplete: Switch = False,
) -> Selection:
    """Whose rankings count, from the page's switches (a dependency of both routes)."""
    return Selection(
        include_pilots=pilots,
        include_simulated=simulated,
        include_excluded=excluded,
        include_incomplete=incomplete,
    )


SelectionDep = Annotated[Selection, Depends(_selection)]


@dataclass(frozen=True)
class Analysed:
    result: AnalysisResult
    n_people: int
    nobody: str  # "" when rankings matched, else who exists and which box includes them


async def _analysis(
    cache: AnalysisCache, db: Any, runtime: StudyRuntime, selection: Selection, *, models: bool
) -> Analysed:
    """The analysis (with the number of participants, and who exists when nobody matched)
    for this state of the data, computed on a worker thread the first time and kept: reading
    thousands of participants and fitting models takes seconds, and must not hold up the
    participants' requests."""

    def version() -> tuple[Any, ...]:
        with db.read() as s:
            return data_version(s)

    key = (await db.run(version), selection, models)

    def compute() -> Analysed:
        with db.read() as s:
            responses, participants = load_frames(s, runtime)
        result = analyse_study(
            responses, participants, runtime.definition, selection, models=models
        )
        nobody = empty_note(result, people_of(responses, participants), page=True)
        return Analysed(result, len(participants), nobody)

    return await asyncio.to_thread(cache.get, key, compute)  # type: ignore[no-any-return]


@router.get("/analysis", response_class=HTMLResponse)
async def analysis_page(
    request: Request,
    session: AdminPageDep,
    db: DatabaseDep,
    runtime: RuntimeDep,
    cache: AnalysisCacheDep,
    selection: SelectionDep,
    models: Switch = False,
) -> HTMLResponse:
    """The analysis of the chosen participants' rankings (the mixed models when asked)."""
    analysed = await _analysis(cache, db, runtime, selection, models=models)
    return render(
        request,
        "analysis.html",
        session=session,
        nav="analysis",
        result=analysed.result,
        selection=selection,
        n_people=analysed.n_people,
        nobody=analysed.nobody,
        models=models,
        query=query(selection),
        command=command("report", selection),
        figure_names=figures.FIGURES,
        figure_titles=figures.TITLES,
        figure_caption=figures.caption(analysed.result),
    )


@router.get("/analysis/figures/{name}.png")
async def analysis_figure(
    request: Request,
    name: str,
    session: AdminPageDep,
    db: DatabaseDep,
    runtime: RuntimeDep,
    cache: AnalysisCacheDep,
    selection: SelectionDep,
) -> Response:
    """One figure of the analysis page as a PNG (the models are not fitted for it)."""
    if name not in figures.FIGURES:
        raise HTTPException(
            404, f"there is no such figure; the figures: {', '.join(figures.FIGURES)}"
        )
    analysed = await _analysis(cache, db, runtime, selection, models=False)
    png = await asyncio.to_thread(figures.figure_png, analysed.result, name)
    return Response(png, media_type="image/png", headers=NO_STORE)
