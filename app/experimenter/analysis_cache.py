"""The analysis is computed once per state of the data: the Analysis page and its figures
reuse it until a ranking, a participant or an exclusion changes what it would say."""

from __future__ import annotations

import threading
from collections import OrderedDict
from collections.abc import Callable, Hashable
from typing import Any

from sqlalchemy import func, select
from sqlalchemy.orm import Session

from app.models import Participant, Ranking

KEPT = 8  # results remembered (selections x data states)


def data_version(session: Session) -> tuple[Any, ...]:
    """A cheap fingerprint of everything the analysis reads (one query)."""
    parts = (
        select(func.count(Ranking.id)),
        select(func.max(Ranking.id)),
        select(func.count(Participant.id)),
        select(func.max(Participant.id)),
        select(func.count(Participant.excluded_at)),
        select(func.count(Participant.completed_at)),
        select(func.sum(Participant.step_index)),
    )
    return tuple(session.execute(select(*(part.scalar_subquery() for part in parts))).one())


class AnalysisCache:
    """The last few results by key; computing happens outside the lock (one at a time per key
    is not enforced: two requests for a new state may both compute it)."""

    def __init__(self, kept: int = KEPT) -> None:
        if kept < 1:
            raise ValueError("kept must be at least 1")
        self._kept = kept
        self._lock = threading.Lock()
        self._results: OrderedDict[Hashable, Any] = OrderedDict()

    def get(self, key: Hashable, compute: Callable[[], Any]) -> Any:
        """The result for `key`, computed by `compute` if it is not kept."""
        with self._lock:
            if key in self._results:
                self._results.move_to_end(key)
                return self._results[key]
        value = compute()
        with self._lock:
            self._results[key] = value
            while len(self._results) > self._kept:
                self._results.popitem(last=False)
        return value
