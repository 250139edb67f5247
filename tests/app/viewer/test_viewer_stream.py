"""The arm's poses reach the browser through the relay's stream, as viser would have sent them.

A real viser server and a real relay (uvicorn in a thread); the fake viewer connects through the
relay as a browser does. The robot has no meshes, so this stays fast.
"""

from __future__ import annotations

import asyncio
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass

import msgspec
import numpy as np
import pytest
import uvicorn
from fastapi import FastAPI, WebSocket
from viser._messages import SetOrientationMessage

from app.simulate.server import free_port
from app.viewer.hub import PlaybackHub, ViewState
from app.viewer.relay import relay
from app.viewer.scene import RobotAssets, robot_assets
from app.viewer.server import ViewerServer, stream_id_from_path
from app.viewer.stream import (
    READY_NODE,
    ArmStream,
    ArmStreams,
    decode_messages,
    encode_frame,
    orientation_messages,
)
from planners import load_layout
from tests.support import viewer_client
from tests.support.hub_fakes import Silent

WAIT_S = 30.0  # what a test waits for may take this long on a busy machine before it fails
POLL_S = 0.1  # how often a wait looks at the hub's state while no frame comes
ORIENTATION = "SetOrientationMessage"


@dataclass
class Rig:
    server: ViewerServer
    hub: PlaybackHub
    relay_address: str
    rest: np.ndarray  # the arm's rest pose, (7, 4)
    joint_names: list[str]  # the arm's joint frames, in the hub's order

    def relayed(self, token: str) -> str:
        return f"ws://{self.relay_address}/viewer/{token}"

    def direct(self, token: str) -> str:
        return f"ws://127.0.0.1:{self.server.port}/p/{token}"


@pytest.fixture(scope="module")
def bare_assets() -> RobotAssets:
    return robot_assets(0.25, "unused", meshes=False)


@pytest.fixture
def rig(bare_assets: RobotAssets) -> Iterator[Rig]:
    layout = load_layout("uncluttered-row")
    rest = bare_assets.rest_wxyz[list(bare_assets.arm_joint_indices)]
    hub = PlaybackHub(
        rate_hz=30.0,
        speed=1.0,
        require_viewer=True,
        listener=Silent(),
        view_provider=lambda token: ViewState(layout, rest) if token.startswith("known") else None,
    )
    server = ViewerServer(host="127.0.0.1", port=0, hub=hub, assets=bare_assets)
    hub.start()
    app = FastAPI()

    @app.websocket("/viewer/{token}")
    async def socket(websocket: WebSocket, token: str) -> None:
        upstream = f"ws://127.0.0.1:{server.port}/p/{token}"
        await relay(websocket, upstream, streams=server.streams)

    port = free_port()
    web = uvicorn.Server(uvicorn.Config(app, host="127.0.0.1", port=port, log_level="warning"))
    thread = threading.Thread(target=web.run, daemon=True)
    thread.start()
    deadline = time.monotonic() + 30
    while not web.started:
        assert thread.is_alive() and time.monotonic() < deadline, "relay did not start"
        time.sleep(0.02)
    names = [bare_assets.joint_paths[i] for i in bare_assets.arm_joint_indices]
    try:
        yield Rig(server, hub, f"127.0.0.1:{port}", rest, names)
    finally:
        web.should_exit = True
        thread.join(timeout=10)
        server.stop()
        hub.stop()


def section(rest: np.ndarray, samples: int = 18) -> np.ndarray:
    """(S, 7, 4): every joint but the last turns about its z axis; the last one holds still."""
    out = np.repeat(rest[None], samples, axis=0)
    for k in range(samples):
        half = 0.02 * k
        turn = np.array([np.cos(half), 0.0, 0.0, np.sin(half)])
        for j in range(6):
            out[k, j] = quaternion_product(rest[j], turn)
    return out


def quaternion_product(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return np.array(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ]
    )


async def frames_until(
    ws: object, done: Callable[[list[list[dict]]], bool], timeout_s: float = WAIT_S
) -> list[list[dict]]:
    """The decoded frames that arrive until `done(frames)` (looked at after each frame, and
    every POLL_S while none comes); AssertionError if that never happens."""
    frames: list[list[dict]] = []
    deadline = time.monotonic() + timeout_s
    while not done(frames):
        left = deadline - time.monotonic()
        assert left > 0, "the viewer never got what it waited for"
        try:
            frame = await asyncio.wait_for(ws.recv(), min(left, POLL_S))  # type: ignore[attr-defined]
        except TimeoutError:
            continue
        frames.append(viewer_client.decode_frame(frame))
    return frames


