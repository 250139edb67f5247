"""Full study: participant kind, external id, block order, status; answers; idempotency keys.

Revision ID: 0002
Revises: 0001
Create Date: 2026-12-12
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import op

revision = "0002"
down_revision = "0001"
branch_labels = None
depends_on = None

TZ = sa.DateTime(timezone=True)


def upgrade() -> None:
    with op.batch_alter_table("participants") as batch:
        batch.add_column(sa.Column("kind", sa.String(16), nullable=False, server_default="live"))
        batch.add_column(sa.Column("external_id", sa.String(128), nullable=True))
        batch.add_column(sa.Column("block_order", sa.JSON, nullable=False, server_default="[]"))
        batch.add_column(
            sa.Column("status", sa.String(16), nullable=False, server_default="active")
        )
        batch.add_column(
            sa.Column(
                "step_started_at", TZ, nullable=False, server_default=sa.func.current_timestamp()
            )
        )
        batch.create_unique_constraint("uq_participants_external_id", ["external_id"])
    with op.batch_alter_table("rankings") as batch:
        batch.add_column(sa.Column("idempotency_key", sa.String(64), nullable=True))
    op.create_table(
        "answers",
        sa.Column("id", sa.Integer, primary_key=True),
        sa.Column(
            "participant_id",
            sa.Integer,
            sa.ForeignKey("participants.id", ondelete="CASCADE"),
            nullable=False,
        ),
        sa.Column("step_index", sa.Integer, nullable=False),
        sa.Column("kind", sa.String(32), nullable=False),
        sa.Column("item", sa.String(64), nullable=True),
        sa.Column("value", sa.JSON, nullable=False),
        sa.Column("submitted_at", TZ, nullable=False),
        sa.Column("response_time_ms", sa.Integer, nullable=False),
        sa.Column("client_response_time_ms", sa.Integer, nullable=True),
        sa.Column("idempotency_key", sa.String(64), nullable=True),
        sa.UniqueConstraint("participant_id", "step_index"),
    )
    op.create_index("ix_answers_participant_id", "answers", ["participant_id"])


def downgrade() -> None:
    op.drop_table("answers")
    with op.batch_alter_table("rankings") as batch:
        batch.drop_column("idempotency_key")
    with op.batch_alter_table("participants") as batch:
        batch.drop_constraint("uq_participants_external_id", type_="unique")
        for column in ("step_started_at", "status", "block_order", "external_id", "kind"):
            batch.drop_column(column)
