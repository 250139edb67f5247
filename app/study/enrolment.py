"""Enrolment: a new participant gets a token, a seed and their whole schedule at once."""

from __future__ import annotations

import hashlib
import hmac
import secrets
from collections.abc import Mapping
from datetime import UTC, datetime

from sqlalchemy import Row
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session

from app import crud
from app.study.assignment import assign_schedule
from app.study.errors import AlreadyStarted, EnrolmentRefused, NotEnrolling, ResumeLinkInvalid
from app.study.runtime import StudyRuntime
from app.vocabulary import EventKind, ParticipantKind, StudyState

TOKEN_BYTES = 24  # 192 bits: unguessable participant links
# Resuming by a link's external id: the enrolling browser keeps a secret (a cookie, or an API
# client's `resume_key`); the database keeps its hash. Only that secret resumes.
RESUME_COOKIE = "study_resume"
RESUME_COOKIE_MAX_AGE_S = 90 * 24 * 3600
RESUME_SECRET_BYTES = 24
RESUME_LINK_HOURS = 24  # a resume link the experimenter hands out works this long, once
ALREADY_STARTED = (
    "this id has already started the study in another browser; please continue in the "
    "browser where you began, or contact the researcher for a link to continue here"
)
SEED_MAX = 2**31 - 1
# Link parameters that identify a person across visits (first one present wins).
EXTERNAL_ID_PARAMS = ("PROLIFIC_PID", "participant_label")
PILOT_PARAM = "pilot"
SIMULATED_PARAM = "simulated"  # the link of `python -m app simulate`'s participants
TEST_LINK_PARAMS = {ParticipantKind.PILOT: PILOT_PARAM, ParticipantKind.SIMULATED: SIMULATED_PARAM}
LINK_KEY_BYTES = 32
LINK_SIGNATURE_CHARS = 32


def new_token() -> str:
    """An unguessable URL-safe participant token."""
    return secrets.token_urlsafe(TOKEN_BYTES)


def new_resume_secret() -> str:
    """A browser's secret for resuming (kept in its cookie)."""
    return secrets.token_urlsafe(RESUME_SECRET_BYTES)


def resume_hash(secret: str) -> str:
    """What the database keeps of a resume secret or a resume link's code."""
    return hashlib.sha256(secret.encode("utf-8")).hexdigest()


def may_resume(participant: Row, secret: str | None) -> bool:
    """Whether this resume secret is the one the participant enrolled (or moved) with."""
    stored = participant.resume_hash
    return bool(stored and secret) and secrets.compare_digest(stored, resume_hash(secret or ""))


def external_id_of(url_params: Mapping[str, str], required: str | None = None) -> str | None:
    """The recruitment platform's id of the person, if the link carries one.

    With `required` (STUDY_REQUIRE_EXTERNAL_ID) only that parameter counts. Ids are kept and
    compared exactly as the link gives them ("bob" and " bob" are two people); a blank value is
    no id.
    """
    for name in (required,) if required else EXTERNAL_ID_PARAMS:
        value = url_params.get(name, "")
        if value.strip():
            return f"{name}:{value}"
    return None


def new_link_key() -> str:
    """A key to sign pilot and simulated links with (hex)."""
    return secrets.token_hex(LINK_KEY_BYTES)


def link_signature(link_key: str, kind: str) -> str:
    """The value of a signed `pilot=` or `simulated=` link parameter (made on the dashboard and
    by `python -m app simulate`): nobody without the key can make one."""
    digest = hmac.new(bytes.fromhex(link_key), f"test-link:{kind}".encode(), hashlib.sha256)
    return digest.hexdigest()[:LINK_SIGNATURE_CHARS]


def signed_link_params(link_key: str, kind: str) -> dict[str, str]:
    """The link parameters that enrol a participant of this kind (pilot or simulated)."""
    if kind not in TEST_LINK_PARAMS:
        raise ValueError("test links are for pilot and simulated participants")
    return {TEST_LINK_PARAMS[ParticipantKind(kind)]: link_signature(link_key, kind)}


def kind_of(url_params: Mapping[str, str], link_key: str | None) -> ParticipantKind:
    """ "simulated" or "pilot" for a link signed with the study's key (`signed_link_params`),
    else "live": an unsigned `pilot=1` is a live participant like any other, subject to the
    study's state and quota."""
    if link_key:
        for kind in (ParticipantKind.SIMULATED, ParticipantKind.PILOT):
            given = url_params.get(TEST_LINK_PARAMS[kind], "")
            if secrets.compare_digest(given.encode(), link_signature(link_key, kind).encode()):
                return kind
    return ParticipantKind.LIVE