def has(frames: list[list[dict]], matches: Callable[[dict], bool]) -> bool:
    return any(matches(m) for frame in frames for m in frame)


def watch(
    rig: Rig, url: str, token: str, samples: np.ndarray, *, relayed: bool = True
) -> list[list[dict]]:
    """Every frame a viewer at `url` gets: its scene, then the section played to its end."""
    moving = rig.joint_names[0]
    last_pose = tuple(samples[-1][0])

    def scene_ready(frames: list[list[dict]]) -> bool:
        # Attached, and through the relay its stream is open (the ready node came through).
        ready = not relayed or has(frames, lambda m: m.get("name") == READY_NODE)
        return bool(frames) and ready and rig.hub.viewer_count(token) == 1

    def section_ended(frames: list[list[dict]]) -> bool:
        return has(
            frames,
            lambda m: (
                m["type"] == ORIENTATION and m["name"] == moving and tuple(m["wxyz"]) == last_pose
            ),
        )

    async def scenario() -> list[list[dict]]:
        ws = await viewer_client.connect(url)
        try:
            frames = await frames_until(ws, scene_ready)
            rig.hub.play(token, play_id=1, view=rig.hub.snapshot(token)[0], arm_wxyz=samples)
            return frames + await frames_until(ws, section_ended)
        finally:
            await ws.close()

    return asyncio.run(scenario())


def poses_seen(frames: list[list[dict]], names: list[str]) -> tuple[list[np.ndarray], dict]:
    """The arm's pose after every frame that moved it, and the first creation of each node."""
    pose: dict[str, tuple] = {}
    seen: list[np.ndarray] = []
    created: dict[str, int] = {}
    for index, frame in enumerate(frames):
        moved = False
        for m in frame:
            if m["type"] == "FrameMessage":
                created.setdefault(m["name"], index)
            if m["type"] == ORIENTATION and m["name"] in names:
                pose[m["name"]] = tuple(m["wxyz"])
                moved = True
        if moved and len(pose) == len(names):
            seen.append(np.array([pose[n] for n in names]))
    return seen, created


def test_a_section_reaches_a_relayed_viewer_sample_after_sample(rig: Rig) -> None:
    samples = section(rig.rest)
    frames = watch(rig, rig.relayed("known-1"), "known-1", samples)
    seen, created = poses_seen(frames, rig.joint_names)

    # What the viewer shows after each frame is one of the section's samples, in their order,
    # ending at the last one (a late tick may skip a sample, never reorder or invent one).
    played = [p for p in seen if not np.array_equal(p, rig.rest)]
    indices = [next(k for k, s in enumerate(samples) if np.array_equal(s, p)) for p in played]
    assert indices == sorted(set(indices)) and indices[-1] == len(samples) - 1
    assert len(indices) >= 3

    # The arm's frames exist before any pose for them arrives, the stream's poses are stamped
    # with the client's own scene owner, and a joint that holds still is not sent again.
    arm = set(rig.joint_names)
    owners = {
        m["owner"] for f in frames for m in f if m["type"] == "FrameMessage" and m["name"] in arm
    }
    for name in rig.joint_names:
        firsts = [i for i, f in enumerate(frames) for m in f if m.get("name") == name]
        assert created[name] == min(firsts)
    poses = [m for f in frames for m in f if m["type"] == ORIENTATION and m["name"] in arm]
    assert {m["owner"] for m in poses} == owners and len(owners) == 1 and owners != {""}
    still = [m for m in poses if m["name"] == rig.joint_names[-1]]
    assert len(still) <= 2  # the build's and the stream's first (the whole pose), no more


def test_a_viewer_connected_without_the_relay_gets_the_same_section_through_viser(
    rig: Rig,
) -> None:
    samples = section(rig.rest)
    frames = watch(rig, rig.direct("known-2"), "known-2", samples, relayed=False)
    seen, _ = poses_seen(frames, rig.joint_names)
    assert np.array_equal(seen[-1], samples[-1])
    assert not any(m.get("name") == READY_NODE for f in frames for m in f)


