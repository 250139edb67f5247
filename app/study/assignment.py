"""Assignment: the one pure function that turns (definition, seed, completions) into a schedule.

A participant's schedule is the practice trial (if the study has one) followed by the blocks in
the participant's block order; within each block every (target, planner) combination appears
exactly once, in an order shuffled from the participant's seed. The same inputs always give the
same schedule, so a schedule can be re-derived from the stored seed.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType

import numpy as np

from app.study.definition import StudyDefinition
from app.vocabulary import BlockOrderPolicy

NOBODY: Mapping[tuple[str, ...], int] = MappingProxyType({})


@dataclass(frozen=True)
class TrialSpec:
    """One scheduled motion: the block (its layout), the object reached for, the planner."""

    position: int
    block: str
    target_id: int
    planner: str
    is_practice: bool


@dataclass(frozen=True)
class Schedule:
    """A participant's block order and trials (positions 0..n_trials-1, practice first)."""

    block_order: tuple[str, ...]
    trials: tuple[TrialSpec, ...]


def block_orders(definition: StudyDefinition) -> tuple[tuple[str, ...], ...]:
    """The block orders counterbalancing cycles through: the rows of a cyclic Latin square.

    Row i starts with block i and keeps the definition's cyclic order, so every block appears
    once in every position (2 blocks: both orders). Shape: n_blocks orders of n_blocks names.
    """
    names = tuple(block.name for block in definition.blocks)
    return tuple(names[i:] + names[:i] for i in range(len(names)))


def assign_schedule(
    definition: StudyDefinition,
    seed: int,
    taken: Mapping[tuple[str, ...], int] = NOBODY,
) -> Schedule:
    """The participant's schedule from their seed and the slots taken per block order so far.

    ``taken`` counts participants (of the same kind) holding each block order: those who
    completed and those in progress (not stalled; `crud.taken_block_orders`), as psiTurk counts,
    so a launch where many enrol before anyone completes stays balanced. Orders it does not
    name count 0 and orders not in ``block_orders`` are ignored. With "counterbalanced" the
    least-taken order wins, ties broken by the seed.
    """
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
    bad = {order: n for order, n in taken.items() if not isinstance(n, int) or n < 0}
    if bad:
        raise ValueError(f"taken counts must be non-negative integers, got {bad}")
    if definition.block_order not in tuple(BlockOrderPolicy):
        raise ValueError(f"unknown block_order {definition.block_order!r}")

    # Independent streams: the order draw and each block's shuffle (by definition index) do not
    # disturb one another, so e.g. a block's trial order does not depend on the completions.
    order_stream, *block_streams = np.random.SeedSequence(seed).spawn(1 + len(definition.blocks))
    order = _block_order(definition, np.random.default_rng(order_stream), taken)

    trials: list[TrialSpec] = []
    if definition.practice is not None:
        practice = definition.practice
        trials.append(TrialSpec(0, practice.block, practice.target, practice.planner, True))
    streams = {block.name: s for block, s in zip(definition.blocks, block_streams, strict=True)}
    for name in order:
        block = definition.block(name)
        combos = [(target, planner) for target in block.targets for planner in definition.planners]
        for k in np.random.default_rng(streams[name]).permutation(len(combos)):
            target, planner = combos[k]
            trials.append(TrialSpec(len(trials), name, target, planner, False))
    return Schedule(block_order=order, trials=tuple(trials))


def _block_order(
    definition: StudyDefinition,
    rng: np.random.Generator,
    taken: Mapping[tuple[str, ...], int],
) -> tuple[str, ...]:
    names = tuple(block.name for block in definition.blocks)
    if definition.block_order == BlockOrderPolicy.FIXED:
        return names
    if definition.block_order == BlockOrderPolicy.RANDOM:
        return tuple(names[i] for i in rng.permutation(len(names)))
    orders = block_orders(definition)
    counts = [taken.get(order, 0) for order in orders]
    tied = [order for order, n in zip(orders, counts, strict=True) if n == min(counts)]
    return tied[int(rng.integers(len(tied)))]
