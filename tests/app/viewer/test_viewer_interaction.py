"""Clicks on objects, rank badges, camera reports and the camera lock, on a real viser server.

The fake viewer connects straight to the internal server (`/p/{token}`, as the relay does) and
sends the messages viser's browser client sends; the robot has no meshes, so this stays fast.
"""

from __future__ import annotations

import asyncio
import contextlib
import functools
import io
import queue
import re
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass

import numpy as np
import pytest
import websockets
from PIL import Image

from app.viewer import server as viewer_server
from app.viewer.antialias import ANTIALIAS_CHOICES
from app.viewer.camera import Camera
from app.viewer.client_bundle import LOADER_ID
from app.viewer.client_page import HEAD_PATCH, LOCK_CAMERA_PATCH, viewer_html
from app.viewer.hub import PlaybackHub, ViewState
from app.viewer.scene import (
    RANK_COLOR,
    CameraSpec,
    RobotAssets,
    _tile_png,
    badge_text,
    object_node_name,
    prepare_tiles,
    robot_assets,
    tile_image,
    tile_png,
)
from app.viewer.server import (
    CLOSE_NOT_A_VIEWER,
    CameraThrottle,
    ViewerServer,
    camera_drifted,
)
from planners import load_layout
from tests.support import viewer_client
from tests.support.hub_fakes import Silent
from tests.support.paths import REPO_ROOT

LAYOUT = "uncluttered-row"  # objects 1..5, labelled A..E
LAST_OBJECT = 5
QUIET_S = 0.6  # how long "nothing arrives" is watched for (only ever to see that nothing does)
WAIT_S = 30.0  # how long something awaited may take on a busy machine before the test fails
LOCKED = CameraSpec(allow_control=False)
FREE = CameraSpec(allow_control=True)


@dataclass
class Rig:
    server: ViewerServer
    hub: PlaybackHub
    picks: queue.Queue[tuple[str, int]]
    cameras: queue.Queue[tuple[float, str, int, Camera]]  # (time, token, client, camera)

    def url(self, token: str) -> str:
        return f"ws://127.0.0.1:{self.server.port}/p/{token}"


@pytest.fixture(scope="module")
def bare_assets() -> RobotAssets:
    return robot_assets(0.25, "unused", meshes=False)


def start_rig(assets: RobotAssets, camera: CameraSpec) -> Rig:
    layout = load_layout(LAYOUT)
    rest = assets.rest_wxyz[list(assets.arm_joint_indices)]
    hub = PlaybackHub(
        rate_hz=30.0,
        speed=1.0,
        require_viewer=False,
        listener=Silent(),
        view_provider=lambda token: ViewState(layout, rest) if token.startswith("known") else None,
    )
    picks: queue.Queue[tuple[str, int]] = queue.Queue()
    cameras: queue.Queue[tuple[float, str, int, Camera]] = queue.Queue()
    server = ViewerServer(
        host="127.0.0.1",
        port=0,
        hub=hub,
        assets=assets,
        camera=camera,
        on_pick=lambda token, object_id: picks.put((token, object_id)),
        on_camera=lambda *report: cameras.put((time.monotonic(), *report)),
    )
    hub.start()
    return Rig(server, hub, picks, cameras)


@pytest.fixture
def free_rig(bare_assets: RobotAssets) -> Iterator[Rig]:
    rig = start_rig(bare_assets, FREE)
    yield rig
    rig.server.stop()
    rig.hub.stop()


@pytest.fixture
def locked_rig(bare_assets: RobotAssets) -> Iterator[Rig]:
    rig = start_rig(bare_assets, LOCKED)
    yield rig
    rig.server.stop()
    rig.hub.stop()


# The last message of a scene build (the last object's click binding, after its label).
scene_built = viewer_client.is_message(
    "SetSceneNodeClickBindingsMessage", object_node_name(LAST_OBJECT)
)


