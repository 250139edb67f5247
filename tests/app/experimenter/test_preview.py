"""The dashboard's 3D preview and replay: what they show (pure), their pages and their plays."""

from __future__ import annotations

import asyncio
import re
import time
from datetime import UTC, datetime, timedelta

import httpx
import numpy as np
import pytest
import websockets
from fastapi.testclient import TestClient
from sqlalchemy import inspect, text
from websockets.typing import Origin

from app.experimenter.preview import (
    STUDY_XI_VARIANT,
    CameraPose,
    PlayTimes,
    PreviewNotFound,
    ReplayCamera,
    build_preview,
    camera_during,
    camera_poses,
    labels_of,
    load_replay,
    motion_choices,
    preview_playback,
    replay_playback,
    replay_sections,
)
from app.models import Event, Ranking, SectionPlay, Trial
from app.study.runtime import StudyRuntime
from app.viewer.camera import Camera
from app.viewer.hub import is_preview_token
from app.viewer.previews import PreviewRegistry
from planners import BASE_HEIGHT_IN_WORLD, clutteredness, load_layout
from tests.support import viewer_client
from tests.support.live import LiveServer
from tests.support.paths import SMALL_STUDY
from tests.support.settings import ADMIN_PASSWORD

pytestmark = pytest.mark.study(SMALL_STUDY)  # the `runtime` fixture's study

T0 = datetime(2026, 1, 5, 12, 0, 0, tzinfo=UTC)
FALLBACK = ReplayCamera(Camera((1.0, 0.0, 1.5), (0.0, 0.0, 1.0)), source="study")


def at(seconds: float) -> datetime:
    return T0 + timedelta(seconds=seconds)


# -- what a preview shows --------------------------------------------------------------------


def test_the_choices_are_the_studys_motions(runtime: StudyRuntime) -> None:
    choices = motion_choices(runtime)
    assert {(c.block, c.target_id, c.planner) for c in choices} == set(runtime.motions)
    assert all(c.target_label for c in choices)


def test_the_path_runs_in_the_world_frame_and_ends_at_the_target(runtime: StudyRuntime) -> None:
    preview = build_preview(runtime, "uncluttered", 2, "straight_line")
    target = preview.layout.by_id(2).position + np.array([0.0, 0.0, BASE_HEIGHT_IN_WORLD])
    assert preview.path_world.shape == (preview.motion.trajectory.n_samples, 3)
    assert np.linalg.norm(preview.path_world[-1] - target) < 0.02
    assert np.linalg.norm(preview.path_world[0] - target) > 0.2
    lifted = preview.motion.trajectory.p_base_gripper[:, 2] + BASE_HEIGHT_IN_WORLD
    assert np.allclose(preview.path_world[:, 2], lifted)


def test_sections_scores_and_xi(runtime: StudyRuntime) -> None:
    preview = build_preview(runtime, "uncluttered", 2, "straight_line")
    assert [s.number for s in preview.sections] == [1, 2, 3]
    assert preview.sections[0].start_index == 0
    assert preview.sections[-1].stop_index == preview.motion.trajectory.n_samples - 1
    for before, after in zip(preview.sections, preview.sections[1:], strict=False):
        assert before.stop_index == after.start_index  # the pause sample is shared
    assert preview.sections[-1].observer_ranking[0] == 2  # at the end the target is nearest
    assert preview.sections[-1].target_probability > preview.sections[0].target_probability
    assert preview.xi_variant == STUDY_XI_VARIANT == "paper"
    assert preview.xi == clutteredness(load_layout("uncluttered-row").positions, variant="paper")
    assert dict(preview.xi_variants).keys() == {"paper", "textbook", "spread", "scale_free"}
    target_scores = [g for g in preview.goal_scores if g.is_target]
    assert [g.object_id for g in target_scores] == [2]
    assert preview.legibility == target_scores[0].legibility
    assert 0.0 <= preview.legibility <= 1.0
    with pytest.raises(PreviewNotFound):
        build_preview(runtime, "uncluttered", 99, "straight_line")