def test_the_relay_names_its_stream_upstream_and_forgets_it_afterwards(rig: Rig) -> None:
    assert stream_id_from_path("/p/known-3?stream=abc") == "abc"
    assert stream_id_from_path("/p/known-3") is None
    frames = watch(rig, rig.relayed("known-3"), "known-3", section(rig.rest, samples=4))
    assert any(m.get("name") == READY_NODE for f in frames for m in f)
    deadline = time.monotonic() + 30
    while len(rig.server.streams):
        assert time.monotonic() < deadline, "the relay's stream stayed open"
        time.sleep(0.05)


# -- the stream alone ------------------------------------------------------------------------
class Outbox:
    def __init__(self) -> None:
        self.posted = 0

    def post(self, stream: ArmStream) -> None:
        self.posted += 1


NAMES = [f"/baxter/j{i}" for i in range(7)]


def pose_of(frame: bytes | None) -> dict[str, list[float]]:
    assert frame is not None
    messages = decode_messages(frame)
    assert {m["type"] for m in messages} == {ORIENTATION} and {m["owner"] for m in messages} == {
        "12"
    }
    return {m["name"]: m["wxyz"] for m in messages}


def test_a_stream_opens_after_the_build_and_sends_the_newest_pose_then_only_changes() -> None:
    outbox = Outbox()
    stream = ArmStream("s", outbox)  # type: ignore[arg-type]
    stream.bind(NAMES, owner="12")
    rng = np.random.default_rng(1)
    first, newest = rng.normal(size=(7, 4)), rng.normal(size=(7, 4))
    stream.post(first)
    stream.post(newest)
    assert outbox.posted == 2
    stream.forwarded(encode_frame([{"name": "/table/top", "type": "BoxMessage"}], 1.0))
    assert not stream.live  # the build is still on its way: nothing goes out
    stream.forwarded(encode_frame([{"name": READY_NODE, "type": "FrameMessage"}], 2.0))
    assert stream.live
    assert pose_of(stream.next_frame()) == dict(zip(NAMES, newest.tolist(), strict=True))
    assert stream.next_frame() is None  # nothing new

    moved = newest.copy()
    moved[2] += 0.1
    stream.post(moved)
    assert pose_of(stream.next_frame()) == {NAMES[2]: moved[2].tolist()}
    stream.post(moved.copy())
    assert stream.next_frame() is None  # the same pose: no frame, as viser sends none

    # Two poses before the loop sends: one frame, the newest values of every joint that changed.
    a, b = moved.copy(), moved.copy()
    a[0] += 0.1
    b[5] += 0.1
    stream.post(a)
    stream.post(b)
    assert pose_of(stream.next_frame()) == {NAMES[5]: b[5].tolist()}
    stream.post(a)
    assert pose_of(stream.next_frame()) == {NAMES[0]: a[0].tolist(), NAMES[5]: a[5].tolist()}

    stream.close()
    stream.post(b)
    assert stream.next_frame() is None and outbox.posted == 7


def test_a_posted_pose_is_copied() -> None:
    stream = ArmStream("s", Outbox())  # type: ignore[arg-type]
    stream.bind(NAMES, owner="12")
    stream.forwarded(encode_frame([{"name": READY_NODE, "type": "FrameMessage"}], 0.0))
    pose = np.ones((7, 4))
    stream.post(pose)
    pose[:] = 2.0
    assert pose_of(stream.next_frame())[NAMES[0]] == [1.0] * 4


def test_the_stream_packs_exactly_what_viser_packs() -> None:
    pose = np.random.default_rng(2).normal(size=(7, 4))
    ours = orientation_messages(NAMES, "12", pose.tolist(), range(7))
    theirs = []
    for name, wxyz in zip(NAMES, pose, strict=True):
        message = SetOrientationMessage(name, tuple(float(v) for v in wxyz))
        message.owner = "12"
        theirs.append(message.as_serializable_dict([]))
    assert msgspec.msgpack.encode(ours) == msgspec.msgpack.encode(theirs)
    frame = encode_frame(ours, 3.5)
    assert viewer_client.decode_frame(frame) == [dict(m, wxyz=list(m["wxyz"])) for m in theirs]


def test_streams_are_found_by_id_until_closed() -> None:
    streams = ArmStreams()

    async def scenario() -> None:
        stream = streams.open()
        assert streams.get(stream.id) is stream and streams.get("other") is None
        assert streams.get(None) is None and len(streams) == 1
        streams.close(stream)
        assert streams.get(stream.id) is None and len(streams) == 0

    asyncio.run(scenario())
