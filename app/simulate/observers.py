"""How a simulated participant ranks the objects: the observers of `python -m app simulate`.

The observers are the ones `python -m app power` simulates, by the same names and with the same
parameters (`OBSERVER_PARAMS` of app/experimenter/power/options.py, models and defaults in
`planners.observers`): Dragan et al.'s goal inference and the point-position heuristic, each
in 3-D or through the participant's camera (`block_camera`), and `random` (every ranking a
uniform guess). Where `power` draws whole studies at once, here each participant walking the
HTTP API is one person of the model: their own beta and lapse rate, drawn once from their seed,
and at every ranking a Plackett-Luce draw from their belief after what they have seen
(`ModelParticipant`).

An observer gets what the participant has seen when a ranking is due (`Seen`) and returns
object ids, rank 1 first, `ranking_size` of them (the server refuses anything else). One that
watches the motion (`sees_motion`) also gets the gripper's path from the start of the trial to
the end of the section just played, the objects' positions and the participant's camera
(`ShownMotion`), taken from the same study runtime the server plays (the command checks the
server's study hash first). `random` needs none of that.

Adding an observer: its model goes in the planners library (no app imports there); a model of
`planners.observers` with other parameters is one more entry of `OBSERVER_PARAMS` (power offers
it too); anything else is an `Observer` in `OBSERVERS` whose `participant` makes one person's
ranking function.
"""

from __future__ import annotations

import random
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from app.experimenter.power.options import OBSERVER_PARAMS
from planners import (
    BASE_HEIGHT_IN_WORLD,
    ObserverCamera,
    ObserverParams,
    draw_participants,
    observer_evidence,
    sample_rankings,
)

if TYPE_CHECKING:
    from app.study.definition import StudyDefinition
    from app.study.runtime import StudyRuntime


@dataclass(frozen=True)
class ShownMotion:
    """What a participant has seen of a trial's motion, in Baxter's base frame (metres).

    Shapes: path (S, 3) gripper positions from the start of the trial to the end of the
    section just played, times (S,) seconds from the start (real time, whatever the server's
    playback speed); object_positions (G, 3) in the order of object_ids. `camera`: where the
    participant looks from (the block's camera).
    """

    path: np.ndarray
    times: np.ndarray
    object_ids: tuple[int, ...]
    object_positions: np.ndarray
    camera: ObserverCamera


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
    def object_ids(self) -> list[int]:
        return [int(obj["id"]) for obj in self.state["trial"]["objects"]]

    def watched(self) -> ShownMotion:
        """The motion seen so far (an observer registered with sees_motion always has it)."""
        if self.motion is None:
            raise RuntimeError("this observer watches the motion: register it with sees_motion")
        return self.motion


RankFunction = Callable[[Seen, random.Random], list[int]]


@dataclass(frozen=True)
class Observer:
    """A way of ranking, by the name `--observer` takes. `participant` makes one simulated
    person's ranking function from their random generator (drawing their own parameters)."""

    name: str
    description: str
    sees_motion: bool
    participant: Callable[[random.Random], RankFunction]


def _guess(seen: Seen, rng: random.Random) -> list[int]:
    """A uniformly random ranking of the trial's objects."""
    return rng.sample(seen.object_ids, seen.ranking_size)


class ModelParticipant:
    """One person of a `planners.observers` model: beta and lapse rate drawn once (as `power`
    draws its people), then per ranking a lapse (a uniform guess) or a Plackett-Luce draw from
    beta times the model's evidence at the participant's temperature."""

    def __init__(self, params: ObserverParams, rng: random.Random) -> None:
        self.params = params
        self.generator = np.random.default_rng(rng.getrandbits(64))
        person = draw_participants(1, params, self.generator)
        self.beta = float(person.beta[0])
        self.lapse = float(person.lapse[0])

    def __call__(self, seen: Seen, rng: random.Random) -> list[int]:
        motion = seen.watched()
        if self.generator.random() < self.lapse:
            scores = np.zeros(len(motion.object_ids))  # ranks by the noise alone: uniform
        else:
            scores = self.beta * observer_evidence(
                motion.path,
                motion.object_positions,
                model=self.params.model,
                view=self.params.view,
                camera=motion.camera,
            )
        (order,) = sample_rankings(
            scores[None, :],
            size=seen.ranking_size,
            temperature=self.params.temperature,
            rng=self.generator,
        )
        return [motion.object_ids[int(i)] for i in order]


def model_observer(name: str, params: ObserverParams) -> Observer:
    """An observer of a `planners.observers` model with these parameters."""
    view = "through the participant's camera" if params.view == "camera" else "in 3-D"
    return Observer(
        name,
        f"{params.model} {view} (median beta {params.beta_median:g}, lapses {params.lapse_rate:g})",
        True,
        lambda rng: ModelParticipant(params, rng),
    )


OBSERVERS: dict[str, Observer] = {
    "random": Observer("random", "guesses: a uniformly random ranking", False, lambda _: _guess),
    **{
        name: model_observer(name, params)
        for name, params in OBSERVER_PARAMS.items()
        if name != "random"  # the same uniform guesses, without watching
    },
}


def observer_named(name: str) -> Observer:
    """The registered observer of this name; ValueError naming the ones there are."""
    try:
        return OBSERVERS[name]
    except KeyError:
        known = ", ".join(OBSERVERS)
        raise ValueError(f"unknown observer {name!r}; the observers are: {known}") from None


def block_camera(definition: StudyDefinition, block: str) -> ObserverCamera:
    """The block's camera (world frame in the definition) in the base frame of the motions."""
    camera = definition.camera_of(block)
    lift = np.array([0.0, 0.0, BASE_HEIGHT_IN_WORLD])
    return ObserverCamera(np.array(camera.position) - lift, np.array(camera.look_at) - lift)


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
        camera=block_camera(runtime.definition, block),
    )
