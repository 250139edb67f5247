"""What the dashboard's 3D preview and replay show, built from the study runtime and stored rows.

A preview is one motion of the study (block, target, planner): its table, its sections, the
gripper's path in the world frame, the layout's clutteredness and the planners' legibility
scores. A replay is what one participant saw on one trial: the same motion and section cuts,
the camera they had during each section (from their logged camera moves) and their ranking
after each section. Nothing here writes; the database is only read, in `load_replay`.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from datetime import datetime

import numpy as np
from sqlalchemy import select
from sqlalchemy.orm import Session

from app.experimenter.exposure import MotionCut, motion_cuts
from app.experimenter.pseudonym import pseudonym_of
from app.models import Event, Participant, Ranking, SectionPlay, Trial
from app.study.runtime import PlayableMotion, StudyRuntime
from app.viewer.camera import Camera, Vec3
from app.viewer.hub import ViewState
from app.viewer.previews import PreviewSection
from app.vocabulary import EventKind, ordinal
from planners import (
    BASE_HEIGHT_IN_WORLD,
    CLUTTER_VARIANTS,
    Layout,
    clutteredness,
    goal_probabilities,
    legibility,
    observer_rankings,
)
from planners.legibility import DEFAULT_BETA
from planners.motions import PF_XI_VARIANT

# The clutteredness the study's planners use (the potential field is scaled by it).
STUDY_XI_VARIANT = PF_XI_VARIANT
XI_VARIANT_WORDS = {
    "paper": "the published formula, in m² on positions in metres (scales the potential field)",
    "textbook": "the differential-entropy form (the paper's Eq. 1-4 as printed), no unit",
    "spread": "mean squared pairwise distance over the squared diameter, no unit",
    "scale_free": "the published formula on positions over their RMS spread, no unit",
}


class PreviewNotFound(LookupError):
    """No such motion, participant or trial (the message says which)."""


# -- preview -------------------------------------------------------------------------------


@dataclass(frozen=True)
class MotionChoice:
    """A motion the study can show, as the preview form offers it."""

    block: str
    target_id: int
    target_label: str
    target_name: str
    planner: str

    @property
    def words(self) -> str:
        name = f" ({self.target_name})" if self.target_name != self.target_label else ""
        return f"{self.block} · object {self.target_label}{name} · {self.planner}"


@dataclass(frozen=True)
class SectionInfo:
    """One section of a motion: its samples and what the planners' observers make of it."""

    number: int  # 1..n_sections
    start_index: int  # sample range, both ends included
    stop_index: int
    start_s: float
    end_s: float
    target_probability: float  # Dragan et al.'s P(target | path up to the section's end)
    observer_ranking: tuple[int, ...]  # object ids by the point-position observer at its end

    @property
    def duration_s(self) -> float:
        return self.end_s - self.start_s


@dataclass(frozen=True)
class GoalScore:
    """How legible the motion is toward one object (Dragan et al. 2013, in [0, 1])."""

    object_id: int
    label: str
    name: str
    legibility: float
    is_target: bool


@dataclass(frozen=True)
class MotionPreview:
    """Everything the preview page shows of one motion."""

    block: str
    target_id: int
    planner: str
    layout: Layout
    motion: PlayableMotion
    sections: tuple[SectionInfo, ...]
    path_world: np.ndarray  # Shape: (T, 3), the gripper, world frame
    xi: float  # clutteredness of the layout, variant `xi_variant`
    xi_variant: str
    xi_variants: tuple[tuple[str, float | None], ...]  # every variant (None: undefined here)
    legibility: float  # toward the target, against every other object on the table
    goal_scores: tuple[GoalScore, ...]  # layout order
    beta: float
    camera: Camera  # the block's camera, where the view opens
    cuts: tuple[MotionCut, ...] = ()  # where it pauses (exposure), gripper to target there

    @property
    def target_label(self) -> str:
        return self.layout.by_id(self.target_id).label

    @property
    def duration_s(self) -> float:
        return self.motion.trajectory.duration