async def attach(rig: Rig, token: str) -> tuple[viewer_client.FakeViewer, str]:
    """Connect a fake viewer and wait until its scene is built; returns (viewer, owner id)."""
    ws = await viewer_client.open_viewer(rig.url(token))
    built = await ws.receive_until(scene_built)
    return ws, built["owner"]


def camera_moved_to(position: tuple) -> Callable[[viewer_client.ServerMessage], bool]:
    """The server's order (not the initial viewpoint) to move the camera to `position`."""
    return lambda m: (
        m["type"] == "SetCameraPositionMessage"
        and not m["initial"]
        and bool(np.allclose(m["position"], position))
    )


def until_reported(cameras: queue.Queue, position: tuple) -> list:
    """Camera reports, up to the first one of `position` (waits for it)."""
    reports = []
    while not reports or reports[-1][3].position != position:
        reports.append(cameras.get(timeout=WAIT_S))
    return reports


def drain(q: queue.Queue) -> list:
    items = []
    while not q.empty():
        items.append(q.get_nowait())
    return items


def camera_commands(
    messages: list[viewer_client.ServerMessage],
) -> list[viewer_client.ServerMessage]:
    """Camera moves the server orders (not the initial viewpoint every client gets)."""
    kinds = {"SetCameraPositionMessage", "SetCameraLookAtMessage"}
    return [m for m in messages if m["type"] in kinds and not m["initial"]]


# -- clicks ------------------------------------------------------------------------------------
def test_a_click_on_an_object_reaches_on_pick(free_rig: Rig) -> None:
    async def scenario() -> None:
        ws, owner = await attach(free_rig, "known-a")
        await ws.send(viewer_client.click_message(object_node_name(3), owner))
        assert await asyncio.to_thread(free_rig.picks.get, timeout=WAIT_S) == ("known-a", 3)
        await ws.close()

    asyncio.run(scenario())


def test_every_object_is_clickable_and_the_table_is_not(free_rig: Rig) -> None:
    async def scenario() -> None:
        ws, owner = await attach(free_rig, "known-a")
        for object_id in range(1, LAST_OBJECT + 1):
            await ws.send(viewer_client.click_message(object_node_name(object_id), owner))
        await ws.send(viewer_client.click_message("/table/top", owner))
        await ws.send(viewer_client.click_message(f"{object_node_name(2)}/pick", owner))
        # Clicks are handled in order: once this one arrives, the two before it were handled.
        await ws.send(viewer_client.click_message(object_node_name(1), owner))
        picks = [
            await asyncio.to_thread(free_rig.picks.get, timeout=WAIT_S)
            for _ in range(LAST_OBJECT + 1)
        ]
        await ws.close()
        return picks

    picks = asyncio.run(scenario())
    assert picks == [("known-a", i) for i in range(1, LAST_OBJECT + 1)] + [("known-a", 1)]
    assert drain(free_rig.picks) == []


def test_a_click_reaches_only_the_clicking_participant(free_rig: Rig) -> None:
    async def scenario() -> None:
        ws_a, owner_a = await attach(free_rig, "known-a")
        ws_b, owner_b = await attach(free_rig, "known-b")
        assert owner_a != owner_b
        # b's connection aimed at a's scene: dropped, it never reaches a's objects.
        await ws_b.send(viewer_client.click_message(object_node_name(3), owner_a))
        # Handled in order: the first pick after both is the second click's.
        await ws_b.send(viewer_client.click_message(object_node_name(3), owner_b))
        assert await asyncio.to_thread(free_rig.picks.get, timeout=WAIT_S) == ("known-b", 3)
        assert drain(free_rig.picks) == []
        await ws_a.close()
        await ws_b.close()

    asyncio.run(scenario())


