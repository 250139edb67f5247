"""The participant page's payload: everything it needs to render the current step.

The page polls this several times a second during a motion, so it is the server's hottest
path: everything that depends only on the study (texts, questions, each layout's objects) is
built once per step (`app.study.step_pages`), and a request reads at most two rows, without row
locks (`crud.get_participant_step`, `crud.get_trial_and_play`).
"""

from __future__ import annotations

from collections.abc import Sequence

from sqlalchemy.orm import Session

from app import crud
from app.schemas import ParticipantState, ProgressOut, StepOut, TrialOut
from app.study.flow import Step
from app.study.ownership import played_elsewhere
from app.study.step_pages import StepPages
from app.vocabulary import ParticipantStatus, PlaybackState, StepKind


def participant_state(
    session: Session,
    *,
    steps: Sequence[Step],
    pages: StepPages,
    token: str,
    viewers: int,
    picks: Sequence[tuple[int, int]] = (),
    process: str | None = None,
) -> ParticipantState | None:
    """The payload of the participant with this token, or None if there is none.

    `process` is this server process: a section another one was playing shows as idle here,
    so the page offers Play again and `steps.request_play` takes it over."""
    row = crud.get_participant_step(session, token=token)
    if row is None:
        return None
    step_index, status, participant_id = row
    index = min(step_index, len(steps) - 1)
    step = steps[index]
    declined = status == ParticipantStatus.DECLINED
    trial_info = None
    playback = PlaybackState.IDLE
    if step.trial is not None and step.section is not None:
        trial = crud.get_trial_and_play(
            session, participant_id=participant_id, position=step.trial, section=step.section
        )
        block, is_practice, play_id, started_at, play_process = trial
        trial_info = TrialOut(
            position=step.trial,
            is_practice=is_practice,
            number=step.trial - pages.n_practice + 1,
            objects=list(pages.objects[block]),
        )
        if (
            step.kind == StepKind.PLAY
            and play_id is not None
            and not played_elsewhere(play_process, process)
        ):
            playback = (
                PlaybackState.PLAYING
                if started_at is not None
                else PlaybackState.WAITING_FOR_VIEWER
            )
    total = len(steps) - 1
    return ParticipantState(
        token=token,
        title=pages.title,
        status=status,
        step=StepOut(
            index=step_index,
            kind=StepKind.DECLINED if declined else step.kind,
            trial=step.trial,
            section=step.section,
            item=step.item,
        ),
        progress=ProgressOut(done=min(step_index, total), total=total),
        n_trials=pages.n_trials,
        n_sections=pages.n_sections,
        ranking_size=pages.ranking_size,
        trial=trial_info,
        page=pages.declined if declined else pages.pages[index],
        playback=playback,
        viewers=viewers,
        picks=[list(p) for p in picks] if step.kind == StepKind.RANK else [],
        completed=status == ParticipantStatus.COMPLETED,
    )
