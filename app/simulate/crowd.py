"""Many scripted participants at once against a running server, and what they measured."""

from __future__ import annotations

import asyncio
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import aiohttp
import numpy as np

from app.simulate.walker import PAGE_POLL_S, ParticipantRun, RankPolicy, Walker, random_ranking

SUBMISSIONS = frozenset({"ranking", "answer"})
# A request without an answer for this long counts as failed (and is retried).
HTTP_TIMEOUT_S = 30.0


@dataclass(frozen=True)
class CrowdReport:
    """Figures of one crowd run."""

    participants: int
    finished: int
    seconds: float
    requests: int
    status_5xx: int
    no_response: int
    submit_p50_ms: float
    submit_p99_ms: float
    state_p50_ms: float
    state_p99_ms: float
    errors: tuple[str, ...]

    @property
    def requests_per_s(self) -> float:
        return self.requests / self.seconds if self.seconds > 0 else 0.0

    def line(self) -> str:
        return (
            f"{self.participants} participants: {self.finished} finished in {self.seconds:.1f} s, "
            f"{self.requests} requests ({self.requests_per_s:.0f}/s), {self.status_5xx} 5xx, "
            f"{self.no_response} without response; submissions p50 {self.submit_p50_ms:.0f} ms, "
            f"p99 {self.submit_p99_ms:.0f} ms; state p50 {self.state_p50_ms:.0f} ms, "
            f"p99 {self.state_p99_ms:.0f} ms"
        )


def _percentile_ms(values: list[float], q: float) -> float:
    return float(np.percentile(values, q) * 1000) if values else 0.0


def summarise(runs: list[ParticipantRun], seconds: float) -> CrowdReport:
    """Counts and latency percentiles over every request of every participant."""
    records = [r for run in runs for r in run.requests]
    submits = [r.seconds for r in records if r.kind in SUBMISSIONS and r.status]
    states = [r.seconds for r in records if r.kind == "state" and r.status]
    return CrowdReport(
        participants=len(runs),
        finished=sum(1 for run in runs if run.finished),
        seconds=seconds,
        requests=len(records),
        status_5xx=sum(1 for r in records if r.status >= 500),
        no_response=sum(1 for r in records if r.status == 0),
        submit_p50_ms=_percentile_ms(submits, 50),
        submit_p99_ms=_percentile_ms(submits, 99),
        state_p50_ms=_percentile_ms(states, 50),
        state_p99_ms=_percentile_ms(states, 99),
        errors=tuple(run.error for run in runs if run.error),
    )


async def run_crowd(
    base_url: str,
    n: int,
    *,
    url_params: Callable[[int], dict[str, str]] | None = None,
    rank: RankPolicy = random_ranking,
    seed: int = 0,
    poll_s: float = PAGE_POLL_S,
    think_s: float = 0.0,
    ramp_s: float = 0.0,
    deadline_s: float = 600.0,
    concurrency: int | None = None,
    walker: Callable[..., Walker] = Walker,
) -> tuple[list[ParticipantRun], CrowdReport]:
    """Walk `n` participants through the study, at once or at most `concurrency` at a time
    (starts spread over `ramp_s`). `walker` makes each one (a Walker subclass, say) from the
    http session and Walker's keyword arguments; each walker's deadline starts with its walk."""
    at_once = min(n, concurrency or n)
    connector = aiohttp.TCPConnector(limit=at_once + 10)
    timeout = aiohttp.ClientTimeout(total=HTTP_TIMEOUT_S)
    slots = asyncio.Semaphore(at_once)
    async with aiohttp.ClientSession(base_url, connector=connector, timeout=timeout) as http:

        async def one(index: int) -> ParticipantRun:
            if ramp_s > 0:
                await asyncio.sleep(ramp_s * index / max(n, 1))
            async with slots:
                participant = walker(
                    http,
                    url_params=url_params(index) if url_params else None,
                    rank=rank,
                    seed=seed * 1_000_003 + index,
                    poll_s=poll_s,
                    think_s=think_s,
                    deadline_s=deadline_s,
                )
                return await participant.walk()

        started = time.perf_counter()
        runs = list(await asyncio.gather(*(one(i) for i in range(n))))
        seconds = time.perf_counter() - started
    return runs, summarise(runs, seconds)


def crowd(base_url: str, n: int, **options: Any) -> tuple[list[ParticipantRun], CrowdReport]:
    """`run_crowd` from synchronous code."""
    return asyncio.run(run_crowd(base_url, n, **options))