def labels_of(layout: Layout, object_ids: Iterable[int]) -> tuple[str, ...]:
    """Object ids -> their labels (an id not on the table is shown as "?<id>")."""
    by_id = {obj.id: obj.label for obj in layout.objects}
    return tuple(by_id.get(int(i), f"?{int(i)}") for i in object_ids)


def motion_choices(runtime: StudyRuntime) -> tuple[MotionChoice, ...]:
    """Every motion the runtime holds (study trials and the practice), in a stable order."""
    choices = []
    for block, target_id, planner in runtime.motions:
        target = runtime.layouts[block].by_id(target_id)
        choices.append(MotionChoice(block, target_id, target.label, target.name, planner))
    return tuple(sorted(choices, key=lambda c: (c.block, c.target_id, c.planner)))


def world_path(motion: PlayableMotion) -> np.ndarray:
    """The gripper's path in the world frame (the base frame lifted). Shape: (T, 3)."""
    path = np.array(motion.trajectory.p_base_gripper, dtype=float)
    path[:, 2] += BASE_HEIGHT_IN_WORLD
    return path


def xi_of(layout: Layout) -> tuple[tuple[str, float | None], ...]:
    """The layout's clutteredness in every variant (None where a variant is undefined)."""
    values: list[tuple[str, float | None]] = []
    for variant in CLUTTER_VARIANTS:
        try:
            values.append((variant, float(clutteredness(layout.positions, variant=variant))))
        except ValueError:
            values.append((variant, None))
    return tuple(values)


def sections_of(motion: PlayableMotion, layout: Layout, target_id: int) -> tuple[SectionInfo, ...]:
    """The motion's sections with the observers' view at each section's end."""
    trajectory = motion.trajectory
    points = trajectory.p_base_gripper
    goals = layout.positions
    ids = layout.ids
    goal = ids.index(target_id)
    beliefs = goal_probabilities(points, goals, points[0], beta=DEFAULT_BETA)[:, goal]
    ends = [trajectory.section_slice(k)[1] for k in range(1, trajectory.n_sections + 1)]
    fractions = [end / (trajectory.n_samples - 1) for end in ends]
    rankings = observer_rankings(points, goals, fractions, by="index")
    sections = []
    for k, ranking in zip(range(1, trajectory.n_sections + 1), rankings, strict=True):
        start, stop = trajectory.section_slice(k)
        sections.append(
            SectionInfo(
                number=k,
                start_index=start,
                stop_index=stop,
                start_s=float(trajectory.t[start]),
                end_s=float(trajectory.t[stop]),
                target_probability=float(beliefs[stop]),
                observer_ranking=tuple(ids[int(i)] for i in ranking),
            )
        )
    return tuple(sections)


def goal_scores(motion: PlayableMotion, layout: Layout, target_id: int) -> tuple[GoalScore, ...]:
    """Legibility of the motion toward each object on the table, timed as it plays."""
    trajectory = motion.trajectory
    return tuple(
        GoalScore(
            object_id=obj.id,
            label=obj.label,
            name=obj.name,
            legibility=legibility(
                trajectory.p_base_gripper, layout.positions, index, times=trajectory.t
            ),
            is_target=obj.id == target_id,
        )
        for index, obj in enumerate(layout.objects)
    )


def build_preview(runtime: StudyRuntime, block: str, target_id: int, planner: str) -> MotionPreview:
    """The preview of one motion of the study; PreviewNotFound if the study has no such motion."""
    try:
        motion = runtime.motion(block, target_id, planner)
    except KeyError:
        raise PreviewNotFound(  # (the request's values are not repeated back)
            "the study has no such motion: choose a block, a target of its layout and a "
            "planner of the study from the lists"
        ) from None
    layout = runtime.layouts[block]
    xis = xi_of(layout)
    scores = goal_scores(motion, layout, target_id)
    study_xi = dict(xis)[STUDY_XI_VARIANT]
    assert study_xi is not None, "the published variant is defined for every layout"
    return MotionPreview(
        block=block,
        target_id=target_id,
        planner=planner,
        layout=layout,
        motion=motion,
        sections=sections_of(motion, layout, target_id),
        path_world=world_path(motion),
        xi=study_xi,
        xi_variant=STUDY_XI_VARIANT,
        xi_variants=xis,
        legibility=next(s.legibility for s in scores if s.is_target),
        goal_scores=scores,
        beta=DEFAULT_BETA,
        camera=runtime.definition.camera_of(block),
        cuts=motion_cuts(
            motion.trajectory,
            layout.by_id(target_id).position,
            runtime.definition.rank_after_sections,
        ),
    )


