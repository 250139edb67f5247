"""Objects a participant clicked in their 3D view, for their page to pick up by polling.

The viewer reports clicks on viser's threads; the page asks for the clicks it has not seen yet
(each carries a sequence number), so a click is applied once even across reloads.
"""

from __future__ import annotations

import threading
from collections import deque

PICKS_KEPT = 64  # per participant; a page polls several times a second


class PickBoard:
    """Thread-safe recent clicks per participant token: (sequence number, object id)."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._seq = 0
        self._picks: dict[str, deque[tuple[int, int]]] = {}

    def add(self, token: str, object_id: int) -> int:
        """Record a click; returns its sequence number."""
        with self._lock:
            self._seq += 1
            self._picks.setdefault(token, deque(maxlen=PICKS_KEPT)).append((self._seq, object_id))
            return self._seq

    def recent(self, token: str) -> list[tuple[int, int]]:
        """This participant's recent clicks, oldest first."""
        with self._lock:
            return list(self._picks.get(token, ()))
