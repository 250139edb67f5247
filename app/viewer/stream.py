"""Arm poses straight to the browser: one websocket frame per sample, past viser's per-client path.

A playback sample used to be 7 viser setter calls per viewer (each checking the value with
`np.allclose` and queuing a message object), then viser's window generator, serialisation,
msgpack, zstd and websocket on viser's event loop, then the relay reading that websocket and
writing the browser's. Now the relay that serves a browser (app/viewer/relay.py) owns an
`ArmStream`: the player thread hands it the pose, and the relay's event loop sends the browser
one frame in viser's own wire format holding the `SetOrientationMessage`s of the joints that
changed (all of them in one msgpack, zstd-compressed), the messages viser would have sent for
the same pose. Everything else (the scene, objects, badges, the camera) still goes through viser.

Order: viser's client creates the arm's frames when the scene is built, and a pose that arrived
before them would be overwritten by the build's own. So a stream stays closed until the relay
has forwarded the frame that holds the marker node the view adds right after its build
(`READY_NODE`); a pose handed in meanwhile is kept and sent first. After that, viser never
sends the arm's orientation again: the two paths never carry messages for the same node.

A slow browser gets the newest pose, not a backlog: a stream holds one pending pose, replaced by
each new one (as viser's buffer replaced a node's unsent orientation), and the next frame
carries every joint that changed since the last frame sent.

Wakeups: the player thread posts streams to one outbox per event loop, which wakes the loop
once for all of them (`call_soon_threadsafe` writes to a pipe: one write per tick, not one per
viewer).
"""

from __future__ import annotations

import asyncio
import secrets
import threading
import time
from collections.abc import Awaitable, Callable, Sequence
from typing import Any

import msgspec
import numpy as np
import zstandard

# Added to every viewer's scene right after its build; the stream opens once it went by.
READY_NODE = "/arm_stream_ready"
STREAM_QUERY = "stream"  # the upstream URL's query parameter that names the relay's stream
HEADER_BYTES = 16  # viser's frame header: decompressed and compressed size, uint64 LE each
# viser's producer uses level 1; on a frame of 7 orientations (about 1 kB of msgpack) level -1
# packs as small (450 bytes) in 2 us instead of 5.
ZSTD_LEVEL = -1

_encoder = msgspec.msgpack.Encoder()
_decoder = msgspec.msgpack.Decoder()
_compress = threading.local()  # a ZstdCompressor is not thread-safe: one per thread


def encode_frame(messages: Sequence[dict[str, Any]], timestamp_s: float) -> bytes:
    """One websocket frame as viser's producer writes it (messages without binary buffers)."""
    inner = _encoder.encode(
        {"messages": messages, "timestampSec": timestamp_s, "binaryBufferLengths": ()}
    )
    compressor = getattr(_compress, "zstd", None)
    if compressor is None:
        compressor = _compress.zstd = zstandard.ZstdCompressor(level=ZSTD_LEVEL)
    packed = compressor.compress(inner)
    return len(inner).to_bytes(8, "little") + len(packed).to_bytes(8, "little") + packed


def decode_messages(frame: bytes) -> list[dict[str, Any]]:
    """The messages of one viser frame (binary buffers left out)."""
    size = int.from_bytes(frame[:8], "little")
    packed = int.from_bytes(frame[8:HEADER_BYTES], "little")
    inner = zstandard.ZstdDecompressor().decompress(
        frame[HEADER_BYTES : HEADER_BYTES + packed], max_output_size=size
    )
    return list(_decoder.decode(inner)["messages"])


Pose = list[list[float]]  # one wxyz row per joint


def orientation_messages(
    names: Sequence[str], owner: str, pose: Pose, joints: Sequence[int]
) -> list[dict[str, Any]]:
    """viser's `SetOrientationMessage` for these joints, field for field as viser packs it."""
    return [
        {"name": names[j], "wxyz": pose[j], "owner": owner, "type": "SetOrientationMessage"}
        for j in joints
    ]


