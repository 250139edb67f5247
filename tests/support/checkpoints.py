"""Hold a crowd at known steps, so a test acts on a state of the crowd, never on a time.

A test that kills a server, restarts one process or takes a backup "while participants work"
must not depend on how fast the machine is: with a sleep standing in for "they are mid-study",
a slow machine lets the crowd finish first (or not start). Here every walker stops before its
n-th ranking (n in `at`) until the test releases that checkpoint; the crowd can therefore
never finish before the test's last release, and the test knows, at each checkpoint, exactly
how many rankings every participant has made.
"""

from __future__ import annotations

import asyncio
import threading
import time
from collections.abc import Callable, Sequence
from typing import Any

from app.simulate.walker import RequestRecord, Walker

# The walkers look at their checkpoint this often while held (a state poll, not a deadline).
HOLD_POLL_S = 0.02
# How long the test waits for a state of the crowd before it gives up (a hang, not a race).
STATE_TIMEOUT_S = 300.0


class Checkpoints:
    """Checkpoints shared by the test's thread and the crowd's event loop.

    Checkpoint k holds every walker before its `at[k]`-th ranking (counting from 1).
    """

    def __init__(self, at: Sequence[int], participants: int) -> None:
        if list(at) != sorted(set(at)) or not at or at[0] < 1:
            raise ValueError("checkpoints must be increasing ranking numbers from 1")
        self.at = tuple(at)
        self.participants = participants
        self._condition = threading.Condition()
        self._held = [0] * len(self.at)
        self._released = [False] * len(self.at)
        self._gone = 0  # walkers that ended (finished or failed): held nowhere any more
        self._started = 0  # HTTP requests begun
        self._failed = 0  # HTTP attempts without a response (a killed or stopped server)

    # -- the walkers' side (called from the crowd's event loop) --------------------------------
    async def reached(self, ranking: int) -> None:
        """Hold here if `ranking` is a checkpoint not yet released."""
        if ranking not in self.at:
            return
        k = self.at.index(ranking)
        with self._condition:
            self._held[k] += 1
            self._condition.notify_all()
        while not self._is_released(k):
            await asyncio.sleep(HOLD_POLL_S)

    def _is_released(self, k: int) -> bool:
        with self._condition:
            return self._released[k]

    def count(self, *, started: int = 0, failed: int = 0, gone: int = 0) -> None:
        with self._condition:
            self._started += started
            self._failed += failed
            self._gone += gone
            self._condition.notify_all()

    # -- the test's side -------------------------------------------------------------------------
    def wait_until_held(self, k: int) -> None:
        """Block until every walker is held at checkpoint k (or has ended)."""
        self._wait(lambda: self._held[k] + self._gone >= self.participants, f"checkpoint {k}")

    def release(self, k: int) -> None:
        with self._condition:
            self._released[k] = True

    def release_all(self) -> None:
        """Let everybody go (also when a test fails, so the crowd's thread can end)."""
        with self._condition:
            self._released = [True] * len(self.at)

    def requests_started(self) -> int:
        with self._condition:
            return self._started

    def wait_for_requests(self, more_than: int) -> None:
        """Block until more than `more_than` HTTP requests have begun."""
        self._wait(lambda: self._started > more_than, "a request of the crowd")

    def wait_for_a_failed_request(self) -> None:
        """Block until some walker's request got no response (its server is down)."""
        self._wait(lambda: self._failed > 0, "a request without a response")

    def _wait(self, condition: Callable[[], bool], what: str) -> None:
        deadline = time.monotonic() + STATE_TIMEOUT_S
        with self._condition:
            while not condition():
                left = deadline - time.monotonic()
                if left <= 0:
                    raise AssertionError(f"the crowd never reached {what}")
                self._condition.wait(timeout=left)


def held(base: type[Walker], checkpoints: Checkpoints) -> Callable[..., Walker]:
    """A walker class like `base` whose walkers stop at the checkpoints and report their
    requests to them (for run_crowd's `walker`, or to build walkers by hand)."""

    class HeldWalker(base):  # type: ignore[misc, valid-type]
        rankings_reached = 0

        async def ranking_for(self, state: dict[str, Any]) -> list[int]:
            self.rankings_reached += 1
            await checkpoints.reached(self.rankings_reached)
            return await super().ranking_for(state)

        async def request(self, *args: Any, **kwargs: Any) -> Any:
            checkpoints.count(started=1)
            return await super().request(*args, **kwargs)

        def record(self, attempt: RequestRecord) -> None:
            super().record(attempt)
            if attempt.status == 0:
                checkpoints.count(failed=1)

        async def walk(self) -> Any:
            try:
                return await super().walk()
            finally:
                checkpoints.count(gone=1)

    HeldWalker.__name__ = f"Held{base.__name__}"
    return HeldWalker
