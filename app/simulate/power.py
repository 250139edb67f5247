"""Power of the study's tests against sample size, from simulated observers, in-process.

``power_curves`` runs ``runs`` simulated studies for each sample size n: n participants, each
watching every (block, target, planner) motion of the study once and ranking after every ranked
section (observers of ``planners.observers``, drawn per person), scored as the export scores
them (``app.experimenter.scores``, with the balanced distance of the rank-1 guess, the paper's
"first rank"), and tested exactly as the analysis tests (its ``normality_tests``,
``clutter_tests`` and ``planner_tests``, on the rows the analysis reads, with the study's block
and planner order: H2 is always the first-listed planner vs the second-listed).
The power of a test is the share of runs with p < ``ALPHA`` (and, beside it, with Holm-corrected
p < ``ALPHA``, Holm over the test's family as the analysis corrects it). The mixed models are left
out: a fit takes seconds, hundreds of runs would take hours.

Rankings for all runs of one n are drawn in one vectorised call (the study as arrays:
``app.simulate.power_study``) and tested in batches (``app.simulate.batched_tests``); the result
(``app.experimenter.power.result``) is what the Pilot page stores and draws.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence

import numpy as np

from app.experimenter import analysis
from app.experimenter.power.options import (
    DEFAULT_NS,
    DEFAULT_OBSERVER,
    DEFAULT_RUNS,
    MAX_N,
    MAX_RUNS,
    OBSERVERS,
)
from app.experimenter.power.result import ALPHA, PowerResult, TestKey
from app.simulate.batched_tests import batch_tests, cells_of
from app.simulate.power_study import analysed_motions, first_rank_distances, score_rankings
from app.study.runtime import StudyRuntime
from planners import ObserverParams
from planners.observers import simulate_rankings

# Simulated people of one batch (runs x n) held at once: (P, motions, sections, ranks) ints.
MAX_PEOPLE_PER_BATCH = 20_000


def _key(test: analysis.TestResult) -> TestKey:
    return TestKey(test.hypothesis, test.block, test.planner, test.section, test.test)


def _check_ns(ns: Sequence[int]) -> tuple[int, ...]:
    values = tuple(ns)
    if not values:
        raise ValueError("give at least one sample size n")
    for n in values:
        if isinstance(n, bool) or not isinstance(n, int | np.integer):
            raise ValueError(f"every sample size must be an integer, got {n!r}")
        if not 2 <= n <= MAX_N:
            raise ValueError(f"every sample size must lie in 2..{MAX_N}, got {n}")
    if len(set(values)) != len(values):
        raise ValueError(f"sample sizes must differ, got {list(values)}")
    return tuple(sorted(int(n) for n in values))


def power_curves(
    runtime: StudyRuntime,
    *,
    ns: Sequence[int] = DEFAULT_NS,
    runs: int = DEFAULT_RUNS,
    seed: int = 0,
    observer: str = DEFAULT_OBSERVER,
    params: ObserverParams | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> PowerResult:
    """Share of ``runs`` simulated studies in which each test finds p < ALPHA, per n in ``ns``.

    ``observer`` names one of ``OBSERVERS`` (``params``, if given, replaces its parameters);
    ``progress(done, total)`` is called after every run.
    """
    if observer not in OBSERVERS:
        raise ValueError(
            f"unknown observer {observer!r}; the observers are: {', '.join(OBSERVERS)}"
        )
    ns = _check_ns(ns)
    if isinstance(runs, bool) or not isinstance(runs, int | np.integer):
        raise ValueError(f"runs must be an integer, got {runs!r}")
    if not 1 <= runs <= MAX_RUNS:
        raise ValueError(f"runs must lie in 1..{MAX_RUNS}, got {runs}")
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise ValueError(f"seed must be an integer >= 0, got {seed!r}")
    params = params if params is not None else OBSERVERS[observer]
    if not isinstance(params, ObserverParams):
        raise ValueError(f"params must be ObserverParams, got {type(params).__name__}")
    motions = analysed_motions(runtime, view=params.view)
    size = runtime.definition.ranking_size
    rng = np.random.default_rng(seed)
    started = time.perf_counter()
    cells = cells_of(motions)
    order: dict[TestKey, int] = {}
    # (test, n) -> [runs with p < ALPHA, runs with Holm p < ALPHA, runs with a Holm p]
    hits: dict[tuple[TestKey, int], list[int]] = {}
    effects: dict[tuple[TestKey, int], list[float]] = {}
    done, total = 0, runs * len(ns)
    for column, n in enumerate(ns):
        per_batch = max(1, MAX_PEOPLE_PER_BATCH // n)
        for first in range(0, runs, per_batch):
            batch = min(per_batch, runs - first)
            rankings = simulate_rankings(motions.seen, params, batch * n, rng, size=size)
            scores, correct = score_rankings(rankings, motions)
            first_ranks = first_rank_distances(rankings, motions)
            shape = (batch, n, *scores.shape[1:])
            tested = batch_tests(scores.reshape(shape), correct.reshape(shape), motions, cells,
                                 first=first_ranks.reshape(shape))  # fmt: skip
            for run_tests in tested:
                for test in run_tests:
                    key = _key(test)
                    order.setdefault(key, len(order))
                    if not math.isnan(test.p_value):
                        counts = hits.setdefault((key, column), [0, 0, 0])
                        counts[0] += test.p_value < ALPHA
                        if not math.isnan(test.p_holm):
                            counts[1] += test.p_holm < ALPHA
                            counts[2] += 1
                        if not math.isnan(test.effect_size):
                            effects.setdefault((key, column), []).append(test.effect_size)
                done += 1
                if progress is not None:
                    progress(done, total)
    tests = tuple(sorted(order, key=order.__getitem__))
    power = np.full((len(tests), len(ns)), math.nan)
    power_holm = np.full_like(power, math.nan)
    effect = np.full_like(power, math.nan)
    for (key, column), values in effects.items():
        effect[order[key], column] = float(np.mean(values))
    for (key, column), (significant, holm_significant, corrected) in hits.items():
        power[order[key], column] = significant / runs  # a run without a p counts as no
        if corrected:
            power_holm[order[key], column] = holm_significant / runs
    return PowerResult(
        ns=ns,
        runs=int(runs),
        seed=int(seed),
        observer=observer,
        params={
            "model": params.model,
            "view": params.view,
            "beta_median": params.beta_median,
            "beta_spread": params.beta_spread,
            "lapse_rate": params.lapse_rate,
            "temperature": params.temperature,
        },
        study_hash=runtime.definition.hash,
        tests=tests,
        power=power,
        power_holm=power_holm,
        effect=effect,
        seconds=time.perf_counter() - started,
        simulated=runs * sum(ns),
        extra={"study_name": runtime.definition.name, "study_file": runtime.definition.source},
    )