# -- camera --------------------------------------------------------------------------------------
def test_camera_moves_are_reported_throttled_with_the_final_pose(
    free_rig: Rig, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Through the server: a viewer's first pose is reported at once, the moves after it within
    the interval are held back, and the pose the camera came to rest at is reported when the
    viewer goes. The interval here outlasts the test, so what is held does not depend on how
    fast the machine is (the interval's own timing: the throttle's test above)."""
    monkeypatch.setattr(
        viewer_server, "CameraThrottle", functools.partial(CameraThrottle, interval_s=3600.0)
    )
    poses = [((1.5 + 0.02 * k, -0.45, 1.5), (0.45, -0.45, 0.9)) for k in range(8)]

    async def scenario() -> tuple[tuple, list[viewer_client.ServerMessage], list]:
        ws, _ = await attach(free_rig, "known-a")
        for position, look_at in poses:
            await ws.send(viewer_client.camera_message(position, look_at))
        first = await asyncio.to_thread(free_rig.cameras.get, timeout=WAIT_S)
        received = await ws.receive_all(QUIET_S)
        held = drain(free_rig.cameras)  # every later move is held back while the viewer stays
        await ws.close()
        last = await asyncio.to_thread(until_reported, free_rig.cameras, poses[-1][0])
        return first, received, held + last

    first, received, after = asyncio.run(scenario())
    # The first pose the viewer reported: the attaching one, or (if that one attached without a
    # report) the first move.
    assert first[1] == "known-a" and first[3].position in (
        viewer_client.DEFAULT_POSITION,
        poses[0][0],
    )
    assert [(r[1], r[3]) for r in after] == [("known-a", Camera(*poses[-1]))]  # the pose at rest
    assert camera_commands(received) == []  # a free camera is left alone


def test_a_locked_camera_that_moved_is_put_back(locked_rig: Rig) -> None:
    spec = locked_rig.server.camera.camera
    nudged = (spec.position[0] + 0.001, spec.position[1], spec.position[2])  # within tolerance
    moved = (spec.position[0] - 0.4, spec.position[1] + 0.3, spec.position[2])

    async def scenario() -> tuple[list, list]:
        ws, _ = await attach(locked_rig, "known-a")
        await ws.send(viewer_client.camera_message(spec.position, spec.look_at))
        await ws.send(viewer_client.camera_message(nudged, spec.look_at))
        after_nudge = await ws.receive_all(QUIET_S)  # (nothing is put back)
        await ws.send(viewer_client.camera_message(moved, spec.look_at))
        after_move = await ws.receive_through(camera_moved_to(spec.position), WAIT_S)
        after_move += await ws.receive_through(
            viewer_client.is_message("SetCameraLookAtMessage"), WAIT_S
        )
        reported = await asyncio.to_thread(until_reported, locked_rig.cameras, moved)
        await ws.close()
        return camera_commands(after_nudge), camera_commands(after_move), reported

    after_nudge, after_move, reported = asyncio.run(scenario())
    assert after_nudge == []
    positions = [m["position"] for m in after_move if m["type"] == "SetCameraPositionMessage"]
    look_ats = [m["look_at"] for m in after_move if m["type"] == "SetCameraLookAtMessage"]
    assert positions and np.allclose(positions[-1], spec.position)
    assert look_ats and np.allclose(look_ats[-1], spec.look_at)
    assert reported[-1][3] == Camera(moved, spec.look_at)  # the attempt is logged too


def test_a_locked_camera_is_kept_at_the_camera_of_the_block_shown(locked_rig: Rig) -> None:
    """A participant's view carries its block's camera: the viewer moves there and a locked
    camera is put back there, not at the study's [viewer] camera."""
    layout = load_layout(LAYOUT)
    rest = locked_rig.hub.snapshot("known-a")[0].arm_wxyz  # type: ignore[index]
    block_camera = Camera((0.93, -0.45, 1.23), (0.5, -0.45, 0.8))
    moved = (1.5, 0.2, 1.0)

    async def scenario() -> tuple[list, list]:
        ws, _ = await attach(locked_rig, "known-a")
        locked_rig.hub.show("known-a", ViewState(layout, rest, camera=block_camera))
        shown = await ws.receive_through(camera_moved_to(block_camera.position), WAIT_S)
        await ws.send(viewer_client.camera_message(block_camera.position, block_camera.look_at))
        await ws.send(viewer_client.camera_message(moved, block_camera.look_at))
        after_move = await ws.receive_through(camera_moved_to(block_camera.position), WAIT_S)
        await ws.close()
        return camera_commands(shown), camera_commands(after_move)

    shown, after_move = asyncio.run(scenario())
    for commands in (shown, after_move):
        positions = [m["position"] for m in commands if m["type"] == "SetCameraPositionMessage"]
        assert positions and np.allclose(positions[-1], block_camera.position)


def test_new_viewers_start_at_the_viewpoint(locked_rig: Rig) -> None:
    spec = locked_rig.server.camera.camera

    async def scenario() -> viewer_client.ServerMessage:
        ws = await viewer_client.open_viewer(locked_rig.url("known-a"))
        initial = await ws.receive_until(
            lambda m: m["type"] == "SetCameraPositionMessage" and m["initial"]
        )
        await ws.receive_until(  # let the scene build before leaving
            viewer_client.is_message("SetSceneNodeClickBindingsMessage", object_node_name(3))
        )
        await ws.close()
        return initial

    assert np.allclose(asyncio.run(scenario())["position"], spec.position)


def test_camera_drift_tolerance() -> None:
    spec = LOCKED.camera
    x, y, z = spec.position
    ax, ay, az = spec.look_at
    distance = float(np.linalg.norm(np.subtract(spec.look_at, spec.position)))
    assert not camera_drifted(spec, spec)
    assert not camera_drifted(spec, Camera((x + 0.002, y, z), spec.look_at))
    assert camera_drifted(spec, Camera((x + 0.01, y, z), spec.look_at))
    # Turning in place swings look_at sideways by distance * tan(angle).
    for degrees, drifted in ((1.0, True), (0.2, False)):
        turned = (ax, ay + distance * np.tan(np.radians(degrees)), az)
        assert camera_drifted(spec, Camera(spec.position, turned)) is drifted
    # Sliding the orbit point along the line of sight changes nothing on screen.
    bx, by, bz = np.add(spec.look_at, np.subtract(spec.look_at, spec.position))
    assert not camera_drifted(spec, Camera(spec.position, (bx, by, bz)))


def test_the_camera_throttle_reports_first_and_last() -> None:
    reports: queue.Queue[Camera] = queue.Queue()
    now = [100.0]  # the throttle's clock: "within the interval" is decided here, not raced
    throttle = CameraThrottle(reports.put, interval_s=0.2, clock=lambda: now[0])
    look = (0.0, 0.0, 0.0)
    throttle.update(Camera((1.0, 0.0, 0.0), look))
    throttle.update(Camera((1.0, 0.0, 0.0), look))  # unchanged: ignored
    for k in range(2, 5):
        throttle.update(Camera((float(k), 0.0, 0.0), look))
    assert drain(reports) == [Camera((1.0, 0.0, 0.0), look)]
    assert throttle.pending == Camera((4.0, 0.0, 0.0), look)
    now[0] += 0.2
    assert reports.get(timeout=WAIT_S) == Camera((4.0, 0.0, 0.0), look)  # at the interval's end
    throttle.update(Camera((5.0, 0.0, 0.0), look))  # within the interval again: held back...
    throttle.close()  # ...and reported when the client goes away
    assert drain(reports) == [Camera((5.0, 0.0, 0.0), look)]
    throttle.update(Camera((6.0, 0.0, 0.0), look))  # after close: neither reported nor held
    assert drain(reports) == [] and throttle.pending is None


# -- labels and rank badges -----------------------------------------------------------------------
def badge(name: str) -> Callable[[viewer_client.ServerMessage], bool]:
    return viewer_client.is_message("ImageMessage", f"{name}/rank")


def tile_text(message: viewer_client.ServerMessage, rank: int) -> bool:
    """True if an image message carries the badge tile of this rank."""
    image = Image.open(io.BytesIO(message["props"]["_data"]))
    return bool(np.array_equal(np.asarray(image), tile_image(badge_text(rank), RANK_COLOR)))


def test_badges_say_the_rank_as_an_ordinal() -> None:
    ordinals = [badge_text(rank) for rank in (1, 2, 3, 4, 5, 11, 12, 13, 21, 22, 23, 111)]
    assert ordinals == [
        *("1st", "2nd", "3rd", "4th", "5th", "11th", "12th", "13th"),
        *("21st", "22nd", "23rd", "111th"),
    ]
    labels = {o.label for name in (LAYOUT, "cluttered-tools") for o in load_layout(name).objects}
    assert all(label.isalpha() for label in labels)  # a label never reads as a rank
    assert not labels & {badge_text(rank) for rank in range(1, 21)}


def test_tiles_are_made_ahead_once_per_process() -> None:
    layout = load_layout(LAYOUT)
    assert prepare_tiles([layout], 3) == len(layout.objects) * 4 * 2  # a table tile and a lid
    before = _tile_png.cache_info()
    png = tile_png(badge_text(3), RANK_COLOR)
    assert _tile_png.cache_info().hits == before.hits + 1  # made ahead, not again
    assert _tile_png.cache_info().misses == before.misses
    image = np.asarray(Image.open(io.BytesIO(png)).convert("RGB"))
    assert np.array_equal(image, tile_image(badge_text(3), RANK_COLOR))


def test_labels_are_tiles_on_the_table_from_the_first_frame(free_rig: Rig) -> None:
    """No floating (HTML) labels: each label is a flat image child of its object, sent with it."""

    async def scenario() -> list[viewer_client.ServerMessage]:
        ws = await viewer_client.open_viewer(free_rig.url("known-a"))
        received = await ws.receive_through(scene_built, WAIT_S)
        await ws.close()
        return received

    received = asyncio.run(scenario())
    assert not any(m["type"] == "LabelMessage" for m in received)
    for obj in load_layout(LAYOUT).objects:
        name = f"{object_node_name(obj.id)}/label"
        (tile,) = [m for m in received if m.get("name") == name and "props" in m]
        assert tile["type"] == "ImageMessage"
        (at,) = [m["position"] for m in received if m.get("name") == name and "position" in m]
        assert at[2] < -0.02  # at the object's foot: on the table


def test_label_tiles_cover_no_other_object() -> None:
    """Every tile on the table lies clear of every other object's footprint and of every other
    tile (tests/app/viewer/test_labels.py checks what the camera sees of them)."""
    from app.viewer.scene import label_spots, view_axes
    from planners import OBJECT_SIZE

    for name in (LAYOUT, "cluttered-tools"):
        layout = load_layout(name)
        camera = Camera((0.93, -0.45, 1.23), (0.5, -0.45, 0.8))
        spots = {i: s for i, s in label_spots(layout, camera).items() if not s.on_top}
        right, away = view_axes(camera)
        xy = {o.id: o.position[:2] for o in layout.objects}
        uv = {i: np.array([p @ right, p @ away]) for i, p in xy.items()}
        tiles = {
            i: uv[i] + (np.array(s.offset) @ right, np.array(s.offset) @ away)
            for i, s in spots.items()
        }
        for i, tile in tiles.items():
            half = np.array(spots[i].size) / 2
            for j in uv:
                if j != i:  # the other object's square footprint, corners included
                    gap = np.maximum(np.abs(uv[j] - tile) - half, 0.0)
                    assert np.linalg.norm(gap) >= OBJECT_SIZE / np.sqrt(2), (name, i, j)
                    if j in tiles:
                        other = np.array(spots[j].size) / 2
                        assert (np.abs(tiles[j] - tile) >= half + other).any(), (name, i, j)


def test_badges_are_numbered_as_the_lists(free_rig: Rig) -> None:
    async def scenario() -> None:
        ws, _ = await attach(free_rig, "known-a")
        free_rig.hub.show_ranking("known-a", [3, 1])
        first = await ws.receive_until(badge(object_node_name(3)))
        second = await ws.receive_until(badge(object_node_name(1)))
        assert tile_text(first, 1) and tile_text(second, 2)
        # A viewer that connects now (a reload) draws the same badges.
        late, _ = await attach(free_rig, "known-a")
        assert tile_text(await late.receive_until(badge(object_node_name(3))), 1)
        # Unranking object 3 leaves rank 1 empty: object 1 keeps its number, as in the lists.
        free_rig.hub.show_ranking("known-a", [None, 1, 4, None])
        removed = await ws.receive_until(
            viewer_client.is_message("RemoveSceneNodeMessage", f"{object_node_name(3)}/rank")
        )
        assert removed
        assert tile_text(await ws.receive_until(badge(object_node_name(1))), 2)
        assert tile_text(await ws.receive_until(badge(object_node_name(4))), 3)
        await ws.close()
        await late.close()

    asyncio.run(scenario())


# -- the served page -----------------------------------------------------------------------------
def test_the_lock_script_is_served_only_when_the_camera_is_locked() -> None:
    locked, free = viewer_html(lock_camera=True).decode(), viewer_html(lock_camera=False).decode()
    assert LOCK_CAMERA_PATCH in locked and LOCK_CAMERA_PATCH not in free
    assert "lock-camera.js" not in free
    loader = f'<script id="{LOADER_ID}"'
    for page in (locked, free):
        assert page.index(HEAD_PATCH) < page.index(loader)
    assert locked.index(LOCK_CAMERA_PATCH) < locked.index(loader)  # runs before viser
    assert viewer_html(lock_camera=True) is viewer_html(lock_camera=True)  # cached per variant
    assert viewer_html() is viewer_html(lock_camera=False)


def test_the_check_page_and_the_viewer_tell_software_webgl_alike() -> None:
    # The check records what the viewer acts on: the same renderer names, the same test.
    study_js = (REPO_ROOT / "static" / "study.js").read_text()
    antialias_js = (REPO_ROOT / "static" / "viewer" / "antialias.js").read_text()
    (in_check,) = re.findall(r"const SOFTWARE_GL = (/[^/]+/i);", study_js)
    (in_viewer,) = re.findall(r"const SOFTWARE = (/[^/]+/i);", antialias_js)
    assert in_check == in_viewer and "swiftshader" in in_check and "llvmpipe" in in_check


def test_the_antialias_script_runs_before_viser_unless_multisampling_is_kept() -> None:
    assert ANTIALIAS_CHOICES == ("auto", "always", "never")
    auto, never, always = (viewer_html(antialias=m).decode() for m in ("auto", "never", "always"))
    script = '<script src="/static/viewer/antialias.js" data-mode="{}"></script>'
    assert script.format("auto") in auto and script.format("never") in never
    assert "antialias.js" not in always
    for page in (auto, never):
        assert page.index("antialias.js") < page.index(f'<script id="{LOADER_ID}"')
    assert viewer_html() == viewer_html(antialias="auto")  # the default
    with pytest.raises(ValueError, match="antialias must be one of auto, always, never"):
        viewer_html(antialias="sometimes")


# -- previews ----------------------------------------------------------------------------------
def test_a_preview_viewer_reports_nothing_and_keeps_a_free_camera(bare_assets: RobotAssets) -> None:
    """Locked study camera, every callback wired: a preview's viewer triggers none of them."""
    from app.viewer.hub import new_preview_id

    layout = load_layout(LAYOUT)
    rest = bare_assets.rest_wxyz[list(bare_assets.arm_joint_indices)]
    asked: list[str] = []
    events: list[tuple] = []
    hub = PlaybackHub(
        rate_hz=30.0,
        speed=1.0,
        require_viewer=False,
        listener=Silent(),
        view_provider=lambda token: asked.append(token),  # type: ignore[func-returns-value]
    )
    picks: queue.Queue[tuple[str, int]] = queue.Queue()
    cameras: queue.Queue[tuple] = queue.Queue()
    server = ViewerServer(
        host="127.0.0.1",
        port=0,
        hub=hub,
        assets=bare_assets,
        camera=LOCKED,
        on_viewer_event=lambda *event: events.append(event),
        on_pick=lambda token, object_id: picks.put((token, object_id)),
        on_camera=lambda *report: cameras.put(report),
    )
    hub.start()
    preview = new_preview_id()
    path = np.linspace((0.2, -0.6, 1.0), (0.5, -0.3, 0.8), 10)
    camera = Camera((1.9, -0.2, 1.4), (0.5, -0.4, 0.9))
    hub.show(preview, ViewState(layout, rest, path=path, camera=camera))
    rig = Rig(server, hub, picks, cameras)
    moved = ((1.0, 1.0, 2.0), (0.0, 0.0, 0.5))

    def at_preview_camera(m: viewer_client.ServerMessage) -> bool:
        return m["type"] == "SetCameraPositionMessage" and tuple(m["position"]) == camera.position

    def at_preview_look_at(m: viewer_client.ServerMessage) -> bool:  # (sent after the position)
        return m["type"] == "SetCameraLookAtMessage" and tuple(m["look_at"]) == camera.look_at

    async def scenario() -> tuple[list, list]:
        ws = await viewer_client.open_viewer(rig.url(preview))
        received = await ws.receive_through(
            viewer_client.is_message("CatmullRomSplineMessage"), WAIT_S
        )
        assert received[-1]["name"] == "/planned_path"
        if not any(at_preview_look_at(m) for m in received):
            received += await ws.receive_through(at_preview_look_at, WAIT_S)
        await ws.send(viewer_client.camera_message(*moved))  # far off the locked viewpoint
        after_move = await ws.receive_all(QUIET_S)  # (to see that nothing puts it back)
        await ws.close()
        await asyncio.sleep(0.3)
        return received, after_move

    try:
        received, after_move = asyncio.run(scenario())
    finally:
        server.stop()
        hub.stop()
    assert any(at_preview_camera(m) for m in received)  # the preview's camera reached the viewer
    assert camera_commands(after_move) == []  # and a move is not put back: a free camera
    received += after_move
    assert not any(m["type"] == "SetSceneNodeClickBindingsMessage" for m in received)
    assert asked == [] and events == [] and picks.empty() and cameras.empty()


# -- the internal server alone -----------------------------------------------------------------
def test_the_internal_server_closes_a_connection_that_names_no_participant(
    free_rig: Rig,
) -> None:
    """The relay checks tokens; a client reaching the internal (loopback) port directly with a
    path of no live participant is closed once it announces itself, and gets no scene."""

    async def scenario(path: str) -> tuple[int | None, list[viewer_client.ServerMessage]]:
        ws = await websockets.connect(
            f"ws://127.0.0.1:{free_rig.server.port}{path}",
            subprotocols=[viewer_client.SUBPROTOCOL],
            max_size=None,
        )
        await ws.send(viewer_client.camera_message())
        received: list[viewer_client.ServerMessage] = []
        with contextlib.suppress(websockets.ConnectionClosed):
            async for frame in ws:  # until the server closes it (a hang fails the timeout)
                received.extend(viewer_client.decode_frame(frame))
        return ws.close_code, received

    for path in ("/", "/p/someone-unknown", "/anything/else"):
        code, received = asyncio.run(asyncio.wait_for(scenario(path), WAIT_S))
        assert code == CLOSE_NOT_A_VIEWER, path
        # Only what every connection gets (viser's world axes, the lights): no table, no robot.
        names = {str(m.get("name")) for m in received if "name" in m}
        assert {name.strip("/").split("/")[0] for name in names} <= {"", "WorldAxes", "lights"}, (
            names
        )
