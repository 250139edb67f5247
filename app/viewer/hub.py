"""Which 3D views belong to which participant, and one player thread that plays their sections.

The server decides what plays. A participant asks for a section; it waits until one of their
viewers is attached (when required), then one player thread indexes the section's samples by
wall clock and pushes the arm pose to that participant's viewers only. Late ticks skip samples
instead of slowing down, so one busy participant cannot stretch another's playback.

Milestones (a section started, ended, was aborted) go to the listener (storage) on one worker
thread, never the player thread or viser's callbacks, in batches: everything that happened
since the last delivery arrives in one call, so storing them takes one transaction however many
participants watch at once. The hub never calls out (to the database, say) holding its lock.
"""

from __future__ import annotations

import logging
import queue
import secrets
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from datetime import UTC, datetime
from typing import Any, Protocol

import numpy as np

from app.viewer.camera import Camera
from app.vocabulary import MilestoneKind

log = logging.getLogger(__name__)

# Experimenters' previews and replays are views of nobody: their ids start with this prefix,
# whose "." never occurs in a participant token (URL-safe base64), so the two cannot collide.
# The hub never asks `view_provider` (the database) about them and never emits their milestones.
PREVIEW_PREFIX = "preview."
# A section starts this much before its first tick was due, so that a tick on time to the
# microsecond (or a rounding error in the grid) does not land a hair before its sample.
GRID_SLACK_S = 1e-4


def new_preview_id() -> str:
    """A fresh, unguessable preview id (never a participant token)."""
    return PREVIEW_PREFIX + secrets.token_urlsafe(18)


def is_preview_token(token: str | None) -> bool:
    """True for ids of experimenters' previews and replays."""
    return bool(token) and str(token).startswith(PREVIEW_PREFIX)


class ClientView(Protocol):
    """One connected 3D view (a browser tab) of a participant."""

    def show_layout(self, layout: Any) -> None:
        """Replace the objects on the table; their rank badges go with them."""

    def set_arm(self, arm_wxyz: np.ndarray) -> None:
        """Pose the 7 arm joint frames. Shape: (7, 4), w first."""

    def show_ranking(self, ranking: list[int | None]) -> None:
        """Badge the ranked objects with their rank (ranking[0] is rank 1; None an empty rank,
        which keeps the numbers of the ranks after it), no others."""

    def show_path(self, points: np.ndarray | None) -> None:
        """Draw a planned gripper path over the table (world frame, Shape: (N, 3)); None: none."""

    def set_camera(self, camera: Camera) -> None:
        """Move this view's camera (world frame)."""


@dataclass(frozen=True)
class Milestone:
    """A section of a participant started, ended or was aborted (server wall clock, UTC)."""

    kind: MilestoneKind
    token: str
    play_id: int
    at: datetime
    reason: str = ""


class PlaybackListener(Protocol):
    """Receives the milestones that happened since its last call, oldest first.

    Returns what some participants' views should show now, by token (after a reach, say, the
    next trial's table); the hub shows it once the listener is done (its storage committed).
    """

    def record(self, milestones: Sequence[Milestone]) -> Mapping[str, ViewState]: ...


@dataclass(frozen=True)
class ViewState:
    """What a participant's view shows when nothing plays: a layout and the arm at rest.

    Previews may also draw a planned path; `camera` moves the viewers' camera (a participant's
    view carries its block's camera; None leaves the camera where it is).
    """

    layout: Any
    arm_wxyz: np.ndarray  # Shape: (7, 4)
    path: np.ndarray | None = None  # Shape: (N, 3), world frame
    camera: Camera | None = None


def _same_path(a: np.ndarray | None, b: np.ndarray | None) -> bool:
    if a is None or b is None:
        return a is b
    return a is b or (a.shape == b.shape and bool(np.array_equal(a, b)))


@dataclass
class _Playback:
    play_id: int
    arm_wxyz: np.ndarray  # Shape: (S, 7, 4), the section's samples, first = rest pose
    record: bool = True  # False: no milestones at all (previews)
    ranking_after: tuple[int | None, ...] | None = None  # badges to show once the section ended
    t0: float | None = None
    last_index: int = -1


@dataclass
class _Participant:
    view: ViewState
    clients: list[ClientView] = field(default_factory=list)
    playback: _Playback | None = None
    ranking: tuple[int | None, ...] = ()  # object ids (None: empty), rank 1 first


