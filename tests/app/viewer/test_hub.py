"""The player: wall-clock indexing, per-participant isolation, waiting for and losing viewers."""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest

from app.viewer.hub import PlaybackHub, ViewState
from tests.support.hub_fakes import FakeClient, Recorder, rest, samples


def make_hub(
    recorder: Recorder, *, require_viewer: bool = True, rate_hz: float = 10.0
) -> PlaybackHub:
    return PlaybackHub(
        rate_hz=rate_hz,
        speed=1.0,
        require_viewer=require_viewer,
        listener=recorder,
        view_provider=lambda token: rest() if token.startswith("known") else None,
    )


def flush(hub: PlaybackHub) -> None:
    hub.flush_milestones()


def test_a_section_waits_for_a_viewer_then_plays_by_wall_clock() -> None:
    recorder = Recorder()
    hub = make_hub(recorder)
    hub.play("known-a", play_id=7, view=rest(), arm_wxyz=samples(11))
    hub.tick(0.0)
    hub.tick(5.0)
    flush(hub)
    assert recorder.events == []  # nobody watches yet
    client = FakeClient()
    hub.attach("known-a", client)
    assert client.poses[-1][0, 0] == -1.0  # new viewer starts at the rest pose
    hub.tick(100.0)  # starts now
    hub.tick(100.35)  # 10 Hz: sample 3
    assert client.poses[-1][0, 0] == 3.0
    hub.tick(100.38)  # same sample: nothing new is sent
    n = len(client.poses)
    hub.tick(100.39)
    assert len(client.poses) == n
    hub.tick(100.95)  # a late tick skips samples instead of slowing down
    assert client.poses[-1][0, 0] == 9.0
    hub.tick(101.5)
    assert client.poses[-1][0, 0] == 10.0
    flush(hub)
    assert recorder.events == [("started", "known-a", 7), ("ended", "known-a", 7)]
    assert not hub.is_playing("known-a")
    late = FakeClient()
    hub.attach("known-a", late)
    assert late.poses[-1][0, 0] == 10.0  # a reload after the section shows where it stopped


def test_a_section_started_on_a_late_tick_shows_every_sample_on_time_ticks() -> None:
    # The player ticks on a grid (due every 0.1 s here) and each tick runs a little late. A
    # section that starts on a tick 4 ms late is indexed from when that tick was due, so the
    # later ticks, less late, still show one new sample each: none repeated, none skipped.
    hub = make_hub(Recorder())
    client = FakeClient()
    hub.attach("known-a", client)
    hub.play("known-a", play_id=1, view=rest(), arm_wxyz=samples(6))
    lateness = [0.004, 0.0002, 0.001, 0.0, 0.003, 0.0001]
    for k, late in enumerate(lateness):
        hub.tick(200.0 + 0.1 * k + late, due=200.0 + 0.1 * k)
    assert [pose[0, 0] for pose in client.poses if pose[0, 0] >= 0] == [1.0, 2.0, 3.0, 4.0, 5.0]


def test_only_the_participants_own_viewers_move() -> None:
    hub = make_hub(Recorder())
    a, b = FakeClient(), FakeClient()
    hub.attach("known-a", a)
    hub.attach("known-b", b)
    hub.play("known-a", play_id=1, view=rest(), arm_wxyz=samples(5))
    for t in (0.0, 0.1, 0.2, 0.3, 0.4):
        hub.tick(t)
    assert len(a.poses) == 6 and len(b.poses) == 1


def test_losing_every_viewer_mid_section_aborts_it_for_a_replay() -> None:
    recorder = Recorder()
    hub = make_hub(recorder)
    client = FakeClient()
    hub.attach("known-a", client)
    hub.play("known-a", play_id=3, view=rest(), arm_wxyz=samples(20))
    hub.tick(0.0)
    hub.tick(0.5)
    hub.detach(client)
    hub.tick(0.6)
    flush(hub)
    assert recorder.events == [("started", "known-a", 3), ("aborted", "known-a", 3)]
    assert not hub.is_playing("known-a")
    again = FakeClient()
    hub.attach("known-a", again)
    assert again.poses[-1][0, 0] == -1.0  # back at the section's start


