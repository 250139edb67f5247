"""The experimenters' open previews and replays: in memory only, forgotten when idle.

Each has a preview id (`hub.new_preview_id`, never a participant token) under which the hub
keeps its view; its sections play unrecorded. An entry unused for `idle_s` is forgotten (by
the hub too), and at most `max_entries` are kept (the least recently used goes first), so
memory stays bounded however many pages are opened. Nothing here touches the database.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Hashable, Mapping
from dataclasses import dataclass, field

import numpy as np

from app.viewer.hub import PlaybackHub, ViewState, new_preview_id

PREVIEW_IDLE_S = 30 * 60
MAX_PREVIEWS = 64


@dataclass(frozen=True)
class PreviewSection:
    """One playable section: its samples, the view it starts from, the badges after it."""

    number: int
    arm_wxyz: np.ndarray  # Shape: (S, 7, 4)
    view: ViewState
    ranking_after: tuple[int, ...] | None = None


@dataclass
class PreviewEntry:
    preview_id: str
    owner: str  # the experimenter's session id (a reload of their page reuses the entry)
    key: Hashable  # what it shows, e.g. ("preview", block, target, planner)
    initial: ViewState
    sections: Mapping[int, PreviewSection]
    last_used: float = field(default=0.0)


class PreviewRegistry:
    """Thread-safe open previews; drives the hub for them (never under its own lock)."""

    def __init__(
        self,
        hub: PlaybackHub,
        *,
        idle_s: float = PREVIEW_IDLE_S,
        max_entries: int = MAX_PREVIEWS,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self._hub = hub
        self._idle_s = idle_s
        self._max_entries = max_entries
        self._clock = clock
        self._lock = threading.Lock()
        self._play_lock = threading.Lock()  # cancel-then-play as one step (two quick clicks)
        self._entries: dict[str, PreviewEntry] = {}

    def __len__(self) -> int:
        with self._lock:
            return len(self._entries)

    def open(
        self,
        *,
        owner: str,
        key: Hashable,
        initial: ViewState,
        sections: Mapping[int, PreviewSection],
    ) -> PreviewEntry:
        """The owner's preview of `key` (reused if open, then reset to its start) or a new one."""
        self.sweep()
        now = self._clock()
        with self._lock:
            entry = next(
                (e for e in self._entries.values() if e.owner == owner and e.key == key), None
            )
            if entry is None:
                entry = PreviewEntry(new_preview_id(), owner, key, initial, dict(sections))
                self._entries[entry.preview_id] = entry
            entry.initial, entry.sections, entry.last_used = initial, dict(sections), now
            evicted = self._over_limit()
        for preview_id in evicted:
            self._drop(preview_id)
        self._hub.cancel(entry.preview_id)
        self._hub.show(entry.preview_id, initial)
        self._hub.show_ranking(entry.preview_id, [])
        return entry

    def get(self, preview_id: str) -> PreviewEntry | None:
        """The open entry (and it counts as used now), or None if unknown or forgotten."""
        self.sweep()
        with self._lock:
            entry = self._entries.get(preview_id)
            if entry is not None:
                entry.last_used = self._clock()
            return entry

    def play(self, preview_id: str, section: int) -> bool:
        """Play one section (stopping the one playing); False if no such preview or section."""
        entry = self.get(preview_id)
        if entry is None or section not in entry.sections:
            return False
        spec = entry.sections[section]
        with self._play_lock:
            self._hub.cancel(preview_id)
            self._hub.show_ranking(preview_id, [])  # a new section starts a new ranking
            self._hub.play(
                preview_id,
                play_id=0,
                view=spec.view,
                arm_wxyz=spec.arm_wxyz,
                record=False,
                ranking_after=spec.ranking_after,
            )
        return True

    def sweep(self) -> None:
        """Forget the entries idle for longer than `idle_s`."""
        deadline = self._clock() - self._idle_s
        with self._lock:
            stale = [i for i, e in self._entries.items() if e.last_used < deadline]
        for preview_id in stale:
            self._drop(preview_id)

    def _over_limit(self) -> list[str]:
        by_age = sorted(self._entries.values(), key=lambda e: e.last_used)
        excess = len(by_age) - self._max_entries
        return [e.preview_id for e in by_age[: max(excess, 0)]]

    def _drop(self, preview_id: str) -> None:
        with self._lock:
            self._entries.pop(preview_id, None)
        self._hub.cancel(preview_id)
        self._hub.forget(preview_id)
