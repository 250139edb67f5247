"""Which server process plays a section: several processes can serve one database.

Revision ID: 0008
Revises: 0007
Create Date: 2026-12-16
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import op

revision = "0008"
down_revision = "0007"
branch_labels = None
depends_on = None


def upgrade() -> None:
    with op.batch_alter_table("section_plays") as batch:
        batch.add_column(sa.Column("process", sa.String(64), nullable=True))


def downgrade() -> None:
    with op.batch_alter_table("section_plays") as batch:
        batch.drop_column("process")
