"""The dashboard's one-time messages after an action (post/redirect/get), from a fixed set.

The redirect names a message (`?done=erased&rows=12`) and the page writes it from the set
below: whole numbers and the study's states are the only values a link can put into it, so a
crafted link cannot put words of its own on a dashboard page.
"""

from __future__ import annotations

import string
from urllib.parse import urlencode

from fastapi import Request, status
from fastapi.responses import RedirectResponse

from app.vocabulary import StudyState

DONE_PARAM = "done"
MESSAGES = {
    "excluded": "Participant excluded.",
    "included": "Participant included again.",
    "erased": "The participant's data was erased ({rows} rows).",
    "erased_simulated": "{participants} simulated participant(s) deleted ({rows} rows).",
    "study_control": "The study is {state}, no quota.",
    "study_control_quota": "The study is {state}, quota {quota}.",
    "power_started": "Power simulation started; this page shows its progress.",
}
# What each placeholder may be: a whole number, or one of the study's states.
STATES = frozenset(StudyState)
MAX_NUMBER_DIGITS = 9


def _fields(template: str) -> list[str]:
    return [name for _, name, _, _ in string.Formatter().parse(template) if name]


def redirect_done(path: str, message: str, **values: int | str) -> RedirectResponse:
    """Back to a page that shows this message once (its values travel in the URL)."""
    if message not in MESSAGES:
        raise KeyError(f"no dashboard message {message!r}")
    if set(values) != set(_fields(MESSAGES[message])):
        raise ValueError(f"the message {message!r} takes {_fields(MESSAGES[message])}")
    separator = "&" if "?" in path else "?"
    query = urlencode({DONE_PARAM: message, **{k: str(v) for k, v in values.items()}})
    return RedirectResponse(f"{path}{separator}{query}", status_code=status.HTTP_303_SEE_OTHER)


def flash_text(request: Request) -> str | None:
    """The message the page's link names, or None (unknown names and values show nothing)."""
    params = request.query_params
    template = MESSAGES.get(params.get(DONE_PARAM, ""))
    if template is None:
        return None
    values: dict[str, str] = {}
    for name in _fields(template):
        value = params.get(name, "")
        allowed = value in STATES if name == "state" else _is_number(value)
        if not allowed:
            return None
        values[name] = value
    return template.format(**values)


def _is_number(value: str) -> bool:
    return value.isascii() and value.isdigit() and len(value) <= MAX_NUMBER_DIGITS
