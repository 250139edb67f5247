"""The PostgreSQL test database: one for the whole run (STUDY_TEST_POSTGRES_URL), so every test
that uses it carries the `postgresql` mark and they run one at a time (one xdist group)."""

from __future__ import annotations

import os

import pytest

POSTGRES_URL = os.environ.get("STUDY_TEST_POSTGRES_URL")
ON_POSTGRESQL = pytest.mark.postgresql
