"""The participant page's polls are the heartbeat the dashboard shows (online, idle, stalled).

Polls come several times a second; the database hears of them at most every
HEARTBEAT_PERSIST_S per participant (and whenever a step advances), so watching costs the
study almost nothing.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable

HEARTBEAT_PERSIST_S = 30.0
PRUNE_ABOVE = 20_000  # participants remembered before those not seen for a while are dropped


class Heartbeats:
    """Decides, per participant token, when a poll should be written to the database."""

    def __init__(
        self, *, every_s: float = HEARTBEAT_PERSIST_S, clock: Callable[[], float] = time.monotonic
    ) -> None:
        if every_s <= 0:
            raise ValueError("every_s must be positive")
        self.every_s = every_s
        self._clock = clock
        self._lock = threading.Lock()
        self._written: dict[str, float] = {}  # token -> when its heartbeat was last written

    def due(self, token: str) -> bool:
        """True (and noted as written) when this poll should be persisted."""
        now = self._clock()
        with self._lock:
            last = self._written.get(token)
            if last is not None and now - last < self.every_s:
                return False
            self._written[token] = now
            if len(self._written) > PRUNE_ABOVE:
                self._written = {k: v for k, v in self._written.items() if now - v < self.every_s}
            return True

    def forget(self, token: str) -> None:
        """Write the next poll of this participant (their last write failed, say)."""
        with self._lock:
            self._written.pop(token, None)
