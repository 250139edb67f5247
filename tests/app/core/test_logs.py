"""Log lines lose tokens, platform ids and client addresses (app/core/logs.py)."""

from __future__ import annotations

import logging

from app.core.logs import RedactingFilter, log_config, redact, token_hash

TOKEN = "kJ3-x_9QpL2mN8vB4cD7eF1gH5iJ0kL6"


def test_tokens_in_paths_become_a_short_stable_hash() -> None:
    for path in ("/study/", "/viewer/", "/api/participants/", "/p/", "/resume/"):
        line = f'"GET {path}{TOKEN}/rankings HTTP/1.1" 200'
        assert redact(line) == f'"GET {path}{token_hash(TOKEN)}/rankings HTTP/1.1" 200'
    assert token_hash(TOKEN) == token_hash(TOKEN) != token_hash(TOKEN[:-1] + "x")
    assert len(token_hash(TOKEN)) == 9 and TOKEN not in token_hash(TOKEN)


def test_client_addresses_and_query_strings_are_left_out() -> None:
    assert redact(f'127.0.0.1:39676 - "WebSocket /viewer/{TOKEN}" [accepted]') == (
        f'"WebSocket /viewer/{token_hash(TOKEN)}" [accepted]'
    )
    assert redact('[::1]:5000 - "WebSocket /p/x" 403') == '"WebSocket /p/x" 403'
    assert redact("POST /start?PROLIFIC_PID=5f1e&STUDY_ID=s HTTP/1.1") == "POST /start?… HTTP/1.1"


def test_lines_without_secrets_stay_as_they_are() -> None:
    for line in (
        "Uvicorn running on http://127.0.0.1:8000 (Press CTRL+C to quit)",
        "GET /healthz HTTP/1.1",
        "2 section(s) were cut off by a restart and can be replayed",
        "/study/short",  # not a token
    ):
        assert redact(line) == line


def test_the_filter_rewrites_access_and_message_records() -> None:
    access = logging.LogRecord(
        "uvicorn.access",
        logging.INFO,
        "",
        0,
        '%s - "%s %s HTTP/%s" %d',
        ("10.0.0.7:5555", "GET", f"/study/{TOKEN}?lang=de", "1.1", 200),
        None,
    )
    assert RedactingFilter().filter(access)
    assert access.args == ("-", "GET", f"/study/{token_hash(TOKEN)}?…", "1.1", 200)
    websocket = logging.LogRecord(
        "uvicorn.error",
        logging.INFO,
        "",
        0,
        '%s - "WebSocket %s" [accepted]',
        ("10.0.0.7:5555", f"/viewer/{TOKEN}"),
        None,
    )
    assert RedactingFilter().filter(websocket)
    assert websocket.getMessage() == f'"WebSocket /viewer/{token_hash(TOKEN)}" [accepted]'


def test_every_handler_of_the_served_process_is_filtered() -> None:
    config = log_config()
    assert all(h["filters"] == ["redact"] for h in config["handlers"].values())
    assert "client_addr" not in config["formatters"]["access"]["fmt"]
    assert config["root"]["handlers"] == ["default"]