def test_the_preview_playback_draws_the_path_and_plays_each_section(
    runtime: StudyRuntime,
) -> None:
    preview = build_preview(runtime, "uncluttered", 2, "straight_line")
    initial, sections = preview_playback(preview)
    assert initial.path is preview.path_world
    assert initial.camera == runtime.definition.camera_of("uncluttered")  # where the view opens
    assert all(s.view.camera is None for s in sections.values())  # then the camera stays free
    assert sorted(sections) == [1, 2, 3]
    for number, section in sections.items():
        samples = preview.motion.section_samples(number)
        assert np.array_equal(section.arm_wxyz, samples)
        assert np.array_equal(section.view.arm_wxyz, samples[0])
        assert section.ranking_after is None


# -- what a replay shows ---------------------------------------------------------------------


def test_the_replay_camera_is_the_newest_logged_up_to_the_sections_end() -> None:
    poses = [
        CameraPose(at(0), Camera((1.0, 1.0, 1.0), (0.0, 0.0, 0.0))),
        CameraPose(at(20), Camera((3.0, 3.0, 3.0), (0.0, 0.0, 0.0))),  # during section 2
        CameraPose(at(8), Camera((2.0, 2.0, 2.0), (0.0, 0.0, 0.0))),  # before section 1
        CameraPose(at(60), Camera((9.0, 9.0, 9.0), (0.0, 0.0, 0.0))),  # after everything
    ]
    first = PlayTimes(at(9), at(10), at(15))
    second = PlayTimes(at(16), at(17), at(22))
    assert camera_during(poses, first, FALLBACK).camera.position == (2.0, 2.0, 2.0)
    assert camera_during(poses, second, FALLBACK).camera.position == (3.0, 3.0, 3.0)
    chosen = camera_during(poses, second, FALLBACK)
    assert chosen.source == "logged" and chosen.logged_at == at(20)
    unfinished = PlayTimes(at(16), at(17), None)  # watched up to its start
    assert camera_during(poses, unfinished, FALLBACK).camera.position == (2.0, 2.0, 2.0)
    assert camera_during(poses, None, FALLBACK) is FALLBACK  # never played
    early = PlayTimes(at(-5), at(-4), at(-1))
    assert camera_during(poses, early, FALLBACK) is FALLBACK  # nothing logged yet


def test_camera_details_are_read_defensively() -> None:
    good = {"client": 1, "position": [1, 2, 3], "look_at": [0, 0, 1]}
    poses = camera_poses(
        [(at(0), good), (at(1), {"position": [1, 2]}), (at(2), {"look_at": "x"}), (at(3), [])]
    )
    assert poses == [CameraPose(at(0), Camera((1.0, 2.0, 3.0), (0.0, 0.0, 1.0)))]


def test_rankings_become_labels_section_by_section() -> None:
    layout = load_layout("uncluttered-row")
    sections = replay_sections(
        layout,
        3,
        plays={1: PlayTimes(at(0), at(1), at(5)), 2: PlayTimes(at(6), at(7), at(9))},
        rankings={1: [3, 1, 2], 2: [2, 3]},
        poses=[],
        fallback=FALLBACK,
    )
    by_label = {obj.id: obj.label for obj in layout.objects}
    assert sections[0].ranking == (3, 1, 2)
    assert sections[0].ranking_labels == (by_label[3], by_label[1], by_label[2])
    assert sections[0].ranking_words == f"1st {by_label[3]}, 2nd {by_label[1]}, 3rd {by_label[2]}"
    assert sections[2].ranking is None and sections[2].ranking_words == "no ranking"
    assert sections[2].play is None and sections[2].camera is FALLBACK
    assert labels_of(layout, [42]) == ("?42",)


# -- routes ----------------------------------------------------------------------------------


