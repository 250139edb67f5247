"""A scripted stand-in for viser's browser client: connects, sends one camera message, reads.

Shared by the tests and the viewer benchmark.

It speaks the same protocol as the browser (subprotocol `viser-v<version>`, msgpack messages),
so the relay, the token binding and the hub are exercised without a browser. It can also click
a scene node and move the camera like the browser does, and decode what the server sends.
"""

from __future__ import annotations

import asyncio
import time
from collections import deque
from collections.abc import Callable
from typing import Any

import msgspec
import websockets
import zstandard
from viser._messages import SceneNodeClickMessage

from app.simulate.viewer_attach import DEFAULT_POSITION, SUBPROTOCOL, camera_message, encode

FRAME_HEADER_BYTES = 16  # decompressed size, compressed size (little-endian uint64 each)

ServerMessage = dict[str, Any]


def click_message(name: str, owner: str) -> bytes:
    """What the browser sends when a clickable scene node is clicked.

    `owner` echoes the clicked node's owner as the server stamped it (a client's own scene
    nodes carry that client's id), which routes the click to that scene's handlers.
    """
    message = SceneNodeClickMessage(
        name=name,
        instance_index=None,
        ray_origin=DEFAULT_POSITION,
        ray_direction=(-1.0, 0.0, -0.4),
        screen_pos=(0.5, 0.5),
        modifier=None,
        owner=owner,
    )
    return encode(message)


def decode_frame(frame: bytes | str) -> list[ServerMessage]:
    """The messages of one server frame (zstd-compressed msgpack; binary buffers ignored)."""
    if isinstance(frame, str):
        return []
    size = int.from_bytes(frame[:8], "little")
    compressed = int.from_bytes(frame[8:16], "little")
    payload = frame[FRAME_HEADER_BYTES : FRAME_HEADER_BYTES + compressed]
    inner = zstandard.ZstdDecompressor().decompress(payload, max_output_size=size)
    return list(msgspec.msgpack.decode(inner)["messages"])


class FakeViewer:
    """A connected fake viewer that reads the server's messages one by one."""

    def __init__(self, ws: websockets.ClientConnection) -> None:
        self.ws = ws
        self._unread: deque[ServerMessage] = deque()  # rest of the last frame

    async def send(self, message: bytes) -> None:
        await self.ws.send(message)

    async def close(self) -> None:
        await self.ws.close()

    async def next_message(self, timeout_s: float) -> ServerMessage:
        """The next server message; TimeoutError if none arrives in time."""
        deadline = time.monotonic() + timeout_s
        while not self._unread:
            left = deadline - time.monotonic()
            if left <= 0:
                raise TimeoutError("no message from the server")
            self._unread.extend(decode_frame(await asyncio.wait_for(self.ws.recv(), left)))
        return self._unread.popleft()

    async def receive_until(
        self, matches: Callable[[ServerMessage], bool], timeout_s: float = 30.0
    ) -> ServerMessage:
        """Read messages until one matches; TimeoutError if none does in time."""
        deadline = time.monotonic() + timeout_s
        while True:
            message = await self.next_message(deadline - time.monotonic())
            if matches(message):
                return message

    async def receive_through(
        self, matches: Callable[[ServerMessage], bool], timeout_s: float = 30.0
    ) -> list[ServerMessage]:
        """Every message up to and including the first that matches; TimeoutError if none does
        in time (a state to wait for, where `receive_all` would guess a duration)."""
        messages: list[ServerMessage] = []
        deadline = time.monotonic() + timeout_s
        while not messages or not matches(messages[-1]):
            messages.append(await self.next_message(deadline - time.monotonic()))
        return messages

    async def receive_all(self, duration_s: float) -> list[ServerMessage]:
        """Every message that arrives within `duration_s` (and any still unread)."""
        messages: list[ServerMessage] = []
        deadline = time.monotonic() + duration_s
        while True:
            try:
                messages.append(await self.next_message(deadline - time.monotonic()))
            except TimeoutError:
                return messages


def is_message(kind: str, name: str | None = None) -> Callable[[ServerMessage], bool]:
    """Predicate: a message of this type (and for this scene node, if given)."""
    return lambda m: m.get("type") == kind and (name is None or m.get("name") == name)


async def connect(url: str) -> websockets.ClientConnection:
    """Open the viewer websocket like a browser does and announce the camera."""
    ws = await websockets.connect(url, subprotocols=[SUBPROTOCOL], max_size=None)
    await ws.send(camera_message())
    return ws


async def open_viewer(url: str) -> FakeViewer:
    """`connect`, wrapped for reading messages one by one."""
    return FakeViewer(await connect(url))
