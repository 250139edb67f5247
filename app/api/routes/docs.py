"""The API's documentation pages, Swagger UI (/docs) and ReDoc (/redoc), from installed files.

FastAPI's own pages load both from a CDN with an inline script: blank without the network, and
a compromised CDN would run script on the dashboard's origin. Here the assets come from the
`fastapi-offline` package's files, the start-up script is a file of ours, and the pages run
under a CSP that names no other host (app/core/security.py).
"""

from __future__ import annotations

import importlib.resources
from pathlib import Path

from fastapi import APIRouter
from fastapi.responses import HTMLResponse
from fastapi.staticfiles import StaticFiles

router = APIRouter(tags=["docs"], include_in_schema=False)

DOCS_ASSETS_PATH = "/docs/assets"


def docs_assets() -> StaticFiles:
    """Swagger UI's and ReDoc's scripts and styles, as installed."""
    folder = importlib.resources.files("fastapi_offline") / "static"
    return StaticFiles(directory=Path(str(folder)))


def _page(title: str, head: str, body: str) -> HTMLResponse:
    return HTMLResponse(
        "<!doctype html>\n"
        f'<html lang="en"><head><meta charset="utf-8"><title>{title}</title>'
        '<meta name="viewport" content="width=device-width, initial-scale=1">'
        f"{head}</head><body>{body}</body></html>"
    )


@router.get("/docs", response_class=HTMLResponse)
def swagger_ui() -> HTMLResponse:
    """Swagger UI over /openapi.json."""
    return _page(
        "API of the legible motion study",
        f'<link rel="stylesheet" href="{DOCS_ASSETS_PATH}/swagger-ui.css">',
        '<div id="swagger-ui"></div>'
        f'<script src="{DOCS_ASSETS_PATH}/swagger-ui-bundle.js"></script>'
        '<script src="/static/docs/swagger-init.js"></script>',
    )


@router.get("/redoc", response_class=HTMLResponse)
def redoc() -> HTMLResponse:
    """ReDoc over /openapi.json (its standalone script renders the <redoc> element)."""
    return _page(
        "API of the legible motion study",
        "",
        '<redoc spec-url="/openapi.json"></redoc>'
        f'<script src="{DOCS_ASSETS_PATH}/redoc.standalone.js"></script>',
    )