class _Outbox:
    """Wakes the streams of one event loop, once per batch of posts from other threads."""

    def __init__(self, loop: asyncio.AbstractEventLoop) -> None:
        self._loop = loop
        self._lock = threading.Lock()
        self._ready: list[ArmStream] = []

    def post(self, stream: ArmStream) -> None:
        with self._lock:
            first = not self._ready
            self._ready.append(stream)
        if first:
            try:
                self._loop.call_soon_threadsafe(self._deliver)
            except RuntimeError:  # the loop is closed: the server is stopping
                pass

    def _deliver(self) -> None:
        with self._lock:
            ready, self._ready = self._ready, []
        for stream in ready:
            stream._wake.set()  # noqa: SLF001


class ArmStream:
    """The arm poses of one browser's view, sent by its relay (see the module's docstring).

    `bind` and `post` may be called from any thread; the rest runs on the relay's event loop.
    """

    def __init__(self, stream_id: str, outbox: _Outbox) -> None:
        self.id = stream_id
        self._outbox = outbox
        self._lock = threading.Lock()
        self._names: tuple[str, ...] = ()
        self._owner = ""
        self._pending: Pose | None = None
        self._closed = False
        # Event-loop side.
        self._wake = asyncio.Event()
        self._live = False
        self._sent: Pose | None = None  # the pose the browser has (None: unknown)

    @property
    def live(self) -> bool:
        """True once the view's build went by: poses are sent from now on."""
        return self._live

    def bind(self, joint_names: Sequence[str], owner: str) -> None:
        """The scene nodes of the arm's joint frames and their owner (the viser client id)."""
        with self._lock:
            self._names = tuple(joint_names)
            self._owner = owner

    def post(self, arm_wxyz: np.ndarray) -> None:
        """Show this pose (Shape: (J, 4), J = the bound joints); the newest pose wins."""
        pose: Pose = np.asarray(arm_wxyz, dtype=float).tolist()  # a copy, as plain floats
        with self._lock:
            if self._closed:
                return
            self._pending = pose
        self._outbox.post(self)

    def close(self) -> None:
        with self._lock:
            self._closed = True
            self._pending = None

    # -- the relay's event loop ----------------------------------------------------------------
    def forwarded(self, frame: bytes) -> None:
        """The relay forwarded this frame from viser to the browser; opens after READY_NODE."""
        if self._live:
            return
        if any(m.get("name") == READY_NODE for m in decode_messages(frame)):
            self._live = True
            self._wake.set()

    def next_frame(self) -> bytes | None:
        """The frame for the pending pose: the joints that changed since the last one sent."""
        with self._lock:
            pose, self._pending = self._pending, None
            names, owner = self._names, self._owner
        if pose is None or not names:
            return None
        sent = self._sent
        if sent is None:
            joints: Sequence[int] = range(len(names))
        else:
            joints = [j for j in range(len(pose)) if pose[j] != sent[j]]
            if not joints:
                return None
        self._sent = pose
        return encode_frame(orientation_messages(names, owner, pose, joints), time.perf_counter())

    async def run(self, send: Callable[[bytes], Awaitable[None]]) -> None:
        """Send each pending pose once the stream is live; returns only by an exception."""
        while True:
            await self._wake.wait()
            self._wake.clear()
            if not self._live:
                continue
            frame = self.next_frame()
            if frame is not None:
                await send(frame)


class ArmStreams:
    """The open streams of one viewer server, by id (the relay passes the id upstream)."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._streams: dict[str, ArmStream] = {}
        self._outboxes: dict[asyncio.AbstractEventLoop, _Outbox] = {}

    def open(self) -> ArmStream:
        """A new stream for a relay on the running event loop."""
        loop = asyncio.get_running_loop()
        with self._lock:
            outbox = self._outboxes.get(loop)
            if outbox is None:
                outbox = self._outboxes[loop] = _Outbox(loop)
            stream = ArmStream(secrets.token_urlsafe(12), outbox)
            self._streams[stream.id] = stream
        return stream

    def get(self, stream_id: str | None) -> ArmStream | None:
        if stream_id is None:
            return None
        with self._lock:
            return self._streams.get(stream_id)

    def close(self, stream: ArmStream) -> None:
        stream.close()
        with self._lock:
            self._streams.pop(stream.id, None)

    def __len__(self) -> int:
        with self._lock:
            return len(self._streams)
