"""The experimenter's side: exclusion, a heartbeat, study control and an audit log.

participants get excluded_at/exclusion_reason (excluded people stay in the data, flagged) and
last_seen_at (the participant page's polls, persisted coarsely), with indexes the dashboard's
filters and counts use; study_control holds the one row of open/paused/closed and the quota;
audit_log keeps what experimenters did, without personal data (it outlives erased participants).

Revision ID: 0004
Revises: 0003
Create Date: 2026-12-15
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import op

revision = "0004"
down_revision = "0003"
branch_labels = None
depends_on = None

TZ = sa.DateTime(timezone=True)


def upgrade() -> None:
    with op.batch_alter_table("participants") as batch:
        batch.add_column(sa.Column("excluded_at", TZ, nullable=True))
        batch.add_column(sa.Column("exclusion_reason", sa.String(500), nullable=True))
        batch.add_column(sa.Column("last_seen_at", TZ, nullable=True))
    op.execute("UPDATE participants SET last_seen_at = step_started_at")
    op.create_index("ix_participants_created_at", "participants", ["created_at"])
    op.create_index("ix_participants_kind_status", "participants", ["kind", "status"])
    op.create_index("ix_participants_last_seen_at", "participants", ["last_seen_at"])
    op.create_index("ix_events_participant_at", "events", ["participant_id", "at"])
    op.create_table(
        "study_control",
        sa.Column("id", sa.Integer, primary_key=True),
        sa.Column("state", sa.String(16), nullable=False, server_default="open"),
        sa.Column("quota", sa.Integer, nullable=True),
        sa.Column("updated_at", TZ, nullable=False, server_default=sa.func.current_timestamp()),
    )
    op.create_table(
        "audit_log",
        sa.Column("id", sa.Integer, primary_key=True),
        sa.Column("at", TZ, nullable=False),
        sa.Column("action", sa.String(32), nullable=False),
        sa.Column("detail", sa.JSON, nullable=False),
    )


def downgrade() -> None:
    op.drop_table("audit_log")
    op.drop_table("study_control")
    op.drop_index("ix_events_participant_at", "events")
    op.drop_index("ix_participants_last_seen_at", "participants")
    op.drop_index("ix_participants_kind_status", "participants")
    op.drop_index("ix_participants_created_at", "participants")
    with op.batch_alter_table("participants") as batch:
        batch.drop_column("last_seen_at")
        batch.drop_column("exclusion_reason")
        batch.drop_column("excluded_at")
