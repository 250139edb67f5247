"""Whose rankings the analysis counts, said the same way everywhere.

The Analysis page's switches, the Downloads page's, and ``report``'s and ``export``'s flags are
one list (``SWITCHES``); analysis.csv and descriptives.csv carry the selection in columns; and
when nobody matches, ``left_out`` says who exists and which switch includes them.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any
from urllib.parse import urlencode

from sqlalchemy import func, select
from sqlalchemy.orm import Session

from app.experimenter.analysis import Selection
from app.models import Participant, Ranking, Trial
from app.vocabulary import ParticipantKind, ParticipantStatus, status_words


@dataclass(frozen=True)
class Switch:
    """One switch of the selection, as each place names it."""

    field: str  # the Selection attribute
    query: str  # the dashboard pages' query parameter
    flag: str  # report's and export's command-line flag
    label: str  # the pages' checkbox
    words: str  # who it adds


SWITCHES = (
    Switch("include_pilots", "pilots", "--include-pilots", "include pilots",
           "pilot participants"),
    Switch("include_simulated", "simulated", "--include-simulated", "include simulated",
           "simulated participants"),
    Switch("include_excluded", "excluded", "--include-excluded", "include excluded",
           "excluded participants"),
    Switch("include_incomplete", "incomplete", "--include-incomplete", "include not completed",
           "participants who have not completed (in progress, declined)"),
)  # fmt: skip
BY_FIELD = {s.field: s for s in SWITCHES}


def selection_of(**on: bool) -> Selection:
    """A Selection from switches by field name (unknown names refused)."""
    unknown = sorted(set(on) - set(BY_FIELD))
    if unknown:
        raise ValueError(f"unknown switches {unknown}; the switches: {', '.join(BY_FIELD)}")
    return Selection(**on)


def ticked(selection: Selection) -> tuple[Switch, ...]:
    return tuple(s for s in SWITCHES if getattr(selection, s.field))


def flags(selection: Selection) -> list[str]:
    """The command-line flags of this selection, e.g. ["--include-simulated"]."""
    return [s.flag for s in ticked(selection)]


def command(name: str, selection: Selection, out: str = "DIR") -> str:
    """The command that writes this selection's analysis, e.g.
    "python -m app report --out DIR --include-simulated"."""
    return " ".join(["python", "-m", "app", name, "--out", out, *flags(selection)])


def query(selection: Selection) -> str:
    """The pages' query string of this selection ("simulated=1&excluded=1"; "" for none)."""
    return urlencode({s.query: "1" for s in ticked(selection)})


def selection_columns(selection: Selection) -> dict[str, Any]:
    """The columns of analysis.csv and descriptives.csv that say whose rankings were analysed."""
    return {"selection": selection.words} | {s.field: getattr(selection, s.field) for s in SWITCHES}


# --- who is left out -----------------------------------------------------------------------


@dataclass(frozen=True)
class Person:
    kind: str
    status: str
    excluded: bool
    ranked: bool  # has at least one ranking (practice aside)


@dataclass(frozen=True)
class LeftOut:
    """Participants the selection leaves out, alike in kind, status and exclusion."""

    kind: str
    status: str
    excluded: bool
    n: int
    n_ranked: int
    switches: tuple[Switch, ...]  # what includes them (all of these)

    @property
    def who(self) -> str:
        parts = [f"{self.n} {self.kind} participant{'' if self.n == 1 else 's'}"]
        parts.append(status_words(self.status))
        if self.excluded:
            parts.append("excluded")
        ranked = "none" if self.n_ranked == 0 else str(self.n_ranked)
        return f"{', '.join(parts)} ({ranked} with rankings)"


def needed(person: Person, selection: Selection) -> tuple[Switch, ...]:
    """The switches, of those not ticked, that would include this participant (none: they
    are included)."""
    wants = []
    if person.kind == ParticipantKind.PILOT:
        wants.append("include_pilots")
    elif person.kind == ParticipantKind.SIMULATED:
        wants.append("include_simulated")
    if person.excluded:
        wants.append("include_excluded")
    if person.status != ParticipantStatus.COMPLETED:
        wants.append("include_incomplete")
    return tuple(BY_FIELD[f] for f in wants if not getattr(selection, f))


