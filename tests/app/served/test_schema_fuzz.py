"""schemathesis against /openapi.json of a real server: no 5xx and no response outside the schema.

Bounded: a fixed number of cases per operation and a fixed seed, so a run takes seconds and a
failure reproduces. The admin API is called with its credentials.
"""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

from app.simulate.server import ServerProcess
from tests.support.paths import SMALL_STUDY
from tests.support.settings import ADMIN_PASSWORD

pytestmark = pytest.mark.slow

CHECKS = ",".join(
    [
        "not_a_server_error",
        "status_code_conformance",
        "content_type_conformance",
        "response_headers_conformance",
        "response_schema_conformance",
        "negative_data_rejection",
    ]
)
MAX_EXAMPLES = 40
SEED = 7


def test_the_api_keeps_to_its_schema_under_generated_requests(
    database_url: str, plan_cache: Path, tmp_path: Path
) -> None:
    env = {
        "STUDY_DATABASE_URL": database_url,
        "STUDY_DEFINITION": str(SMALL_STUDY),
        "STUDY_CACHE_DIR": str(plan_cache),
        "STUDY_ADMIN_PASSWORD": ADMIN_PASSWORD,
        "STUDY_PLAYBACK_SPEED": "50",
        "STUDY_REQUIRE_VIEWER": "false",
        "STUDY_VIEWER_ENABLED": "false",
        "STUDY_ENROL_RATE_PER_MINUTE": "0",
    }
    with ServerProcess(env) as server:
        result = subprocess.run(
            [
                sys.executable,
                "-m",
                "schemathesis.cli",
                "run",
                f"{server.base_url}/openapi.json",
                "--checks",
                CHECKS,
                "--max-examples",
                str(MAX_EXAMPLES),
                "--seed",
                str(SEED),
                "--auth",
                f"admin:{ADMIN_PASSWORD}",
                "--no-color",
            ],
            capture_output=True,
            text=True,
            timeout=600,
            cwd=tmp_path,  # schemathesis keeps a cache in its working folder
        )
    summary = re.search(r"(\d+) generated, (\d+) passed", result.stdout)
    assert result.returncode == 0 and summary, result.stdout[-6000:]
    generated, passed = map(int, summary.groups())
    print(f"\nschemathesis: {generated} cases generated, {passed} passed")
    assert passed == generated and generated > 300
