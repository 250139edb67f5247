"""The 3D view's websocket: a same-origin relay from the browser to the internal viser server.

The participant page embeds `/viewer/{token}` (app/viewer/client_page.py) in an iframe. viser's
client derives its websocket URL from the page URL, so it connects back to `/viewer/{token}`;
this relay checks the token at the handshake, echoes the client's `viser-v<version>`
subprotocol (browsers refuse otherwise), and copies frames both ways to
`ws://127.0.0.1:<port>/p/{token}`. It also sends the browser the arm's poses itself, from the
player thread through its `ArmStream` (app/viewer/stream.py), whose id it passes upstream
(`?stream=<id>`) so the viewer server can hand it to the view.
"""

from __future__ import annotations

import asyncio
import contextlib

import websockets
from fastapi import WebSocket, WebSocketDisconnect
from websockets.exceptions import ConnectionClosed

from app.viewer.stream import STREAM_QUERY, ArmStream, ArmStreams

CLOSE_UNKNOWN_TOKEN = 4404


async def relay(websocket: WebSocket, upstream_url: str, streams: ArmStreams | None = None) -> None:
    """Accept the browser websocket and pump frames to and from the internal viser server.

    With `streams`, the browser also gets the arm's poses from this relay's own stream.
    """
    offered = websocket.scope.get("subprotocols") or []
    subprotocol = next((p for p in offered if p.startswith("viser-v")), None)
    if subprotocol is None:
        await websocket.close(code=1002, reason="expected a viser-v<version> subprotocol")
        return
    stream = streams.open() if streams is not None else None
    if stream is not None:
        upstream_url += ("&" if "?" in upstream_url else "?") + f"{STREAM_QUERY}={stream.id}"
    try:
        try:
            upstream = await websockets.connect(
                upstream_url, subprotocols=[subprotocol], max_size=None, compression=None
            )
        except OSError:
            await websocket.close(code=1011, reason="3D server unavailable")
            return
        await websocket.accept(subprotocol=subprotocol)
        await _pump(websocket, upstream, stream)
    finally:
        if stream is not None and streams is not None:
            streams.close(stream)


async def _pump(
    websocket: WebSocket, upstream: websockets.ClientConnection, stream: ArmStream | None
) -> None:
    """Copy frames both ways (and send the stream's) until either side ends."""

    async def browser_to_upstream() -> None:
        while True:
            message = await websocket.receive()
            if message["type"] == "websocket.disconnect":
                return
            data = message.get("bytes")
            await upstream.send(data if data is not None else message.get("text", ""))

    async def upstream_to_browser() -> None:
        async for data in upstream:
            if isinstance(data, bytes):
                await websocket.send_bytes(data)
                if stream is not None and not stream.live:
                    stream.forwarded(data)  # sent: the stream's frames go after this one
            else:
                await websocket.send_text(data)

    tasks = [
        asyncio.create_task(browser_to_upstream()),
        asyncio.create_task(upstream_to_browser()),
    ]
    if stream is not None:
        tasks.append(asyncio.create_task(stream.run(websocket.send_bytes)))
    try:
        await asyncio.wait(tasks, return_when=asyncio.FIRST_COMPLETED)
    finally:
        for task in tasks:
            task.cancel()
        for task in tasks:
            with contextlib.suppress(
                asyncio.CancelledError, ConnectionClosed, WebSocketDisconnect, RuntimeError, OSError
            ):
                await task
        await upstream.close()
        with contextlib.suppress(RuntimeError, WebSocketDisconnect):
            await websocket.close()
