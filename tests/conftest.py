"""Shared fixtures: a migrated database per test, app settings, an in-process client."""

from __future__ import annotations

import shutil
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import pytest
import uvicorn
from fastapi.testclient import TestClient

from app.core.config import Settings
from app.core.migrate import upgrade_to_head
from app.main import create_app
from app.simulate.server import free_port

ADMIN_PASSWORD = "test-admin-password"
SMALL_STUDY = Path(__file__).parent / "app" / "small_study.toml"


@pytest.fixture(scope="session")
def migrated_template(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """One database migrated to head; each test gets its own copy."""
    path = tmp_path_factory.mktemp("template") / "study.db"
    upgrade_to_head(f"sqlite:///{path}")
    return path


@pytest.fixture
def database_url(tmp_path: Path, migrated_template: Path) -> str:
    path = tmp_path / "study.db"
    shutil.copy(migrated_template, path)
    return f"sqlite:///{path}"


def small_study_settings(database_url: str, cache_dir: Path) -> Settings:
    """Fast settings without the 3D server: a small study, sections 50x faster, no viewer."""
    return Settings(
        definition=SMALL_STUDY,
        database_url=database_url,
        admin_password=ADMIN_PASSWORD,
        viewer_enabled=False,
        require_viewer=False,
        playback_speed=50.0,
        cache_dir=cache_dir,
    )


@pytest.fixture
def settings(database_url: str, tmp_path: Path) -> Settings:
    """Fast settings without the 3D server: a small study, sections 50x faster, no viewer."""
    return small_study_settings(database_url, tmp_path / "cache")


@pytest.fixture
def client(settings: Settings) -> Iterator[TestClient]:
    with TestClient(create_app(settings)) as test_client:
        yield test_client


@contextmanager
def serve_in_thread(settings: Settings, *, timeout_s: float = 120) -> Iterator[str]:
    """Run the real server (uvicorn) on a free port; yields 'host:port'."""
    port = free_port()
    app = create_app(settings.model_copy(update={"port": port}))
    server = uvicorn.Server(uvicorn.Config(app, host="127.0.0.1", port=port, log_level="warning"))
    thread = threading.Thread(target=server.run, daemon=True)
    thread.start()
    deadline = time.monotonic() + timeout_s
    while not server.started:
        assert thread.is_alive() and time.monotonic() < deadline, "server did not start"
        time.sleep(0.05)
    try:
        yield f"127.0.0.1:{port}"
    finally:
        server.should_exit = True
        thread.join(timeout=10)


@pytest.fixture(scope="session")
def mesh_cache(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """One cache (meshes, motions) for every test that starts the 3D server."""
    return tmp_path_factory.mktemp("mesh-cache")


def with_viewer(settings: Settings, cache_dir: Path, *, playback_speed: float) -> Settings:
    """The settings with the real 3D server on, each section waiting for a viewer."""
    return settings.model_copy(
        update={
            "viewer_enabled": True,
            "require_viewer": True,
            "playback_speed": playback_speed,
            "cache_dir": cache_dir,
        }
    )
