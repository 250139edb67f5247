"""The real 3D path: relay, token binding, viser client attachment and a section watched live."""

from __future__ import annotations

import asyncio
import time
from collections.abc import Iterator
from pathlib import Path

import httpx
import pytest
import viser
import websockets

from app.core.config import Settings
from app.simulate import viewer_client
from app.simulate.bot import advance_to_first_play
from app.viewer.relay import LOCK_CAMERA_PATCH
from app.viewer.server import client_request_path, token_from_path
from tests.conftest import serve_in_thread, with_viewer


@pytest.fixture
def viewer_server(settings: Settings, mesh_cache: Path) -> Iterator[str]:
    with serve_in_thread(with_viewer(settings, mesh_cache, playback_speed=10.0)) as address:
        yield address


def test_token_is_read_from_the_upstream_path() -> None:
    assert token_from_path("/p/abc") == "abc"
    assert token_from_path("/p/abc/?x=1") == "abc"
    assert token_from_path("/other/abc") is None
    assert token_from_path("/p/") is None


def test_viser_still_exposes_the_request_path_we_read() -> None:
    # The relay's token binding reads one private attribute; fail loudly if viser moves it.
    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    try:
        assert isinstance(server._websock_server._live_connections, dict)  # noqa: SLF001
        assert client_request_path.__doc__ and "private" in client_request_path.__doc__
    finally:
        server.stop()


def test_unknown_tokens_are_refused_at_the_handshake(viewer_server: str) -> None:
    async def attempt() -> None:
        with pytest.raises(websockets.InvalidStatus) as info:
            await viewer_client.connect(f"ws://{viewer_server}/viewer/not-a-token")
        assert info.value.response.status_code == 403

    asyncio.run(attempt())
    assert httpx.get(f"http://{viewer_server}/viewer/not-a-token").status_code == 404


def test_a_viewer_attaches_downloads_the_robot_and_watches_a_section(viewer_server: str) -> None:
    base = f"http://{viewer_server}"
    with httpx.Client(base_url=base, timeout=10) as http:
        token = http.post("/api/participants", json={}).json()["token"]
        page = http.get(f"/viewer/{token}")
        assert page.status_code == 200
        assert page.text.index("hasFocus") < page.text.index("<script data-p")
        assert LOCK_CAMERA_PATCH in page.text  # the test study does not allow camera control
        first = advance_to_first_play(http, token)

        async def watch() -> int:
            ws = await viewer_client.connect(f"ws://{viewer_server}/viewer/{token}")
            received = 0
            try:
                deadline = time.monotonic() + 60
                while http.get(f"/api/participants/{token}").json()["viewers"] == 0:
                    assert time.monotonic() < deadline, "viewer never attached"
                    try:
                        received += len(await asyncio.wait_for(ws.recv(), 0.5))
                    except TimeoutError:
                        pass
                body = {"trial": first["trial"], "section": first["section"]}
                play = http.post(f"/api/participants/{token}/play", json=body)
                assert play.status_code == 202, play.text
                while http.get(f"/api/participants/{token}").json()["step"] == first:
                    assert time.monotonic() < deadline, "section never ended"
                    try:
                        received += len(await asyncio.wait_for(ws.recv(), 0.2))
                    except TimeoutError:
                        pass
            finally:
                await ws.close()
            return received

        received = asyncio.run(watch())
        assert received > 200_000  # the robot meshes arrived through the relay
        step = http.get(f"/api/participants/{token}").json()["step"]
        assert step != first and step["kind"] in ("rank", "play")  # the section was seen to its end