def left_out(people: Iterable[Person], selection: Selection) -> tuple[LeftOut, ...]:
    """Who the selection leaves out, grouped, those with rankings first, then the largest."""
    counts: Counter[tuple[str, str, bool, tuple[Switch, ...]]] = Counter()
    ranked: Counter[tuple[str, str, bool, tuple[Switch, ...]]] = Counter()
    for person in people:
        switches = needed(person, selection)
        if switches:
            key = (str(person.kind), str(person.status), bool(person.excluded), switches)
            counts[key] += 1
            ranked[key] += person.ranked
    groups = [
        LeftOut(kind, status, excluded, n, ranked[(kind, status, excluded, switches)], switches)
        for (kind, status, excluded, switches), n in counts.items()
    ]
    return tuple(sorted(groups, key=lambda g: (-g.n_ranked, -g.n, g.kind, g.status)))


def people_of(responses: Any, participants: Any) -> list[Person]:
    """Persons from the analysis' frames (the export's participants and responses)."""
    if participants is None or len(participants) == 0:
        return []
    ranked: set[str] = set()
    if responses is not None and len(responses) and "participant_id" in responses:
        rows = responses
        if "is_practice" in responses:
            rows = responses[~responses["is_practice"].map(_truthy).astype(bool)]
        ranked = set(rows["participant_id"].astype(str))
    return [
        Person(str(kind), str(status), _truthy(excluded), str(pid) in ranked)
        for pid, kind, status, excluded in zip(
            participants["participant_id"], participants["kind"], participants["status"],
            participants["excluded"], strict=True,
        )
    ]  # fmt: skip


def _truthy(value: Any) -> bool:
    if isinstance(value, str):
        return value.strip().lower() in ("true", "1", "yes")
    return bool(value) and bool(value == value)  # NaN is not true


def nobody_message(
    groups: Iterable[LeftOut], selection: Selection, *, n_participants: int, page: bool = False
) -> str:
    """Why the selection has no rankings, who exists and which switch (`page`: which box to
    tick, else which flag) includes them."""
    groups = tuple(groups)
    head = f"No rankings match the selection ({selection.words})."
    if n_participants == 0:
        return f"{head} There are no participants yet."
    if not groups:
        return (
            f"{head} Every participant ({n_participants}) is selected, but none has made a "
            "ranking yet (practice trials aside)."
        )

    def how(group: LeftOut) -> str:
        if page:
            return "tick " + " and ".join(f"“{s.label}”" for s in group.switches)
        return " ".join(s.flag for s in group.switches)

    left = "; ".join(f"{g.who}: {how(g)}" for g in groups)
    return f"{head} Left out: {left}."


def people_in(session: Session) -> list[Person]:
    """Every participant as a Person, read with one grouped query (no rows loaded)."""
    ranked = (
        select(Ranking.id)
        .join(Trial, Ranking.trial_id == Trial.id)
        .where(Trial.participant_id == Participant.id, Trial.is_practice.is_(False))
        .exists()
    )
    each = select(
        Participant.kind.label("kind"),
        Participant.status.label("status"),
        Participant.excluded_at.is_not(None).label("excluded"),
        ranked.label("ranked"),
    ).subquery()
    columns = (each.c.kind, each.c.status, each.c.excluded, each.c.ranked)
    groups = session.execute(select(*columns, func.count()).group_by(*columns))
    people: list[Person] = []
    for kind, status, is_excluded, has_rankings, n in groups:
        people += [Person(str(kind), str(status), bool(is_excluded), bool(has_rankings))] * n
    return people


def included(people: Iterable[Person], selection: Selection) -> tuple[int, int]:
    """(participants the selection includes, of them with rankings)."""
    chosen = [p for p in people if not needed(p, selection)]
    return len(chosen), sum(p.ranked for p in chosen)