def _now_utc() -> datetime:
    return datetime.now(UTC)


class PlaybackHub:
    """Registry of participants' views plus the player thread."""

    def __init__(
        self,
        *,
        rate_hz: float,
        speed: float,
        require_viewer: bool,
        listener: PlaybackListener,
        view_provider: Callable[[str], ViewState | None],
    ) -> None:
        if rate_hz <= 0:
            raise ValueError("rate_hz must be positive")
        if speed <= 0:
            raise ValueError("speed must be positive")
        self._rate_hz = rate_hz
        self._speed = speed
        self._require_viewer = require_viewer
        self._listener = listener
        self._view_provider = view_provider
        self._lock = threading.RLock()
        self._participants: dict[str, _Participant] = {}
        self._milestones: queue.SimpleQueue[Milestone | None] = queue.SimpleQueue()
        self._stop = threading.Event()
        self._wake = threading.Event()
        self._thread: threading.Thread | None = None
        self._recorder: threading.Thread | None = None

    # -- lifecycle -------------------------------------------------------------------------
    def start(self) -> None:
        """Start the player thread and the thread that delivers milestones."""
        if self._thread is None:
            self._thread = threading.Thread(target=self._run, name="player", daemon=True)
            self._thread.start()
        if self._recorder is None:
            self._recorder = threading.Thread(
                target=self._deliver_milestones, name="playback-milestones", daemon=True
            )
            self._recorder.start()

    def stop(self) -> None:
        """Stop the player thread and deliver the milestones still pending."""
        self._stop.set()
        self._wake.set()
        if self._thread is not None:
            self._thread.join(timeout=5)
            self._thread = None
        if self._recorder is not None:
            self._milestones.put(None)
            self._recorder.join(timeout=30)
            self._recorder = None
        else:
            self.flush_milestones()

    # -- participants and viewers ----------------------------------------------------------
    def _known(self, token: str) -> bool:
        """True once the participant has an entry; asks `view_provider` (outside the lock).

        Previews are known only once shown; `view_provider` is never asked about them.
        """
        with self._lock:
            if token in self._participants:
                return True
        if is_preview_token(token):
            return False
        view = self._view_provider(token)  # may read the database: never under the lock
        if view is None:
            return False
        with self._lock:
            self._participants.setdefault(token, _Participant(view=view))
        return True

    def _entry(self, token: str) -> _Participant | None:
        return self._participants.get(token)

    def snapshot(self, token: str) -> tuple[ViewState, np.ndarray] | None:
        """(view, current arm pose (7, 4)) to build a new viewer with, or None if unknown."""
        if not self._known(token):
            return None
        with self._lock:
            entry = self._entry(token)
            if entry is None:
                return None
            return entry.view, self._current_pose(entry)

    def attach(self, token: str, client: ClientView) -> None:
        """Register a viewer built from `snapshot`; it gets the newest pose right away."""
        self._known(token)
        with self._lock:
            entry = self._entry(token)
            if entry is None:
                raise KeyError(f"unknown participant {token!r}")
            entry.clients.append(client)
            pose = self._current_pose(entry)
            view = entry.view
            if entry.ranking:
                self._push_ranking([client], entry.ranking)
        self._push([client], pose)
        self._push_extras([client], view, path=view.path is not None, camera=True)
        self._wake.set()

    def detach(self, client: ClientView) -> None:
        """Forget a viewer (its browser tab closed or reloaded)."""
        with self._lock:
            for entry in self._participants.values():
                if client in entry.clients:
                    entry.clients.remove(client)

    def viewer_count(self, token: str) -> int:
        """Number of attached viewers of this participant."""
        with self._lock:
            entry = self._participants.get(token)
            return len(entry.clients) if entry else 0

    def is_playing(self, token: str) -> bool:
        """True while a section of this participant is queued or playing."""
        with self._lock:
            entry = self._participants.get(token)
            return bool(entry and entry.playback)

    def show(self, token: str, view: ViewState) -> None:
        """Set what the participant's viewers show at rest (a new trial's table, say)."""
        with self._lock:
            entry = self._participants.get(token)
            if entry is None:
                self._participants[token] = _Participant(view=view)
                return
            changed = entry.view.layout != view.layout
            path_changed = not _same_path(entry.view.path, view.path)
            camera_changed = entry.view.camera != view.camera
            entry.view = view
            if changed:
                entry.ranking = ()  # badges belong to the old objects (show_layout drops them)
            clients = list(entry.clients)
            pose = self._current_pose(entry)
        # The camera first: a view lays its labels out for the camera it has (scene.py).
        self._push_extras(clients, view, path=False, camera=camera_changed)
        for client in clients:
            if changed:
                client.show_layout(view.layout)
        self._push(clients, pose)
        self._push_extras(clients, view, path=path_changed, camera=False)

    def show_ranking(self, token: str, ranking: Sequence[int | None]) -> None:
        """Show this ranking (object ids, rank 1 first, None an empty rank) in the viewers.

        Kept per participant, so a viewer that reconnects shows it too; a new layout clears it.
        """
        self._known(token)
        with self._lock:
            entry = self._entry(token)
            if entry is None:
                raise KeyError(f"unknown participant {token!r}")
            entry.ranking = tuple(None if i is None else int(i) for i in ranking)
            # Pushed under the lock so two quick changes reach every viewer in order.
            self._push_ranking(list(entry.clients), entry.ranking)

    def ranking(self, token: str) -> tuple[int | None, ...]:
        """The ranking the participant's viewers show (empty if none)."""
        with self._lock:
            entry = self._participants.get(token)
            return entry.ranking if entry else ()

    def play(
        self,
        token: str,
        *,
        play_id: int,
        view: ViewState,
        arm_wxyz: np.ndarray,
        record: bool = True,
        ranking_after: Sequence[int] | None = None,
    ) -> None:
        """Queue one section. Shape of arm_wxyz: (S, 7, 4); it starts at the rest pose.

        `record=False` (always so for previews): no milestones, so nothing is stored or
        counted. `ranking_after`: badges the viewers show once the section ended (replays).
        """
        if arm_wxyz.ndim != 3 or arm_wxyz.shape[1:] != (7, 4) or len(arm_wxyz) < 2:
            raise ValueError("arm_wxyz must have shape (S, 7, 4) with S >= 2")
        with self._lock:
            entry = self._participants.get(token)
            if entry is not None and entry.playback is not None:
                raise RuntimeError("a section is already playing for this participant")
        self.show(token, view)
        after = None if ranking_after is None else tuple(int(i) for i in ranking_after)
        with self._lock:
            self._participants[token].playback = _Playback(
                play_id=play_id,
                arm_wxyz=arm_wxyz,
                record=record and not is_preview_token(token),
                ranking_after=after,
            )
        self._wake.set()

    def cancel(self, token: str, reason: str = "cancelled") -> bool:
        """Stop the section queued or playing (the arm stays where it is); False if none."""
        with self._lock:
            entry = self._participants.get(token)
            if entry is None or entry.playback is None:
                return False
            playback, entry.playback = entry.playback, None
            entry.view = replace(entry.view, arm_wxyz=self._pose_of(playback, entry.view))
            if playback.record and playback.t0 is not None:
                self._notify(MilestoneKind.ABORTED, token, playback.play_id, reason)
        return True

    def forget(self, token: str) -> None:
        """Drop a participant's in-memory state (their viewers stay connected but idle)."""
        with self._lock:
            self._participants.pop(token, None)

    # -- player ------------------------------------------------------------------------------
    def _current_pose(self, entry: _Participant) -> np.ndarray:
        playback = entry.playback
        if playback is None:
            return entry.view.arm_wxyz
        return self._pose_of(playback, entry.view)

    @staticmethod
    def _pose_of(playback: _Playback, view: ViewState) -> np.ndarray:
        if playback.last_index < 0:
            return view.arm_wxyz
        return playback.arm_wxyz[playback.last_index]

    def _push_extras(
        self, clients: list[ClientView], view: ViewState, *, path: bool, camera: bool
    ) -> None:
        """The preview extras: the drawn path and the camera (participants' views have none)."""
        for client in clients:
            try:
                if path:
                    client.show_path(view.path)
                if camera and view.camera is not None:
                    client.set_camera(view.camera)
            except Exception:  # a closing connection must not stop the others
                log.exception("viewer path or camera update failed; detaching it")
                self.detach(client)

    def _push(self, clients: list[ClientView], arm_wxyz: np.ndarray) -> None:
        for client in clients:
            try:
                client.set_arm(arm_wxyz)
            except Exception:  # a closing connection must not stop everyone's playback
                log.exception("viewer update failed; detaching it")
                self.detach(client)

    def _push_ranking(self, clients: list[ClientView], ranking: tuple[int | None, ...]) -> None:
        for client in clients:
            try:
                client.show_ranking(list(ranking))
            except Exception:  # a closing connection must not stop the others
                log.exception("viewer ranking update failed; detaching it")
                self.detach(client)

    def _notify(
        self,
        kind: MilestoneKind,
        token: str,
        play_id: int,
        reason: str = "",
    ) -> None:
        self._milestones.put(Milestone(kind, token, play_id, _now_utc(), reason))

    def _drain(self) -> tuple[list[Milestone], bool]:
        """Everything queued now, and whether the stop mark was among it."""
        batch: list[Milestone] = []
        stopped = False
        while True:
            try:
                item = self._milestones.get_nowait()
            except queue.Empty:
                return batch, stopped
            if item is None:
                stopped = True
            else:
                batch.append(item)

    def _deliver(self, batch: list[Milestone]) -> None:
        if not batch:
            return
        try:
            shows = self._listener.record(batch)
        except Exception:
            log.exception("storing %d playback milestone(s) failed", len(batch))
            return
        for token, view in shows.items():
            self.show(token, view)

    def flush_milestones(self) -> None:
        """Deliver the pending milestones now, on the caller's thread (tests, shutdown)."""
        self._deliver(self._drain()[0])

    def _deliver_milestones(self) -> None:
        stopped = False
        while not stopped:
            first = self._milestones.get()  # wait for one, then take all that piled up
            batch, stopped = self._drain()
            if first is None:
                stopped = True
            else:
                batch.insert(0, first)
            self._deliver(batch)

    def tick(self, now: float, due: float | None = None) -> None:
        """Advance every playback to wall-clock time `now` (monotonic seconds).

        `due` is when this tick was due (the player ticks on a fixed grid, and a tick runs a
        little after it is due); a section that starts on this tick is indexed from then. From
        `now` instead, a section that started on a late tick had each later, less late tick
        fall a fraction of a sample short: that tick repeated the last sample and the next one
        skipped a sample (15% of the frames with 100 viewers).
        """
        updates: list[tuple[list[ClientView], np.ndarray]] = []
        with self._lock:
            for token, entry in self._participants.items():
                playback = entry.playback
                if playback is None:
                    continue
                attached = bool(entry.clients)
                if playback.t0 is None:
                    if attached or not self._require_viewer:
                        playback.t0 = now if due is None else min(due, now) - GRID_SLACK_S
                        playback.last_index = 0
                        if playback.record:
                            self._notify(MilestoneKind.STARTED, token, playback.play_id)
                    continue
                if self._require_viewer and not attached:
                    # Nobody watches: the participant must see the whole section, so replay later.
                    entry.playback = None
                    if playback.record:
                        self._notify(
                            MilestoneKind.ABORTED,
                            token,
                            playback.play_id,
                            "viewer disconnected during playback",
                        )
                    continue
                last = len(playback.arm_wxyz) - 1
                index = min(int((now - playback.t0) * self._rate_hz * self._speed), last)
                if index != playback.last_index:
                    playback.last_index = index
                    updates.append((list(entry.clients), playback.arm_wxyz[index]))
                if index == last:
                    entry.view = replace(entry.view, arm_wxyz=playback.arm_wxyz[last])
                    entry.playback = None
                    if playback.ranking_after is not None:
                        entry.ranking = playback.ranking_after
                        self._push_ranking(list(entry.clients), entry.ranking)
                    if playback.record:
                        self._notify(MilestoneKind.ENDED, token, playback.play_id)
        for clients, pose in updates:
            self._push(clients, pose)

    def _has_work(self) -> bool:
        with self._lock:
            return any(entry.playback for entry in self._participants.values())

    def _run(self) -> None:
        # Ticks at the sample rate whatever the speed: a faster playback skips samples.
        period = 1.0 / self._rate_hz
        next_tick = time.monotonic()
        while not self._stop.is_set():
            if not self._has_work():
                self._wake.wait(timeout=0.5)
                self._wake.clear()
                next_tick = time.monotonic()
                continue
            try:
                self.tick(time.monotonic(), due=next_tick)
            except Exception:
                log.exception("player tick failed")
            next_tick += period
            delay = next_tick - time.monotonic()
            if delay > 0:
                self._stop.wait(delay)
            else:
                # Overloaded: skip the ticks already missed rather than burst, on the same
                # grid (the sections that play were started on it).
                next_tick += period * (-delay // period)