def test_without_required_viewer_a_section_plays_unwatched() -> None:
    recorder = Recorder()
    hub = make_hub(recorder, require_viewer=False)
    hub.play("known-a", play_id=1, view=rest(), arm_wxyz=samples(3))
    hub.tick(0.0)
    hub.tick(1.0)
    flush(hub)
    assert [e[0] for e in recorder.events] == ["started", "ended"]


def test_errors() -> None:
    hub = make_hub(Recorder())
    with pytest.raises(KeyError, match="unknown participant"):
        hub.attach("stranger", FakeClient())
    assert hub.snapshot("stranger") is None
    with pytest.raises(ValueError, match="shape"):
        hub.play("known-a", play_id=1, view=rest(), arm_wxyz=np.zeros((1, 7, 4)))
    hub.play("known-a", play_id=1, view=rest(), arm_wxyz=samples(3))
    with pytest.raises(RuntimeError, match="already playing"):
        hub.play("known-a", play_id=2, view=rest(), arm_wxyz=samples(3))
    with pytest.raises(ValueError, match="rate_hz"):
        PlaybackHub(
            rate_hz=0,
            speed=1,
            require_viewer=True,
            listener=Recorder(),
            view_provider=lambda t: None,
        )


def test_a_failing_viewer_is_dropped_without_stopping_playback() -> None:
    class Broken(FakeClient):
        def set_arm(self, arm_wxyz: np.ndarray) -> None:
            raise ConnectionError("gone")

    hub = make_hub(Recorder())
    good = FakeClient()
    hub.attach("known-a", good)
    hub.attach("known-a", Broken())
    assert hub.viewer_count("known-a") == 1
    hub.play("known-a", play_id=1, view=rest(), arm_wxyz=samples(3))
    hub.tick(0.0)
    hub.tick(0.25)
    assert good.poses[-1][0, 0] == 2.0


def test_a_new_layout_is_sent_to_attached_viewers() -> None:
    hub = make_hub(Recorder())
    client = FakeClient()
    hub.attach("known-a", client)
    hub.show("known-a", ViewState(layout="clutter", arm_wxyz=np.zeros((7, 4))))
    hub.show("known-a", ViewState(layout="clutter", arm_wxyz=np.ones((7, 4))))
    assert client.layouts == ["clutter"]
    assert client.poses[-1][0, 0] == 1.0


def test_milestones_arrive_in_one_batch_and_the_views_returned_are_shown() -> None:
    later = ViewState(layout="next-table", arm_wxyz=np.zeros((7, 4)))
    recorder = Recorder(shows={"known-a": later})
    hub = make_hub(recorder, require_viewer=False)
    client = FakeClient()
    hub.attach("known-a", client)
    hub.play("known-a", play_id=1, view=rest(), arm_wxyz=samples(3))
    hub.play("known-b", play_id=2, view=rest(), arm_wxyz=samples(3))
    hub.tick(0.0)
    hub.tick(1.0)
    flush(hub)
    assert recorder.batches == [4]  # two starts and two ends, stored together
    assert sorted(recorder.events) == [
        ("ended", "known-a", 1),
        ("ended", "known-b", 2),
        ("started", "known-a", 1),
        ("started", "known-b", 2),
    ]
    assert client.layouts == ["next-table"]  # shown once the listener returned


def test_the_view_provider_runs_outside_the_hub_lock() -> None:
    """The provider reads the database; the player thread must never wait for that."""
    calls: list[bool] = []
    hub: PlaybackHub

    def provider(token: str) -> ViewState:
        other = threading.Thread(target=lambda: calls.append(hub.is_playing("x")))
        other.start()
        other.join(timeout=30)  # would time out if the provider ran under the lock
        calls.append(not other.is_alive())
        return rest()

    hub = PlaybackHub(
        rate_hz=10, speed=1, require_viewer=True, listener=Recorder(), view_provider=provider
    )
    assert hub.snapshot("someone") is not None
    assert calls == [False, True]


def test_stop_delivers_pending_milestones() -> None:
    recorder = Recorder()
    hub = make_hub(recorder, require_viewer=False)
    hub.start()
    hub.play("known-a", play_id=5, view=rest(), arm_wxyz=samples(2))
    deadline = time.monotonic() + 30
    while hub.is_playing("known-a"):
        assert time.monotonic() < deadline
        time.sleep(0.01)
    hub.stop()
    assert [e[0] for e in recorder.events] == ["started", "ended"]
