"""The real server (uvicorn over TCP) in a thread of the test process, on a free port."""

from __future__ import annotations

import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any, Protocol

import uvicorn

from app.core.config import Settings
from app.main import create_app
from app.simulate.server import free_port

START_TIMEOUT_S = 120.0  # a start that has not happened by then is a hang, not a busy machine
STOP_TIMEOUT_S = 30.0


@contextmanager
def serve_in_thread(settings: Settings, *, timeout_s: float = START_TIMEOUT_S) -> Iterator[str]:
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
        thread.join(timeout=STOP_TIMEOUT_S)


class LiveServer(Protocol):
    """The `live_server` fixture: `live_server(viewer_speed=..., **changes)` serves the test's
    settings (so changed) until the test ends and returns the base URL."""

    def __call__(self, *, viewer_speed: float | None = None, **changes: Any) -> str: ...
