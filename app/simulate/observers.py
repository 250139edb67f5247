"""How a simulated participant ranks the objects: the observers of `python -m app simulate`.

An observer gets what the participant has seen when a ranking is due (`Seen`) and the
participant's random generator, and returns object ids, rank 1 first, `ranking_size` of them
(the server refuses anything else). `random` guesses. An observer that watches the motion
(`sees_motion=True`) also gets the gripper's path from the start of the trial to the end of the
section just played, and every object's position (`ShownMotion`): the command plans them with
the same study runtime the server plays, after checking that the server's study hash is the
local definition's.

Adding an observer: write its model in the planners library (`planners/observers.py`: no app
imports there), then register it in `OBSERVERS` with a function from `Seen` to the ranking:

    def _goal_inference(seen: Seen, rng: random.Random) -> list[int]:
        motion = seen.watched()
        order = <the model>(motion.path, motion.times, motion.object_positions)  # indices
        return [motion.object_ids[i] for i in order[: seen.ranking_size]]

    OBSERVERS["goal-inference"] = Observer("goal-inference", "...", True, _goal_inference)
"""

from __future__ import annotations

import random
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from app.simulate.walker import random_ranking

if TYPE_CHECKING:  # the runtime imports the planners (kinematics): only observers that watch
    from app.study.runtime import StudyRuntime


@dataclass(frozen=True)
class ShownMotion:
    """What a participant has seen of a trial's motion, in Baxter's base frame (metres).

    Shapes: path (S, 3) gripper positions from the start of the trial to the end of the
    section just played, times (S,) seconds from the start (real time, whatever the server's
    playback speed); object_positions (G, 3) in the order of object_ids.
    """

    path: np.ndarray
    times: np.ndarray
    object_ids: tuple[int, ...]
    object_positions: np.ndarray


@dataclass(frozen=True)
class Seen:
    """What the participant knows when a ranking is due: the state the page reads (the trial's
    objects with ids and labels, the step, `ranking_size`) and, for observers that watch it,
    the motion so far."""

    state: dict[str, Any]
    motion: ShownMotion | None = None

    @property
    def ranking_size(self) -> int:
        return int(self.state["ranking_size"])

    @property
    def section(self) -> int:
        return int(self.state["step"]["section"])

    def watched(self) -> ShownMotion:
        """The motion seen so far (an observer registered with sees_motion=True always has it)."""
        if self.motion is None:
            raise RuntimeError("this observer watches the motion: register it with sees_motion")
        return self.motion


RankFunction = Callable[[Seen, random.Random], list[int]]


@dataclass(frozen=True)
class Observer:
    """A way of ranking, by the name `--observer` takes."""

    name: str
    description: str
    sees_motion: bool
    rank: RankFunction


def _random(seen: Seen, rng: random.Random) -> list[int]:
    return random_ranking(seen.state, rng)


OBSERVERS: dict[str, Observer] = {
    observer.name: observer
    for observer in (
        Observer("random", "guesses: a uniformly random ranking of the objects", False, _random),
        # Observers of planners/observers.py (goal inference, point position) go here.
    )
}


def observer_named(name: str) -> Observer:
    """The registered observer of this name; ValueError naming the ones there are."""
    try:
        return OBSERVERS[name]
    except KeyError:
        known = ", ".join(sorted(OBSERVERS))
        raise ValueError(f"unknown observer {name!r}; the observers are: {known}") from None


def shown_motion(
    runtime: StudyRuntime, *, block: str, target_id: int, planner: str, section: int
) -> ShownMotion:
    """What a trial shows up to the end of `section`, from the study's own motions."""
    trajectory = runtime.motion(block, target_id, planner).trajectory
    _start, stop = trajectory.section_slice(section)
    layout = runtime.layouts[block]
    return ShownMotion(
        path=trajectory.p_base_gripper[: stop + 1],
        times=trajectory.t[: stop + 1],
        object_ids=layout.ids,
        object_positions=layout.positions,
    )