def sign_in(client: TestClient | httpx.Client) -> str:
    """Sign in as the experimenter; returns the session's CSRF token."""
    form = client.get("/admin/login")
    login_token = re.search(r'name="login_token" value="([^"]+)"', form.text)
    assert login_token, form.text
    signed = client.post(
        "/admin/login",
        data={"password": ADMIN_PASSWORD, "next": "/admin/preview", "login_token": login_token[1]},
        follow_redirects=False,
    )
    assert signed.status_code == 303, signed.text
    page = client.get("/admin/preview")
    assert page.status_code == 200
    csrf = re.search(r'name="csrf_token" value="([^"]+)"', page.text)
    assert csrf
    return csrf[1]


def row_counts(client: TestClient) -> dict[str, int]:
    """Rows in every table of the database."""
    engine = client.app.state.services.db.engine  # type: ignore[attr-defined]
    with engine.connect() as connection:
        return {
            table: connection.execute(text(f'SELECT count(*) FROM "{table}"')).scalar_one()
            for table in inspect(engine).get_table_names()
        }


def preview_id_of(page: str) -> str:
    found = re.search(r'action="/admin/preview/([^"/]+)/play"', page)
    assert found, page
    return found[1]


PREVIEW_URL = "/admin/preview?block=uncluttered&target=2&planner=straight_line"


def test_the_pages_need_a_sign_in(client: TestClient) -> None:
    for path in (PREVIEW_URL, "/admin/participants/x/replay/0"):
        response = client.get(path, follow_redirects=False)
        assert response.status_code == 303
        assert response.headers["location"].startswith("/admin/login")
    assert client.get("/viewer/admin/preview.abc").status_code == 401
    played = client.post(
        "/admin/preview/preview.abc/play", data={"section": "1"}, follow_redirects=False
    )
    assert played.status_code == 303 and played.headers["location"].startswith("/admin/login")
    assert client.app.state.services.hub.is_playing("preview.abc") is False  # type: ignore[attr-defined]


def test_a_preview_plays_without_storing_anything(client: TestClient) -> None:
    csrf = sign_in(client)
    before = row_counts(client)
    page = client.get(PREVIEW_URL)
    assert page.status_code == 200
    assert "Play section 3" in page.text and "ξ" in page.text and "Legibility" in page.text
    assert "<script>" not in page.text and "style=" not in page.text  # the CSP forbids them
    preview_id = preview_id_of(page.text)
    assert is_preview_token(preview_id)
    assert page.text.count(f'name="csrf_token" value="{csrf}"') == 1 + 3  # sign-out + 3 plays
    assert client.get(PREVIEW_URL).text.count(preview_id) >= 1  # a reload reuses it
    assert preview_id_of(client.get(PREVIEW_URL).text) == preview_id
    hub = client.app.state.services.hub  # type: ignore[attr-defined]
    refused = client.post(f"/admin/preview/{preview_id}/play", data={"section": "1"})
    assert refused.status_code == 403  # no CSRF token
    played = client.post(
        f"/admin/preview/{preview_id}/play",
        data={"section": "1", "csrf_token": csrf},
        headers={"Accept": "application/json"},
    )
    rest = hub.snapshot(preview_id)[1]
    assert played.status_code == 202 and played.json() == {"playing": 1}
    deadline = time.monotonic() + 30
    while hub.is_playing(preview_id):
        assert time.monotonic() < deadline, "the section never ended"
        time.sleep(0.05)
    assert not np.array_equal(hub.snapshot(preview_id)[1], rest)  # it played: the arm moved
    form = client.post(
        f"/admin/preview/{preview_id}/play",
        data={"section": "2", "csrf_token": csrf, "back": PREVIEW_URL},
        follow_redirects=False,
    )
    assert form.status_code == 303 and form.headers["location"] == PREVIEW_URL
    missing = client.post(
        f"/admin/preview/{preview_id}/play", data={"section": "9", "csrf_token": csrf}
    )
    assert missing.status_code == 404
    hub.flush_milestones()
    assert row_counts(client) == before  # nobody created, nothing stored
    bad = client.get("/admin/preview?block=uncluttered&target=77&planner=straight_line")
    assert bad.status_code == 404 and "no such motion" in bad.text
    assert client.get("/viewer/admin/preview.abc").status_code == 503  # viewer disabled here