# -- replay --------------------------------------------------------------------------------


@dataclass(frozen=True)
class CameraPose:
    """A logged camera and when it was logged."""

    at: datetime
    camera: Camera


@dataclass(frozen=True)
class ReplayCamera:
    """The camera a section is replayed with; `source` "logged" or "study" (the fallback)."""

    camera: Camera
    source: str
    logged_at: datetime | None = None


@dataclass(frozen=True)
class PlayTimes:
    """When a section was requested, started and ended (None: not yet)."""

    requested_at: datetime
    started_at: datetime | None
    ended_at: datetime | None

    @property
    def seen_until(self) -> datetime:
        """The last moment of the section the participant watched."""
        return self.ended_at or self.started_at or self.requested_at


@dataclass(frozen=True)
class ReplaySection:
    """One section as the participant saw it, and how they ranked after it."""

    number: int
    play: PlayTimes | None  # None: never played
    camera: ReplayCamera
    ranking: tuple[int, ...] | None  # object ids, rank 1 first; None: no ranking stored
    ranking_labels: tuple[str, ...]

    @property
    def ranking_words(self) -> str:
        if self.ranking is None:
            return "no ranking"
        return ", ".join(
            f"{ordinal(rank)} {label}" for rank, label in enumerate(self.ranking_labels, 1)
        )


@dataclass(frozen=True)
class Replay:
    """A participant's trial, section by section."""

    token: str
    position: int
    is_practice: bool
    preview: MotionPreview
    sections: tuple[ReplaySection, ...]
    pseudonym: str = ""  # the id the exports know the participant by, e.g. "P00021"


def camera_during(
    poses: Sequence[CameraPose], play: PlayTimes | None, fallback: ReplayCamera
) -> ReplayCamera:
    """The camera the participant had as the section played: the newest pose logged up to the
    section's end (a move during it counts, one after it does not); the fallback if none was
    logged by then or the section never played. `poses` in any order."""
    if play is None:
        return fallback
    until = play.seen_until
    seen = [pose for pose in poses if pose.at <= until]
    if not seen:
        return fallback
    last = max(seen, key=lambda pose: pose.at)
    return ReplayCamera(last.camera, source="logged", logged_at=last.at)


def replay_sections(
    layout: Layout,
    n_sections: int,
    *,
    plays: dict[int, PlayTimes],
    rankings: dict[int, Sequence[int]],
    poses: Sequence[CameraPose],
    fallback: ReplayCamera,
) -> tuple[ReplaySection, ...]:
    """Each section's play, camera and ranking (rankings by section, object ids rank 1 first)."""
    sections = []
    for k in range(1, n_sections + 1):
        play = plays.get(k)
        ranking = rankings.get(k)
        ids = None if ranking is None else tuple(int(i) for i in ranking)
        sections.append(
            ReplaySection(
                number=k,
                play=play,
                camera=camera_during(poses, play, fallback),
                ranking=ids,
                ranking_labels=labels_of(layout, ids or ()),
            )
        )
    return tuple(sections)


def study_camera(runtime: StudyRuntime, block: str) -> ReplayCamera:
    """The study's viewpoint for this block, where participants' views of its table start."""
    return ReplayCamera(runtime.definition.camera_of(block), source="study")


def _vec3(value: object) -> Vec3 | None:
    if not isinstance(value, list | tuple) or len(value) != 3:
        return None
    try:
        x, y, z = (float(v) for v in value)
    except (TypeError, ValueError):
        return None
    return (x, y, z)


