"""Initial schema: participants, trials, section plays, rankings, events.

Revision ID: 0001
Revises:
Create Date: 2026-12-12
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import op

revision = "0001"
down_revision = None
branch_labels = None
depends_on = None

TZ = sa.DateTime(timezone=True)


def upgrade() -> None:
    op.create_table(
        "participants",
        sa.Column("id", sa.Integer, primary_key=True),
        sa.Column("token", sa.String(64), nullable=False),
        sa.Column("seed", sa.Integer, nullable=False),
        sa.Column("study_hash", sa.String(64), nullable=False),
        sa.Column("url_params", sa.JSON, nullable=False),
        sa.Column("user_agent", sa.String(512), nullable=True),
        sa.Column("step_index", sa.Integer, nullable=False),
        sa.Column("created_at", TZ, nullable=False),
        sa.Column("completed_at", TZ, nullable=True),
    )
    op.create_index("ix_participants_token", "participants", ["token"], unique=True)
    op.create_table(
        "trials",
        sa.Column("id", sa.Integer, primary_key=True),
        sa.Column(
            "participant_id",
            sa.Integer,
            sa.ForeignKey("participants.id", ondelete="CASCADE"),
            nullable=False,
        ),
        sa.Column("position", sa.Integer, nullable=False),
        sa.Column("setup", sa.String(64), nullable=False),
        sa.Column("target_id", sa.Integer, nullable=False),
        sa.Column("planner", sa.String(64), nullable=False),
        sa.Column("is_practice", sa.Boolean, nullable=False),
        sa.UniqueConstraint("participant_id", "position"),
    )
    op.create_index("ix_trials_participant_id", "trials", ["participant_id"])
    op.create_table(
        "section_plays",
        sa.Column("id", sa.Integer, primary_key=True),
        sa.Column(
            "trial_id", sa.Integer, sa.ForeignKey("trials.id", ondelete="CASCADE"), nullable=False
        ),
        sa.Column("section", sa.Integer, nullable=False),
        sa.Column("requested_at", TZ, nullable=False),
        sa.Column("started_at", TZ, nullable=True),
        sa.Column("ended_at", TZ, nullable=True),
        sa.UniqueConstraint("trial_id", "section"),
    )
    op.create_index("ix_section_plays_trial_id", "section_plays", ["trial_id"])
    op.create_table(
        "rankings",
        sa.Column("id", sa.Integer, primary_key=True),
        sa.Column(
            "trial_id", sa.Integer, sa.ForeignKey("trials.id", ondelete="CASCADE"), nullable=False
        ),
        sa.Column("section", sa.Integer, nullable=False),
        sa.Column("ranking", sa.JSON, nullable=False),
        sa.Column("submitted_at", TZ, nullable=False),
        sa.Column("response_time_ms", sa.Integer, nullable=False),
        sa.Column("client_response_time_ms", sa.Integer, nullable=True),
        sa.UniqueConstraint("trial_id", "section"),
    )
    op.create_index("ix_rankings_trial_id", "rankings", ["trial_id"])
    op.create_table(
        "events",
        sa.Column("id", sa.Integer, primary_key=True),
        sa.Column(
            "participant_id",
            sa.Integer,
            sa.ForeignKey("participants.id", ondelete="CASCADE"),
            nullable=False,
        ),
        sa.Column("at", TZ, nullable=False),
        sa.Column("kind", sa.String(64), nullable=False),
        sa.Column("detail", sa.JSON, nullable=False),
    )
    op.create_index("ix_events_participant_id", "events", ["participant_id"])


def downgrade() -> None:
    for table in ("events", "rankings", "section_plays", "trials", "participants"):
        op.drop_table(table)
