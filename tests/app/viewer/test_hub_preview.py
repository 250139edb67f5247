"""The hub's preview support: unrecorded playbacks, the preview id namespace, path and camera."""

from __future__ import annotations

import numpy as np

from app.study.enrolment import new_token
from app.viewer.camera import Camera
from app.viewer.hub import PREVIEW_PREFIX, PlaybackHub, ViewState, is_preview_token, new_preview_id
from tests.support.hub_fakes import FakeClient, Recorder, rest, samples

CAMERA = Camera((1.0, 2.0, 3.0), (0.5, 0.5, 0.9))


class PreviewClient(FakeClient):
    def __init__(self) -> None:
        super().__init__()
        self.paths: list[np.ndarray | None] = []
        self.cameras: list[Camera] = []

    def show_path(self, points: np.ndarray | None) -> None:
        self.paths.append(None if points is None else points.copy())

    def set_camera(self, camera: Camera) -> None:
        self.cameras.append(camera)


def make_hub(recorder: Recorder, asked: list[str], *, require_viewer: bool = True) -> PlaybackHub:
    def provider(token: str) -> ViewState | None:
        asked.append(token)
        return rest() if token.startswith("known") else None

    return PlaybackHub(
        rate_hz=10.0,
        speed=1.0,
        require_viewer=require_viewer,
        listener=recorder,
        view_provider=provider,
    )


def play_through(hub: PlaybackHub, start: float = 0.0) -> None:
    for k in range(30):
        hub.tick(start + 0.1 * k)


def test_preview_ids_never_look_like_participant_tokens() -> None:
    ids = {new_preview_id() for _ in range(50)}
    assert len(ids) == 50 and all(is_preview_token(i) for i in ids)
    assert not any(is_preview_token(new_token()) for _ in range(200))
    assert "." in PREVIEW_PREFIX  # not in the URL-safe base64 alphabet of participant tokens
    assert not is_preview_token(None) and not is_preview_token("")


def test_an_unrecorded_playback_emits_no_milestones() -> None:
    recorder, asked = Recorder(), []
    hub = make_hub(recorder, asked)
    client = FakeClient()
    hub.attach("known-a", client)
    hub.play("known-a", play_id=5, view=rest(), arm_wxyz=samples(4), record=False)
    play_through(hub)
    hub.flush_milestones()
    assert recorder.events == [] and not hub.is_playing("known-a")
    assert client.poses[-1][0, 0] == 3.0  # it did play


def test_previews_never_reach_the_view_provider_nor_the_listener() -> None:
    recorder, asked = Recorder(), []
    hub = make_hub(recorder, asked)
    unknown = new_preview_id()
    assert hub.snapshot(unknown) is None  # not shown yet: unknown, without asking anybody
    preview = new_preview_id()
    hub.show(preview, rest())
    client = PreviewClient()
    hub.attach(preview, client)
    hub.play(preview, play_id=0, view=rest(), arm_wxyz=samples(4))  # record left at True
    play_through(hub)
    hub.flush_milestones()
    assert asked == [] and recorder.events == []
    assert client.poses[-1][0, 0] == 3.0


def test_path_and_camera_reach_new_and_attached_viewers() -> None:
    hub = make_hub(Recorder(), [])
    preview = new_preview_id()
    path = np.linspace((0.0, 0.0, 1.0), (0.5, -0.2, 0.8), 7)
    view = ViewState(layout="row", arm_wxyz=np.zeros((7, 4)), path=path, camera=CAMERA)
    hub.show(preview, view)
    client = PreviewClient()
    hub.attach(preview, client)
    assert len(client.paths) == 1 and np.array_equal(client.paths[0], path)
    assert client.cameras == [CAMERA]
    hub.show(preview, ViewState(layout="row", arm_wxyz=np.ones((7, 4)), path=path, camera=CAMERA))
    assert len(client.paths) == 1 and client.cameras == [CAMERA]  # unchanged: not resent
    other = Camera((2.0, 0.0, 1.0), (0.0, 0.0, 0.0))
    hub.play(
        preview,
        play_id=0,
        view=ViewState(layout="row", arm_wxyz=np.ones((7, 4)), camera=other),
        arm_wxyz=samples(3),
    )
    assert client.cameras == [CAMERA, other] and client.paths[-1] is None
    play_through(hub)
    late = PreviewClient()
    hub.attach(preview, late)
    assert late.cameras == [other] and late.paths == []  # the view kept its camera


def test_a_participants_viewer_gets_no_path_or_camera_calls() -> None:
    hub = make_hub(Recorder(), [])
    client = FakeClient()  # has neither show_path nor set_camera
    hub.attach("known-a", client)
    hub.play("known-a", play_id=1, view=rest(), arm_wxyz=samples(3))
    play_through(hub)
    assert hub.viewer_count("known-a") == 1  # nothing failed, so nothing was detached


def test_ranking_after_is_shown_once_the_section_ended() -> None:
    hub = make_hub(Recorder(), [], require_viewer=False)
    preview = new_preview_id()
    hub.show(preview, rest())
    client = PreviewClient()
    hub.attach(preview, client)
    hub.play(preview, play_id=0, view=rest(), arm_wxyz=samples(5), ranking_after=[3, 1])
    hub.tick(0.0)
    hub.tick(0.2)
    assert client.rankings == []
    hub.tick(1.0)
    assert client.rankings == [[3, 1]] and hub.ranking(preview) == (3, 1)


def test_cancel_stops_a_section_where_it_is() -> None:
    recorder = Recorder()
    hub = make_hub(recorder, [])
    client = FakeClient()
    hub.attach("known-a", client)
    assert not hub.cancel("known-a")
    hub.play("known-a", play_id=2, view=rest(), arm_wxyz=samples(20))
    hub.tick(0.0)
    hub.tick(0.5)
    assert hub.cancel("known-a") and not hub.is_playing("known-a")
    hub.flush_milestones()
    assert recorder.events == [("started", "known-a", 2), ("aborted", "known-a", 2)]
    late = FakeClient()
    hub.attach("known-a", late)
    assert late.poses[-1][0, 0] == 5.0
    hub.play("known-a", play_id=3, view=rest(), arm_wxyz=samples(3))  # free to play again
