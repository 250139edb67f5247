"""The served process keeps its startup heap out of the garbage collector's full passes."""

from __future__ import annotations

import gc

from fastapi.testclient import TestClient

from app.core.config import Settings
from app.main import create_app


def test_the_served_app_freezes_what_it_built_at_startup(settings: Settings) -> None:
    gc.unfreeze()
    try:
        with TestClient(create_app(settings)):
            assert gc.get_freeze_count() == 0  # tests start many apps: nothing frozen
        with TestClient(create_app(settings, freeze_heap=True)) as client:
            assert gc.get_freeze_count() > 0
            assert client.get("/healthz").status_code == 200
    finally:
        gc.unfreeze()
