"""Server logs that hold no participant's credential and no client's address.

A participant's token is their only credential and sits in the paths of their page, their API
calls and their 3D view; uvicorn logs those paths (its websocket lines at INFO level even with
the access log off) and each client's address. Every log line of the served process goes
through `RedactingFilter`: a token becomes a short hash (enough to follow one participant
through a log, not to act as them), query strings (a link's platform id) and addresses are
left out.
"""

from __future__ import annotations

import copy
import hashlib
import logging
import re
from typing import Any

import uvicorn.config

# A path segment after these prefixes is a participant's token (or a one-time resume code).
TOKEN_IN_PATH = re.compile(
    r"(/(?:study|viewer|viewer/admin|p|resume|api/participants|api/admin/participants)/)"
    r"([A-Za-z0-9_-]{16,})"
)
# A query string of a path (a link's PROLIFIC_PID or participant_label is personal data).
QUERY_OF_PATH = re.compile(r"(/[^\s\"?]*)\?[^\s\"]+")
# uvicorn's websocket lines start with the client's "host:port - ".
CLIENT_PREFIX = re.compile(r"^(?:\[[0-9A-Fa-f:.]+\]|[\w.-]+):\d+ - ")
HASH_CHARS = 8


def token_hash(token: str) -> str:
    """A short, stable stand-in for a token in logs."""
    return "#" + hashlib.sha256(token.encode()).hexdigest()[:HASH_CHARS]


def redact(text: str) -> str:
    """`text` with every token in a path replaced by its hash, paths without their query
    strings, and no client address."""
    text = QUERY_OF_PATH.sub(r"\1?…", CLIENT_PREFIX.sub("", text))
    return TOKEN_IN_PATH.sub(lambda m: m.group(1) + token_hash(m.group(2)), text)


class RedactingFilter(logging.Filter):
    """Rewrites each record so that neither tokens nor client addresses reach a handler."""

    def filter(self, record: logging.LogRecord) -> bool:
        args = record.args
        if record.name == "uvicorn.access" and isinstance(args, tuple) and len(args) == 5:
            _client, method, path, version, status = args
            record.args = ("-", method, redact(str(path)), version, status)
            return True
        message = record.getMessage()
        clean = redact(message)
        if clean != message:
            record.msg, record.args = clean, None
        return True


def log_config() -> dict[str, Any]:
    """uvicorn's logging configuration with every handler filtered and the access line
    without the client's address; the app's own loggers (root) go to the same handler."""
    config = copy.deepcopy(uvicorn.config.LOGGING_CONFIG)
    config["filters"] = {"redact": {"()": f"{__name__}.RedactingFilter"}}
    for handler in config["handlers"].values():
        handler["filters"] = ["redact"]
    config["formatters"]["access"]["fmt"] = '%(levelprefix)s "%(request_line)s" %(status_code)s'
    config["root"] = {"handlers": ["default"], "level": "INFO"}
    return config
