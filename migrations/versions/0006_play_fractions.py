"""What every play showed: its start and end as fractions of the motion's time and path length.

Revision ID: 0006
Revises: 0005
Create Date: 2026-12-15
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import op

revision = "0006"
down_revision = "0005"
branch_labels = None
depends_on = None

COLUMNS = ("start_time_fraction", "end_time_fraction", "start_path_fraction", "end_path_fraction")


def upgrade() -> None:
    with op.batch_alter_table("section_plays") as batch:
        for name in COLUMNS:
            batch.add_column(sa.Column(name, sa.Float(), nullable=True))


def downgrade() -> None:
    with op.batch_alter_table("section_plays") as batch:
        for name in reversed(COLUMNS):
            batch.drop_column(name)
