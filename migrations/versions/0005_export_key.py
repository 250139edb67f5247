"""The exports' key: external ids are replaced by a keyed hash that stays the same per study.

Revision ID: 0005
Revises: 0004
Create Date: 2026-12-15
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import op

revision = "0005"
down_revision = "0004"
branch_labels = None
depends_on = None


def upgrade() -> None:
    with op.batch_alter_table("study_control") as batch:
        batch.add_column(sa.Column("export_key", sa.String(128), nullable=True))


def downgrade() -> None:
    with op.batch_alter_table("study_control") as batch:
        batch.drop_column("export_key")
