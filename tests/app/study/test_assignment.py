"""Assignment: seeded, complete, grouped by block, counterbalanced; every policy and error."""

from __future__ import annotations

import dataclasses
from collections import Counter
from itertools import permutations

import pytest
from hypothesis import given
from hypothesis import strategies as st

from app.study.assignment import Schedule, TrialSpec, assign_schedule, block_orders
from app.study.definition import BlockDef, StudyDefinition
from app.study.definition_loader import load_definition

DEFAULT = load_definition()
UC = ("uncluttered", "cluttered")
CU = ("cluttered", "uncluttered")
THREE = dataclasses.replace(
    DEFAULT,
    blocks=(
        BlockDef("a", "uncluttered-row", (1, 2)),
        BlockDef("b", "uncluttered-row", (3,)),
        BlockDef("c", "uncluttered-row", (4, 5)),
    ),
    practice=None,
)
seeds = st.integers(min_value=0, max_value=2**31 - 1)
completions = st.dictionaries(st.sampled_from([UC, CU]), st.integers(min_value=0, max_value=50))


def combos(schedule: Schedule) -> list[tuple[str, int, str]]:
    return [(t.block, t.target_id, t.planner) for t in schedule.trials if not t.is_practice]


def within(schedule: Schedule, block: str) -> list[tuple[int, str]]:
    return [
        (t.target_id, t.planner) for t in schedule.trials if t.block == block and not t.is_practice
    ]


@given(seeds, completions)
def test_same_inputs_same_schedule(seed: int, completed: dict) -> None:
    assert assign_schedule(DEFAULT, seed, completed) == assign_schedule(
        DEFAULT, seed, dict(completed)
    )


@given(seeds, completions)
def test_every_combination_once_after_the_practice(seed: int, completed: dict) -> None:
    schedule = assign_schedule(DEFAULT, seed, completed)
    assert len(schedule.trials) == DEFAULT.n_trials == 31
    assert [t.position for t in schedule.trials] == list(range(31))
    assert schedule.trials[0] == TrialSpec(0, "uncluttered", 3, "straight_line", True)
    assert not any(t.is_practice for t in schedule.trials[1:])
    expected = {
        (block.name, target, planner)
        for block in DEFAULT.blocks
        for target in block.targets
        for planner in DEFAULT.planners
    }
    assert sorted(combos(schedule)) == sorted(expected) and len(expected) == 30


@given(seeds, completions)
def test_trials_grouped_by_block_in_block_order(seed: int, completed: dict) -> None:
    schedule = assign_schedule(DEFAULT, seed, completed)
    assert schedule.block_order in (UC, CU)
    blocks = [t.block for t in schedule.trials[1:]]
    sizes = {"uncluttered": 10, "cluttered": 20}
    assert blocks == [name for name in schedule.block_order for _ in range(sizes[name])]


def test_shuffled_within_blocks_differently_per_seed() -> None:
    orders = {tuple(within(assign_schedule(DEFAULT, seed), "cluttered")) for seed in range(20)}
    assert len(orders) == 20
    unshuffled = [(t, p) for t in DEFAULT.block("cluttered").targets for p in DEFAULT.planners]
    assert tuple(unshuffled) not in orders


def test_block_shuffle_does_not_depend_on_the_block_order() -> None:
    first = assign_schedule(DEFAULT, 5, {UC: 0, CU: 9})
    second = assign_schedule(DEFAULT, 5, {UC: 9, CU: 0})
    assert first.block_order == UC and second.block_order == CU
    for block in UC:
        assert within(first, block) == within(second, block)


def test_block_orders_of_two_blocks() -> None:
    assert block_orders(DEFAULT) == (UC, CU)


def test_block_orders_of_three_blocks_form_a_latin_square() -> None:
    orders = block_orders(THREE)
    assert orders == (("a", "b", "c"), ("b", "c", "a"), ("c", "a", "b"))
    for position in range(3):
        assert sorted(order[position] for order in orders) == ["a", "b", "c"]


def test_counterbalancing_picks_the_least_completed_order() -> None:
    for seed in range(30):
        assert assign_schedule(DEFAULT, seed, {UC: 3, CU: 1}).block_order == CU
        assert assign_schedule(DEFAULT, seed, {CU: 2}).block_order == UC  # missing counts 0
        # Orders the design does not cycle through are ignored.
        assert assign_schedule(DEFAULT, seed, {("old",): 0, UC: 1}).block_order == CU


def test_counterbalancing_ties_are_broken_by_the_seed() -> None:
    picked = Counter(
        assign_schedule(DEFAULT, seed, {UC: 4, CU: 4}).block_order for seed in range(40)
    )
    assert set(picked) == {UC, CU}


@pytest.mark.parametrize(("definition", "n"), [(DEFAULT, 100), (THREE, 99)])
def test_counterbalancing_balances_completions(definition: StudyDefinition, n: int) -> None:
    completed: Counter[tuple[str, ...]] = Counter()
    for seed in range(n):  # each participant completes before the next one enrols
        completed[assign_schedule(definition, seed, completed).block_order] += 1
    orders = block_orders(definition)
    assert completed == {order: n // len(orders) for order in orders}


def test_fixed_order_is_the_definitions() -> None:
    fixed = dataclasses.replace(DEFAULT, block_order="fixed")
    for seed in range(20):
        assert assign_schedule(fixed, seed, {UC: 10}).block_order == UC
    three = dataclasses.replace(THREE, block_order="fixed")
    assert assign_schedule(three, 3).block_order == ("a", "b", "c")


def test_random_order_comes_from_the_seed_alone() -> None:
    random = dataclasses.replace(THREE, block_order="random")
    drawn = {assign_schedule(random, seed).block_order for seed in range(200)}
    assert drawn == set(permutations("abc"))  # every order, not only the Latin-square rows
    for seed in range(20):
        assert (
            assign_schedule(random, seed, {("a", "b", "c"): 50}).block_order
            == assign_schedule(random, seed).block_order
        )


def test_without_practice_the_first_trial_is_a_block_trial() -> None:
    schedule = assign_schedule(THREE, 1)
    assert len(schedule.trials) == THREE.n_trials == 10
    assert schedule.trials[0].position == 0 and not any(t.is_practice for t in schedule.trials)


@pytest.mark.parametrize("seed", [-1, True, 1.5])
def test_seed_must_be_a_non_negative_integer(seed: object) -> None:
    with pytest.raises(ValueError, match="seed must be a non-negative integer"):
        assign_schedule(DEFAULT, seed)  # type: ignore[arg-type]


def test_completed_counts_must_be_non_negative() -> None:
    with pytest.raises(ValueError, match="taken counts must be non-negative integers"):
        assign_schedule(DEFAULT, 1, {UC: -1})


def test_unknown_block_order_policy() -> None:
    with pytest.raises(ValueError, match="unknown block_order 'latin'"):
        assign_schedule(dataclasses.replace(DEFAULT, block_order="latin"), 1)
