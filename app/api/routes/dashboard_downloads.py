"""The dashboard's Downloads page: the whole export as one zip, made and sent in bounded memory."""

from __future__ import annotations

import asyncio
import shutil
from datetime import UTC, datetime

from fastapi import APIRouter, Request
from fastapi.responses import FileResponse, HTMLResponse
from starlette.background import BackgroundTask

from app.api.deps import AdminPageDep, DatabaseDep, RuntimeDep, SettingsDep
from app.api.templating import render
from app.experimenter import columns
from app.experimenter.export import FILES, export_zip

router = APIRouter(prefix="/admin", tags=["dashboard"], include_in_schema=False)


@router.get("/downloads", response_class=HTMLResponse)
def downloads_page(request: Request, session: AdminPageDep, runtime: RuntimeDep) -> HTMLResponse:
    """What the export holds, and the button that downloads it."""
    size = runtime.definition.ranking_size
    return render(
        request,
        "downloads.html",
        session=session,
        nav="downloads",
        files=FILES,
        response_columns=columns.response_columns(size),
        participant_columns=columns.PARTICIPANT_COLUMNS,
    )


@router.get("/downloads/study-export.zip")
async def download_zip(
    session: AdminPageDep,
    db: DatabaseDep,
    runtime: RuntimeDep,
    settings: SettingsDep,
    external_ids: bool = False,
) -> FileResponse:
    """Every export file in one zip; external ids hashed unless asked for (?external_ids=true).

    Written to a temporary file on a worker thread (a large study takes seconds and must not
    hold up the participants' requests), sent from disk, then deleted.
    """
    archive = await asyncio.to_thread(
        export_zip,
        db,
        runtime,
        with_external_ids=external_ids,
        required_external_param=settings.require_external_id,
    )
    stamp = datetime.now(UTC).strftime("%Y%m%d-%H%M%S")
    return FileResponse(
        archive,
        media_type="application/zip",
        filename=f"{runtime.definition.name}-{stamp}.zip",
        headers={"Cache-Control": "no-store"},
        background=BackgroundTask(shutil.rmtree, archive.parent, ignore_errors=True),
    )