def enrol_with_history(client: TestClient) -> tuple[str, int]:
    """A participant whose trial 1 has two sections watched, a ranking and camera moves."""
    token = client.post("/api/participants", json={}).json()["token"]
    db = client.app.state.services.db  # type: ignore[attr-defined]
    with db.write() as session:
        participant_id = session.execute(
            text("SELECT id FROM participants WHERE token = :t"), {"t": token}
        ).scalar_one()
        trial = session.query(Trial).filter_by(participant_id=participant_id, position=1).one()
        session.add_all(
            [
                SectionPlay(
                    trial_id=trial.id,
                    section=1,
                    requested_at=at(9),
                    started_at=at(10),
                    ended_at=at(15),
                ),
                SectionPlay(
                    trial_id=trial.id,
                    section=2,
                    requested_at=at(30),
                    started_at=at(31),
                    ended_at=at(36),
                ),
                Ranking(
                    trial_id=trial.id,
                    section=1,
                    ranking=[2, 1, 3],
                    submitted_at=at(20),
                    response_time_ms=900,
                ),
                Event(
                    participant_id=participant_id,
                    at=at(5),
                    kind="camera_changed",
                    detail={"client": 1, "position": [1.1, -0.4, 1.6], "look_at": [0.4, -0.4, 0.9]},
                ),
                Event(
                    participant_id=participant_id,
                    at=at(33),
                    kind="camera_changed",
                    detail={"client": 1, "position": [1.2, -0.2, 1.7], "look_at": [0.4, -0.4, 0.9]},
                ),
            ]
        )
    return token, 1


def test_a_replay_shows_the_participants_sections_and_rankings(client: TestClient) -> None:
    token, position = enrol_with_history(client)
    runtime = client.app.state.services.runtime  # type: ignore[attr-defined]
    with client.app.state.services.db.read() as session:  # type: ignore[attr-defined]
        replay = load_replay(session, runtime, token, position)
        with pytest.raises(PreviewNotFound):
            load_replay(session, runtime, "nobody", 0)
    assert [s.camera.camera.position for s in replay.sections] == [
        (1.1, -0.4, 1.6),
        (1.2, -0.2, 1.7),
        runtime.definition.viewer.camera.position,
    ]
    assert replay.sections[0].ranking == (2, 1, 3) and replay.sections[1].ranking is None
    initial, sections = replay_playback(replay)
    assert initial.camera == Camera((1.1, -0.4, 1.6), (0.4, -0.4, 0.9)) and initial.path is None
    assert sections[1].ranking_after == (2, 1, 3)

    csrf = sign_in(client)
    before = row_counts(client)
    page = client.get(f"/admin/participants/{token}/replay/{position}")
    assert page.status_code == 200, page.text
    labels = labels_of(replay.preview.layout, [2, 1, 3])
    assert f"1st {labels[0]}, 2nd {labels[1]}, 3rd {labels[2]}" in page.text
    assert "no ranking" in page.text and "not played" in page.text
    assert 'name="csrf_token" value=""' not in page.text
    preview_id = preview_id_of(page.text)
    played = client.post(
        f"/admin/preview/{preview_id}/play",
        data={"section": "1", "csrf_token": csrf},
        headers={"Accept": "application/json"},
    )
    assert played.status_code == 202
    hub = client.app.state.services.hub  # type: ignore[attr-defined]
    deadline = time.monotonic() + 30
    while hub.is_playing(preview_id):
        assert time.monotonic() < deadline
        time.sleep(0.05)
    assert hub.ranking(preview_id) == (2, 1, 3)  # badged once the section ended
    hub.flush_milestones()
    assert row_counts(client) == before
    assert client.get(f"/admin/participants/{token}/replay/99").status_code == 404


