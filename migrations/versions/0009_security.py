"""Sign-ins kept in the database; resuming bound to the enrolling browser; signed test links.

- admin_sessions: one row per dashboard sign-in (the session id's hash), so a sign-out or
  "sign out everywhere" holds across restarts and processes.
- participants.resume_hash: the hash of the secret of the browser (or client) that enrolled;
  only it resumes by the link's external id. resume_code_hash / resume_code_expires_at: a
  one-time link the experimenter hands out when a participant changed device.
- study_control.link_key: the key that signs pilot and simulated links.

Revision ID: 0009
Revises: 0008
Create Date: 2026-12-21
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import op

revision = "0009"
down_revision = "0008"
branch_labels = None
depends_on = None


def upgrade() -> None:
    op.create_table(
        "admin_sessions",
        sa.Column("id", sa.String(64), primary_key=True),
        sa.Column("created_at", sa.DateTime(timezone=True), nullable=False),
        sa.Column("expires_at", sa.DateTime(timezone=True), nullable=False, index=True),
        sa.Column("revoked_at", sa.DateTime(timezone=True), nullable=True),
    )
    with op.batch_alter_table("participants") as batch:
        batch.add_column(sa.Column("resume_hash", sa.String(64), nullable=True))
        batch.add_column(sa.Column("resume_code_hash", sa.String(64), nullable=True))
        batch.add_column(
            sa.Column("resume_code_expires_at", sa.DateTime(timezone=True), nullable=True)
        )
        batch.create_index("ix_participants_resume_code_hash", ["resume_code_hash"], unique=True)
    with op.batch_alter_table("study_control") as batch:
        batch.add_column(sa.Column("link_key", sa.String(128), nullable=True))


def downgrade() -> None:
    with op.batch_alter_table("study_control") as batch:
        batch.drop_column("link_key")
    with op.batch_alter_table("participants") as batch:
        batch.drop_index("ix_participants_resume_code_hash")
        batch.drop_column("resume_code_expires_at")
        batch.drop_column("resume_code_hash")
        batch.drop_column("resume_hash")
    op.drop_table("admin_sessions")
