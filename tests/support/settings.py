"""The tests' app settings: the small study, fast playback, the 3D server off unless asked."""

from __future__ import annotations

from pathlib import Path

from pydantic import SecretStr

from app.core.config import Settings
from tests.support.paths import SMALL_STUDY

ADMIN_PASSWORD = "test-admin-password"


def small_study_settings(database_url: str, cache_dir: Path) -> Settings:
    """Fast settings without the 3D server: a small study, sections 50x faster, no viewer."""
    return Settings(
        definition=SMALL_STUDY,
        database_url=database_url,
        admin_password=SecretStr(ADMIN_PASSWORD),
        viewer_enabled=False,
        require_viewer=False,
        playback_speed=50.0,
        cache_dir=cache_dir,
    )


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
