"""Step sequence: the default study's pages in order, counts, and optional parts."""

from __future__ import annotations

import dataclasses
from collections import Counter

import pytest

from app.study.definition import QuestionDef
from app.study.definition_loader import load_definition
from app.study.flow import Step, build_steps
from app.vocabulary import StepKind

DEFAULT = load_definition()


def test_default_step_sequence() -> None:
    steps = build_steps(DEFAULT)
    expected = [Step("consent"), Step("check"), Step("instructions")]
    for trial in range(31):  # trial 0 is the practice motion
        expected += [
            Step("play", trial, 1),
            Step("rank", trial, 1),
            Step("play", trial, 2),
            Step("rank", trial, 2),
            Step("play", trial, 3),
        ]
    expected += [Step("question", item="more_legible"), Step("demographics"), Step("done")]
    assert steps == tuple(expected)


def test_default_step_counts() -> None:
    counts = Counter(step.kind for step in build_steps(DEFAULT))
    assert counts == {
        "consent": 1,
        "check": 1,
        "instructions": 1,
        "play": 31 * 3,
        "rank": 31 * 2,
        "question": 1,
        "demographics": 1,
        "done": 1,
    }
    assert set(counts) == set(StepKind) - {StepKind.DECLINED}  # declining ends the sequence


def test_without_practice() -> None:
    steps = build_steps(dataclasses.replace(DEFAULT, practice=None))
    plays = [step for step in steps if step.kind == "play"]
    assert len(plays) == 30 * 3
    assert {step.trial for step in plays} == set(range(30))


def test_other_sections_questions_and_no_demographics() -> None:
    definition = dataclasses.replace(
        DEFAULT,
        practice=None,
        n_sections=4,
        rank_after_sections=(2,),
        questions=(QuestionDef("a", "text", "A?"), QuestionDef("b", "number", "B?")),
        demographics=(),
    )
    steps = build_steps(definition)
    assert steps[3:8] == (
        Step("play", 0, 1),
        Step("play", 0, 2),
        Step("rank", 0, 2),
        Step("play", 0, 3),
        Step("play", 0, 4),
    )
    assert steps[-3:] == (Step("question", item="a"), Step("question", item="b"), Step("done"))
    assert len(steps) == 3 + 30 * 5 + 2 + 1


def test_step_kind_is_checked() -> None:
    with pytest.raises(ValueError, match="unknown step kind 'pause'"):
        Step("pause")  # type: ignore[arg-type]


def test_ranks_are_written_as_ordinals() -> None:
    from app.vocabulary import ordinal

    assert [ordinal(r) for r in (1, 2, 3, 4, 10, 11, 12, 13, 21, 22, 101, 111)] == [
        "1st", "2nd", "3rd", "4th", "10th", "11th", "12th", "13th", "21st", "22nd", "101st",
        "111th",
    ]  # fmt: skip
    with pytest.raises(ValueError, match="at least 1"):
        ordinal(0)
