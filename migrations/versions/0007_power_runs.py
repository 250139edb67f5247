"""Stored power simulations: each with its parameters, seed and result.

Revision ID: 0007
Revises: 0006
Create Date: 2026-12-15
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import op

revision = "0007"
down_revision = "0006"
branch_labels = None
depends_on = None

TZ = sa.DateTime(timezone=True)


def upgrade() -> None:
    op.create_table(
        "power_runs",
        sa.Column("id", sa.Integer(), primary_key=True),
        sa.Column("created_at", TZ, nullable=False),
        sa.Column("study_hash", sa.String(64), nullable=False),
        sa.Column("observer", sa.String(64), nullable=False),
        sa.Column("seed", sa.Integer(), nullable=False),
        sa.Column("runs", sa.Integer(), nullable=False),
        sa.Column("result", sa.JSON(), nullable=False),
    )
    op.create_index("ix_power_runs_created_at", "power_runs", ["created_at"])


def downgrade() -> None:
    op.drop_index("ix_power_runs_created_at", table_name="power_runs")
    op.drop_table("power_runs")
