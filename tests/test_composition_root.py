"""The app's services: built and closed without FastAPI, reached by the routes through deps.py."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

from app.core.config import Settings
from app.services import build_services, camera_spec, close_services
from app.study.definition_loader import load_definition

ROOT = Path(__file__).resolve().parents[1]
DEPS = Path("app/api/deps.py")


def app_state_reads(source: str) -> list[int]:
    """Lines that read `<something>.app.state` (a request's, a websocket's, a connection's)."""
    return sorted(
        node.lineno
        for node in ast.walk(ast.parse(source))
        if isinstance(node, ast.Attribute)
        and node.attr == "state"
        and isinstance(node.value, ast.Attribute)
        and node.value.attr == "app"
    )


def test_only_deps_reads_the_app_state() -> None:
    offenders = {
        str(path.relative_to(ROOT)): lines
        for path in sorted((ROOT / "app").rglob("*.py"))
        if path.relative_to(ROOT) != DEPS
        and (lines := app_state_reads(path.read_text(encoding="utf-8")))
    }
    assert not offenders, f"read the services through app/api/deps.py: {offenders}"
    assert app_state_reads((ROOT / DEPS).read_text(encoding="utf-8"))  # the one place that does


@pytest.mark.parametrize(
    ("source", "reads"),
    [
        ("request.app.state.db", [1]),
        ("x = websocket.app.state\ny = 1", [1]),
        ("app.state.services = services", []),  # the app itself, in app/main.py
    ],
)
def test_the_check_sees_app_state_reads(source: str, reads: list[int]) -> None:
    assert app_state_reads(source) == reads


def test_the_services_are_built_and_closed_without_fastapi(settings: Settings) -> None:
    definition = load_definition(settings.definition)
    services = build_services(settings, definition)
    try:
        assert services.viewer is None  # disabled in these settings
        assert services.runtime.definition.hash == definition.hash
        with services.db.read() as session:
            assert session.connection() is not None
        assert services.hub.viewer_count("nobody") == 0
    finally:
        close_services(services)
    again = build_services(settings, definition)  # the link key was made once, and is kept
    try:
        assert again.link_key == services.link_key
    finally:
        close_services(again)


def test_the_viewer_camera_is_the_definitions() -> None:
    definition = load_definition(None)
    viewer = definition.viewer
    study = camera_spec(definition)
    assert study.camera == viewer.camera
    for block in definition.blocks:
        camera = camera_spec(definition, block.name)
        assert camera.camera == definition.camera_of(block.name)
        assert camera.allow_control == viewer.allow_camera_control