def test_idle_previews_are_forgotten_and_their_number_is_bounded() -> None:
    from app.viewer.hub import PlaybackHub, ViewState
    from tests.support.hub_fakes import Silent

    now = [0.0]
    hub = PlaybackHub(
        rate_hz=10.0,
        speed=1.0,
        require_viewer=False,
        listener=Silent(),
        view_provider=lambda token: None,
    )
    registry = PreviewRegistry(hub, idle_s=60.0, max_entries=3, clock=lambda: now[0])
    view = ViewState(layout="row", arm_wxyz=np.zeros((7, 4)))
    first = registry.open(owner="a", key="k1", initial=view, sections={})
    assert registry.open(owner="a", key="k1", initial=view, sections={}).preview_id == (
        first.preview_id
    )
    assert registry.open(owner="b", key="k1", initial=view, sections={}) is not first
    assert hub.snapshot(first.preview_id) is not None
    now[0] = 61.0
    registry.sweep()
    assert len(registry) == 0 and hub.snapshot(first.preview_id) is None
    for k in range(5):
        now[0] += 1
        registry.open(owner="a", key=k, initial=view, sections={})
    assert len(registry) == 3


# -- a real viewer ---------------------------------------------------------------------------


@pytest.fixture
def live(live_server: LiveServer) -> str:
    """'host:port' of the small study served with the 3D view on, playback 10x."""
    return live_server(viewer_speed=10.0).removeprefix("http://")


def test_a_preview_section_streams_arm_poses_to_a_real_viewer(live: str) -> None:
    with httpx.Client(base_url=f"http://{live}", timeout=30) as http:
        csrf = sign_in(http)
        page = http.get(PREVIEW_URL)
        preview_id = preview_id_of(page.text)
        frame = http.get(f"/viewer/admin/{preview_id}")
        assert (
            frame.status_code == 200
            and "frame-ancestors 'self'" in frame.headers["content-security-policy"]
        )
        cookie = f"study_admin={http.cookies['study_admin']}"
        url = f"ws://{live}/viewer/admin/{preview_id}"

        orientations: set[tuple] = set()

        def shoulder_turned_three_times(m: dict) -> bool:
            if m["type"] == "SetOrientationMessage" and m["name"].endswith("/right_s0"):
                orientations.add(tuple(m["wxyz"]))
            return len(orientations) >= 3

        async def watch() -> list[dict]:
            with pytest.raises(websockets.InvalidStatus):  # no cookie: refused
                await viewer_client.connect(url)
            with pytest.raises(websockets.InvalidStatus):  # another site's page: refused
                await websockets.connect(
                    url,
                    subprotocols=[viewer_client.SUBPROTOCOL],
                    origin=Origin("http://elsewhere.example"),
                    additional_headers={"Cookie": cookie},
                )
            ws = await websockets.connect(
                url,
                subprotocols=[viewer_client.SUBPROTOCOL],
                max_size=None,
                additional_headers={"Cookie": cookie},
            )
            await ws.send(viewer_client.camera_message())
            viewer = viewer_client.FakeViewer(ws)
            try:
                await viewer.receive_until(
                    viewer_client.is_message("CatmullRomSplineMessage"), timeout_s=60
                )
                played = http.post(
                    f"/admin/preview/{preview_id}/play",
                    data={"section": "1", "csrf_token": csrf},
                    headers={"Accept": "application/json"},
                )
                assert played.status_code == 202, played.text
                return await viewer.receive_through(shoulder_turned_three_times, timeout_s=60)
            finally:
                await viewer.close()

        messages = asyncio.run(watch())
        shoulder = [
            tuple(m["wxyz"])
            for m in messages
            if m["type"] == "SetOrientationMessage" and m["name"].endswith("/right_s0")
        ]
        assert len(set(shoulder)) >= 3, {m["type"] for m in messages}  # the arm moved
