"""Design, assignment and step sequence: pure functions, hand-built cases and every error."""

from __future__ import annotations

import dataclasses

import pytest
from hypothesis import given
from hypothesis import strategies as st

from app.study.assignment import assign_schedule
from app.study.design import FOUNDATION_DESIGN, Setup
from app.study.flow import Step, build_steps

TWO_SETUPS = dataclasses.replace(
    FOUNDATION_DESIGN,
    setups=(Setup("a", "uncluttered_row", (1, 2, 3)), Setup("b", "uncluttered_row", (4, 5))),
    planners=("p", "q"),
    trials_per_participant=10,
)


def test_steps_play_and_rank_in_order() -> None:
    steps = build_steps(n_trials=1, n_sections=3, rank_after=(1, 2))
    assert steps == (
        Step("play", 0, 1),
        Step("rank", 0, 1),
        Step("play", 0, 2),
        Step("rank", 0, 2),
        Step("play", 0, 3),
        Step("done"),
    )
    assert len(build_steps(n_trials=2, n_sections=3, rank_after=(1, 2))) == 11


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [({"n_trials": 0}, "n_trials"), ({"n_sections": 0}, "n_sections")],
)
def test_steps_errors(kwargs: dict, message: str) -> None:
    args = {"n_trials": 1, "n_sections": 3, "rank_after": (1, 2)} | kwargs
    with pytest.raises(ValueError, match=message):
        build_steps(**args)


@given(st.integers(min_value=0, max_value=2**31 - 1))
def test_same_seed_same_schedule_and_no_repeats(seed: int) -> None:
    first = assign_schedule(TWO_SETUPS, seed)
    assert first == assign_schedule(TWO_SETUPS, seed)
    combos = {(t.setup, t.target_id, t.planner) for t in first}
    assert len(combos) == 10  # every combination exactly once
    assert [t.position for t in first] == list(range(10))


def test_schedules_differ_between_seeds() -> None:
    orders = {
        tuple((t.setup, t.target_id, t.planner) for t in assign_schedule(TWO_SETUPS, s))
        for s in range(20)
    }
    assert len(orders) > 10


def test_assignment_errors() -> None:
    with pytest.raises(ValueError, match="seed"):
        assign_schedule(FOUNDATION_DESIGN, -1)
    greedy = dataclasses.replace(FOUNDATION_DESIGN, trials_per_participant=6)
    with pytest.raises(ValueError, match="only 5 distinct"):
        assign_schedule(greedy, 1)


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"setups": ()}, "setup"),
        ({"planners": ()}, "planner"),
        ({"trials_per_participant": 0}, "trials_per_participant"),
        ({"n_sections": 0}, "n_sections"),
        ({"rank_after_sections": (3,)}, "rank_after_sections"),
        ({"ranking_size": 0}, "ranking_size"),
    ],
)
def test_design_errors(change: dict, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        dataclasses.replace(FOUNDATION_DESIGN, **change)


def test_design_hash_is_stable_and_sensitive() -> None:
    assert FOUNDATION_DESIGN.hash == dataclasses.replace(FOUNDATION_DESIGN).hash
    assert FOUNDATION_DESIGN.hash != dataclasses.replace(FOUNDATION_DESIGN, n_sections=4).hash
    assert FOUNDATION_DESIGN.setup("uncluttered").targets == (1, 2, 3, 4, 5)
    with pytest.raises(KeyError):
        FOUNDATION_DESIGN.setup("nope")