def camera_poses(events: Iterable[tuple[datetime, dict]]) -> list[CameraPose]:
    """(logged at, detail) of camera_changed events -> poses (malformed details skipped)."""
    poses = []
    for at, detail in events:
        position = _vec3(detail.get("position")) if isinstance(detail, dict) else None
        look_at = _vec3(detail.get("look_at")) if isinstance(detail, dict) else None
        if position is not None and look_at is not None:
            poses.append(CameraPose(at, Camera(position, look_at)))
    return poses


def load_replay(session: Session, runtime: StudyRuntime, token: str, position: int) -> Replay:
    """What participant `token` saw on trial `position` (reads only); PreviewNotFound if the
    participant or trial does not exist."""
    participant_key = session.scalar(select(Participant.id).where(Participant.token == token))
    if participant_key is None:
        raise PreviewNotFound("unknown participant token")
    trial = session.execute(
        select(Trial.id, Trial.block, Trial.target_id, Trial.planner, Trial.is_practice).where(
            Trial.participant_id == participant_key, Trial.position == position
        )
    ).one_or_none()
    if trial is None:
        raise PreviewNotFound(f"the participant has no trial {position}")
    preview = build_preview(runtime, trial.block, trial.target_id, trial.planner)
    plays: dict[int, PlayTimes] = {}
    for row in session.execute(
        select(
            SectionPlay.section,
            SectionPlay.requested_at,
            SectionPlay.started_at,
            SectionPlay.ended_at,
        )
        .where(SectionPlay.trial_id == trial.id)
        .order_by(SectionPlay.requested_at, SectionPlay.id)
    ):
        plays[row.section] = PlayTimes(row.requested_at, row.started_at, row.ended_at)
    rankings: dict[int, Sequence[int]] = {}
    for ranked in session.execute(
        select(Ranking.section, Ranking.ranking)
        .where(Ranking.trial_id == trial.id)
        .order_by(Ranking.submitted_at, Ranking.id)
    ):
        rankings[ranked.section] = ranked.ranking  # the newest one of a section wins
    events = session.execute(
        select(Event.at, Event.detail)
        .where(Event.participant_id == participant_key, Event.kind == EventKind.CAMERA_CHANGED)
        .order_by(Event.at, Event.id)
    )
    poses = camera_poses((row.at, row.detail) for row in events)
    return Replay(
        token=token,
        position=position,
        is_practice=bool(trial.is_practice),
        preview=preview,
        sections=replay_sections(
            preview.layout,
            preview.motion.trajectory.n_sections,
            plays=plays,
            rankings=rankings,
            poses=poses,
            fallback=study_camera(runtime, trial.block),
        ),
        pseudonym=pseudonym_of(participant_key),
    )


# -- what the hub plays ----------------------------------------------------------------------


def preview_playback(preview: MotionPreview) -> tuple[ViewState, dict[int, PreviewSection]]:
    """The preview's view at rest (the path drawn, arm at home) and its playable sections."""
    motion, layout, path = preview.motion, preview.layout, preview.path_world
    sections = {
        s.number: PreviewSection(
            number=s.number,
            arm_wxyz=motion.section_samples(s.number),
            view=ViewState(layout, motion.rest_before(s.number), path=path),
        )
        for s in preview.sections
    }
    # Only the first view sets the camera: an experimenter who orbits keeps their view.
    return ViewState(layout, motion.rest_before(1), path=path, camera=preview.camera), sections


def replay_playback(replay: Replay) -> tuple[ViewState, dict[int, PreviewSection]]:
    """The replay's view at rest (the camera of section 1, no path: the participant saw none)
    and its sections, each from the participant's camera, their ranking badged at its end."""
    motion, layout = replay.preview.motion, replay.preview.layout
    sections = {
        s.number: PreviewSection(
            number=s.number,
            arm_wxyz=motion.section_samples(s.number),
            view=ViewState(layout, motion.rest_before(s.number), camera=s.camera.camera),
            ranking_after=s.ranking,
        )
        for s in replay.sections
    }
    return sections[1].view, sections
