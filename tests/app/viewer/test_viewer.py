"""The real 3D path: relay, token binding, viser client attachment and a section watched live."""

from __future__ import annotations

import asyncio
import re
import time

import httpx
import pytest
import viser
import websockets

from app.viewer.client_bundle import LOADER_ID, viser_client
from app.viewer.client_page import LOCK_CAMERA_PATCH
from app.viewer.server import client_request_path, token_from_path
from planners import RIGHT_ARM_JOINTS, glb
from tests.support import viewer_client
from tests.support.bot import advance_to_first_play
from tests.support.live import LiveServer


@pytest.fixture
def viewer_server(live_server: LiveServer) -> str:
    """'host:port' of the small study served with the 3D view on, playback 10x."""
    return live_server(viewer_speed=10.0).removeprefix("http://")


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
        assert page.text.index("frame.js") < page.text.index(f'<script id="{LOADER_ID}"')
        assert LOCK_CAMERA_PATCH in page.text  # the test study does not allow camera control
        preload = re.search(r'<link rel="preload" href="(/viewer/assets/[^"]+)"', page.text)
        assert preload, "the viewer page does not preload the robot's mesh data"
        first = advance_to_first_play(http, token)

        async def watch() -> list[dict]:
            ws = await viewer_client.connect(f"ws://{viewer_server}/viewer/{token}")
            messages: list[dict] = []

            async def read(timeout_s: float) -> None:
                try:
                    frame = await asyncio.wait_for(ws.recv(), timeout_s)
                except TimeoutError:
                    return
                messages.extend(viewer_client.decode_frame(frame))

            try:
                deadline = time.monotonic() + 60
                while http.get(f"/api/participants/{token}").json()["viewers"] == 0:
                    assert time.monotonic() < deadline, "viewer never attached"
                    try:
                        messages += viewer_client.decode_frame(
                            await asyncio.wait_for(ws.recv(), 0.5)
                        )
                    except TimeoutError:
                        pass
                body = {"trial": first["trial"], "section": first["section"]}
                play = http.post(f"/api/participants/{token}/play", json=body)
                assert play.status_code == 202, play.text
                while http.get(f"/api/participants/{token}").json()["step"] == first:
                    assert time.monotonic() < deadline, "section never ended"
                    try:
                        messages += viewer_client.decode_frame(
                            await asyncio.wait_for(ws.recv(), 0.2)
                        )
                    except TimeoutError:
                        pass
            finally:
                await ws.close()
            return messages

        messages = asyncio.run(watch())
        step = http.get(f"/api/participants/{token}").json()["step"]
        assert step != first and step["kind"] in ("rank", "play")  # the section was seen to its end

        # The robot arrived through the relay as GLBs whose data is the preloaded asset.
        glbs = [
            m for m in messages if m["type"] == "GlbMessage" and m["name"].startswith("/baxter/")
        ]
        assert {m["name"].rsplit("/", 2)[-2] for m in glbs} >= set(RIGHT_ARM_JOINTS)
        uris = {glb.read_glb(m["props"]["glb_data"])[0]["buffers"][0]["uri"] for m in glbs}
        assert uris == {preload.group(1)}

        # The asset: the same bytes for every viewer, 304 once the browser has them.
        asset = http.get(preload.group(1), headers={"Accept-Encoding": "identity"})
        assert asset.status_code == 200 and asset.headers["cache-control"].endswith("immutable")
        length = glb.read_glb(glbs[0]["props"]["glb_data"])[0]["buffers"][0]["byteLength"]
        assert len(asset.content) == length
        again = http.get(preload.group(1), headers={"If-None-Match": asset.headers["etag"]})
        assert again.status_code == 304 and again.content == b""
        assert (
            http.get(preload.group(1), headers={"If-None-Match": '"old"'}).content == asset.content
        )
        packed = http.get(preload.group(1), headers={"Accept-Encoding": "gzip"})
        assert packed.headers["content-encoding"] == "gzip" and packed.content == asset.content
        assert http.get("/viewer/assets/baxter-0000.bin").status_code == 404

        # viser's client: the page names its script, styles and zstd decoder, each served with
        # its media type, cached like the mesh data.
        client = viser_client()
        assert client is not None and len(page.content) < 10_000  # was viser's 0.82 MB page
        for shared in client.assets:
            assert f'"{shared.url}"' in page.text
            got = http.get(shared.url)
            assert got.status_code == 200 and got.content == shared.body
            assert got.headers["content-type"] == shared.media_type
            assert got.headers["content-encoding"] == "gzip"
            assert got.headers["cache-control"].endswith("immutable")
            cached = http.get(shared.url, headers={"If-None-Match": got.headers["etag"]})
            assert cached.status_code == 304
        assert http.get(client.script.url.replace(".js", "0.js")).status_code == 404
