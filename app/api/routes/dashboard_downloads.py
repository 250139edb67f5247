"""The dashboard's Downloads page: the whole export as one zip, made and sent in bounded memory."""

from __future__ import annotations

import asyncio
import shutil
from datetime import UTC, datetime

from fastapi import APIRouter, Request
from fastapi.responses import FileResponse, HTMLResponse
from starlette.background import BackgroundTask

from app.api.deps import AdminPageDep, DatabaseDep, RuntimeDep, SettingsDep
from app.api.routes.dashboard_analysis import SelectionDep
from app.api.templating import render
from app.experimenter import columns
from app.experimenter.export import FILES, export_zip
from app.experimenter.selection import SWITCHES, Person, command, included, left_out, people_in

router = APIRouter(prefix="/admin", tags=["dashboard"], include_in_schema=False)


@router.get("/downloads", response_class=HTMLResponse)
async def downloads_page(
    request: Request,
    session: AdminPageDep,
    db: DatabaseDep,
    runtime: RuntimeDep,
    selection: SelectionDep,
) -> HTMLResponse:
    """What the export holds, whose rankings its analysis counts, and the download button."""

    def read() -> list[Person]:
        with db.read() as s:
            return people_in(s)

    people = await db.run(read)
    size = runtime.definition.ranking_size
    n_included, n_ranked = included(people, selection)
    return render(
        request,
        "downloads.html",
        session=session,
        nav="downloads",
        files=FILES,
        response_columns=columns.response_columns(size),
        participant_columns=columns.PARTICIPANT_COLUMNS,
        selection=selection,
        switches=SWITCHES,
        command=command("export", selection),
        n_people=len(people),
        n_included=n_included,
        n_ranked=n_ranked,
        left=left_out(people, selection),
    )


@router.get("/downloads/study-export.zip")
async def download_zip(
    session: AdminPageDep,
    db: DatabaseDep,
    runtime: RuntimeDep,
    settings: SettingsDep,
    selection: SelectionDep,
    external_ids: bool = False,
) -> FileResponse:
    """Every export file in one zip; external ids hashed unless asked for (?external_ids=true);
    the analysis parts of the participants the switches choose (as the Analysis page's).

    Written to a temporary file on a worker thread (a large study takes seconds and must not
    hold up the participants' requests), sent from disk, then deleted.
    """
    archive = await asyncio.to_thread(
        export_zip,
        db,
        runtime,
        with_external_ids=external_ids,
        required_external_param=settings.require_external_id,
        selection=selection,
    )
    stamp = datetime.now(UTC).strftime("%Y%m%d-%H%M%S")
    return FileResponse(
        archive,
        media_type="application/zip",
        filename=f"{runtime.definition.name}-{stamp}.zip",
        headers={"Cache-Control": "no-store"},
        background=BackgroundTask(shutil.rmtree, archive.parent, ignore_errors=True),
    )