def check_enrolling(session: Session, *, seen_after: datetime | None) -> None:
    """NotEnrolling unless the study is open and below its live quota."""
    control = crud.get_study_control(session)
    if control is None:
        return
    if control.state == StudyState.PAUSED:
        raise NotEnrolling(
            "the study is paused at the moment and takes no new participants; please try "
            "again later",
            title="The study is paused",
        )
    if control.state == StudyState.CLOSED:
        raise NotEnrolling(
            "the study has closed and takes no new participants; thank you for your interest",
            title="The study has closed",
        )
    if control.quota is not None:
        seen_after = seen_after or datetime.min.replace(tzinfo=UTC)
        taken = crud.count_toward_quota(session, kind=ParticipantKind.LIVE, seen_after=seen_after)
        if taken >= control.quota:
            raise NotEnrolling(
                "the study has all the participants it needs right now; thank you for your "
                "interest",
                title="The study is full",
            )


def enrol(
    session: Session,
    *,
    runtime: StudyRuntime,
    url_params: dict[str, str],
    user_agent: str | None,
    resume_secret: str | None,
    link_key: str | None,
    kind: str | None = None,
    require_param: str | None = None,
    seen_after: datetime | None = None,
) -> tuple[str, bool]:
    """Create a participant with a fresh seed and their complete schedule; (token, created).

    A link whose external id (PROLIFIC_PID, participant_label) already enrolled resumes that
    participant instead, but only for the browser that enrolled them (the same
    `resume_secret`); anyone else with the id is refused (AlreadyStarted) and learns nothing of
    them. With `require_param`, a link without that parameter is refused. New live participants
    are refused while the study is paused or closed or its quota is reached; pilots and
    simulated participants are not, so a study can be piloted before it opens. Participants in
    progress count (for the quota and for the block order's balance) when seen after
    `seen_after`.
    """
    external_id = external_id_of(url_params, require_param)
    if require_param and external_id is None:
        raise EnrolmentRefused(
            f"this study link is incomplete (it has no {require_param}); please open the study "
            "from the recruitment platform's page"
        )
    if external_id is not None:
        existing = crud.get_participant_row_by_external_id(session, external_id=external_id)
        if existing is not None:
            return _resume(session, existing, resume_secret)
    kind = kind or kind_of(url_params, link_key)
    crud.lock_enrolment(session)  # the quota and the slots below are read and taken at once
    if kind == ParticipantKind.LIVE:
        check_enrolling(session, seen_after=seen_after)
    seed = secrets.randbelow(SEED_MAX)
    since = seen_after or datetime.min.replace(tzinfo=UTC)
    taken = crud.taken_block_orders(session, kind=kind, seen_after=since)
    schedule = assign_schedule(runtime.definition, seed, taken)
    token = new_token()
    try:
        with session.begin_nested():  # a concurrent enrolment of the same id wins the race
            participant_id = crud.create_participant(
                session,
                token=token,
                seed=seed,
                study_hash=runtime.definition.hash,
                trials=[
                    {
                        "position": spec.position,
                        "block": spec.block,
                        "target_id": spec.target_id,
                        "planner": spec.planner,
                        "is_practice": spec.is_practice,
                    }
                    for spec in schedule.trials
                ],
                block_order=list(schedule.block_order),
                kind=kind,
                external_id=external_id,
                url_params=url_params,
                user_agent=user_agent,
                resume_hash=resume_hash(resume_secret) if resume_secret else None,
            )
    except IntegrityError:
        winner = crud.get_participant_row_by_external_id(session, external_id=external_id or "")
        if winner is None:
            raise
        return _resume(session, winner, resume_secret)
    crud.add_event(
        session,
        participant_id=participant_id,
        kind=EventKind.ENROLLED,
        detail={"seed": seed, "block_order": list(schedule.block_order), "kind": kind},
    )
    return token, True


def _resume(session: Session, participant: Row, secret: str | None) -> tuple[str, bool]:
    if not may_resume(participant, secret):
        raise AlreadyStarted(ALREADY_STARTED)
    crud.add_event(session, participant_id=participant.id, kind=EventKind.RESUMED_BY_LINK)
    return participant.token, False


def redeem_resume_link(session: Session, *, code: str, secret: str, now: datetime) -> str:
    """Move resuming to the browser with `secret` (a participant on another device); the
    link is used up. Returns the participant's token; ResumeLinkInvalid if the link is not
    (or no longer) valid."""
    participant = crud.get_participant_by_resume_code(session, code_hash=resume_hash(code))
    expires = participant.resume_code_expires_at if participant is not None else None
    if participant is None or expires is None or expires <= now:
        raise ResumeLinkInvalid(
            "this link to continue the study is not valid (any more); please ask the "
            "researcher for a new one"
        )
    crud.move_resume(session, participant_id=participant.id, resume_hash=resume_hash(secret))
    crud.add_event(
        session, participant_id=participant.id, kind=EventKind.RESUMED_BY_EXPERIMENTER_LINK
    )
    return str(participant.token)


def check_resume_link(session: Session, *, code: str, now: datetime) -> bool:
    """Whether a resume link is valid now (reads only: the page before the button)."""
    participant = crud.get_participant_by_resume_code(session, code_hash=resume_hash(code))
    expires = participant.resume_code_expires_at if participant is not None else None
    return expires is not None and expires > now
