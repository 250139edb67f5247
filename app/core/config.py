"""One typed Settings object; every field can be set by an environment variable prefixed STUDY_."""

from __future__ import annotations

import re
import socket
from datetime import datetime, timedelta
from functools import lru_cache
from pathlib import Path
from typing import Literal

from pydantic import Field, SecretStr, field_validator
from pydantic_settings import BaseSettings, SettingsConfigDict

DEFAULT_SQLITE_PATH = Path("data") / "study.db"
PROCESS_NAME_MAX = 64
# A process name goes into a response header and the database: a short, plain word.
PROCESS_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9._:-]*")


class Settings(BaseSettings):
    """Server settings, e.g. STUDY_DATABASE_URL, STUDY_ADMIN_PASSWORD, STUDY_HOST, STUDY_PORT."""

    model_config = SettingsConfigDict(env_prefix="STUDY_", extra="ignore")

    database_url: str = Field(
        default=f"sqlite:///./{DEFAULT_SQLITE_PATH.as_posix()}",
        description="SQLAlchemy URL; SQLite (default) or postgresql+psycopg://...",
    )
    admin_password: SecretStr | None = Field(
        default=None,
        description=(
            "Password of the dashboard and of the admin API (HTTP Basic user 'admin'); "
            "default: generated once and kept in data/admin-password."
        ),
    )
    secret_key: SecretStr | None = Field(
        default=None,
        description=(
            "Key that signs the dashboard's session cookies; default: random per process "
            "(sign-ins end at a restart). Set it when several processes serve one study."
        ),
    )
    admin_session_hours: float = Field(
        default=12.0, gt=0, le=24 * 30, description="How long a dashboard sign-in lasts."
    )
    login_attempts_per_minute: float = Field(
        default=5.0, gt=0, description="Wrong dashboard passwords allowed per client and minute."
    )
    online_minutes: float = Field(
        default=3.0,
        gt=0,
        description="A participant seen (their page polls) within this many minutes is online.",
    )
    stalled_minutes: float = Field(
        default=30.0,
        gt=0,
        description="A participant in progress not seen for this long counts as stalled.",
    )
    host: str = Field(
        default="127.0.0.1",
        description=(
            "Address the server listens on (`serve --host`); 0.0.0.0 for every interface, e.g. "
            "participants on a lab network."
        ),
    )
    port: int = Field(default=8000, ge=0, le=65535, description="Port (`serve --port`).")
    public_url: str | None = Field(
        default=None,
        description=(
            "Base URL participants use (printed, signed and resume links), e.g. "
            "https://study.example.org behind a proxy; https also makes cookies Secure."
        ),
    )
    viser_host: str = Field(default="127.0.0.1", description="Internal viser server host.")
    viser_port: int = Field(default=0, ge=0, le=65535, description="0 picks a free port.")
    viewer_enabled: bool = Field(default=True, description="Start the internal 3D server.")
    require_viewer: bool = Field(
        default=True, description="Hold each section until the participant's 3D view is attached."
    )
    playback_hz: float = Field(
        default=30.0, gt=0, le=120, description="Playback samples per second."
    )
    playback_speed: float = Field(
        default=1.0, gt=0, le=100, description="Time scale of playback; >1 only for tests/demos."
    )
    mesh_ratio: float = Field(
        default=0.25,
        gt=0,
        le=1,
        description="Fraction of the robot meshes' faces kept (fewer on the head and pedestal).",
    )
    definition: Path | None = Field(
        default=None, description="Study definition (TOML); default: the paper's study."
    )
    cache_dir: Path = Field(
        default=Path("data") / "cache",
        description="Where decimated meshes and planned motions are cached.",
    )
    worker_threads: int = Field(
        default=8,
        ge=1,
        le=256,
        description=(
            "PostgreSQL: threads running the requests' transactions, each with a pooled "
            "connection (more only add contention for Python's interpreter lock)."
        ),
    )
    sqlite_synchronous: Literal["full", "normal"] = Field(
        default="full",
        description=(
            "SQLite: 'full' writes every answer to the disk before acknowledging it (survives "
            "a power cut); 'normal' is faster and survives a crashed server, not a power cut."
        ),
    )
    max_body_bytes: int = Field(
        default=64 * 1024,
        ge=1024,
        description="Largest request body accepted (413 above it, before anything is parsed).",
    )
    enrol_rate_per_minute: float = Field(
        default=20.0,
        ge=0,
        description=(
            "New participants per client address and minute (bursts of as many); 0: no limit. "
            "Raise it for a lab whose computers share one address. Behind a proxy the address "
            "comes from X-Forwarded-For (STUDY_TRUSTED_PROXIES)."
        ),
    )
    require_external_id: str | None = Field(
        default=None,
        description=(
            "Enrol only links that carry this parameter, e.g. PROLIFIC_PID; other links get a "
            "polite page (403 from the API)."
        ),
    )
    trusted_proxies: str = Field(
        default="",
        description=(
            "Addresses of the reverse proxies whose X-Forwarded-For/-Proto headers are "
            "believed (comma-separated, e.g. 127.0.0.1 for nginx on this machine); default: "
            "none, so no client can pick the address the rate limits see."
        ),
    )
    forwarded_allow_ips: str | None = Field(
        default=None, description="Older name of STUDY_TRUSTED_PROXIES (used when that is unset)."
    )
    access_log: bool = Field(
        default=False,
        description=(
            "Log every request to stdout (tokens as short hashes; no query strings, no client "
            "addresses, as in every log line)."
        ),
    )
    process_name: str | None = Field(
        default=None,
        description=(
            "Names this server process: stored with every section it plays, so that at a "
            "restart it clears only its own interrupted sections, and (only when set) sent as "
            "X-Study-Process on every response. Default: host name and port, not sent. Unique "
            "per process when several serve one database (letters, digits and ._:-, at most "
            "64, e.g. app-1)."
        ),
    )

    @field_validator("database_url")
    @classmethod
    def _known_backend(cls, value: str) -> str:
        if not value.startswith(("sqlite", "postgresql")):
            raise ValueError("STUDY_DATABASE_URL must be a sqlite:// or postgresql:// URL")
        return value

    @field_validator("require_external_id")
    @classmethod
    def _parameter_name(cls, value: str | None) -> str | None:
        if value is None or not value.strip():
            return None
        value = value.strip()
        if len(value) > 64 or not value.replace("_", "").replace("-", "").isalnum():
            raise ValueError(
                "STUDY_REQUIRE_EXTERNAL_ID must be a link parameter name (letters, digits, _ -)"
            )
        return value

    @field_validator("process_name")
    @classmethod
    def _process_name(cls, value: str | None) -> str | None:
        if value is None or not value.strip():
            return None
        value = value.strip()
        if len(value) > PROCESS_NAME_MAX or not PROCESS_NAME.fullmatch(value):
            raise ValueError(
                f"STUDY_PROCESS_NAME must be at most {PROCESS_NAME_MAX} letters, digits and "
                "._:- (starting with a letter or digit), e.g. app-1"
            )
        return value

    @property
    def process(self) -> str:
        """This process's name: STUDY_PROCESS_NAME, else host name and port."""
        if self.process_name:
            return self.process_name
        port = f":{self.port}"
        host = re.sub(r"[^A-Za-z0-9._-]", "-", socket.gethostname()).strip(".-_") or "localhost"
        return host[: PROCESS_NAME_MAX - len(port)] + port

    def stalled_before(self, now: datetime) -> datetime:
        """Participants in progress not seen since this time count as stalled."""
        return now - timedelta(minutes=self.stalled_minutes)

    @property
    def proxies(self) -> str:
        """The trusted proxies (STUDY_TRUSTED_PROXIES, else the older STUDY_FORWARDED_ALLOW_IPS)."""
        return (self.trusted_proxies or self.forwarded_allow_ips or "").strip()

    @property
    def secure_cookies(self) -> bool:
        """Cookies only over HTTPS when participants and experimenters reach us over HTTPS."""
        return bool(self.public_url and self.public_url.startswith("https://"))

    @property
    def base_url(self) -> str:
        """Base URL printed for participants and experimenters."""
        if self.public_url:
            return self.public_url.rstrip("/")
        return f"http://{self.host}:{self.port}"


@lru_cache
def get_settings() -> Settings:
    """Settings read once from the environment."""
    return Settings()
